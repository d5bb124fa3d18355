"""Which nominal simulator parameters were set to meet which figure (issue 3).

The one place that records calibration of the *estimates* (PHYSICS.md). Each
row names the parameter (dataclass field), its value before and after, the
figure it was set to meet, the protocol that measures that figure, and what
the protocol gave with the new value. The figures themselves come out of the
simulation by running the protocols (``benchctl run protocols/<name>.yaml``);
nothing here is read by the simulator. Parameters not listed keep the
documented estimate of their own module.

How the two free-running targets were met: the axial length ``L`` sets the
displacement, hence the air taken per revolution (datasheet: 1.9·10⁻³ NL/rev
at 0.25 MPa and 2.7·10⁻³ NL/rev at 0.4 MPa); the motor's viscous friction
``c`` then sets the speed at which the pneumatic torque is used up. With pure
viscous friction the model's speed rises faster with pressure (×1.46 from 0.25
to 0.4 MPa) than the datasheet's (×1.23), so ``c`` was placed to split the error
between the two points (≈ −8 % and +8 %, inside the ±15 % tolerance).

The torque–angle period (72°) and the 5 m tube delay (≈ L/c) needed no
calibration: they follow from the five-vane geometry (eq. 3.3/3.17) and the
segmented tube model (``benchctl.sim.tubes``) with their original estimates.
"""
from __future__ import annotations

CALIBRATION: list[dict[str, object]] = [
    {
        "parameter": "VaneMotorGeometry.length_m",
        "module": "benchctl.sim.geometry",
        "old": 14.5e-3,
        "new": 16.5e-3,
        "unit": "m",
        "figure": "free-running air consumption 42 NL/min at 0.25 MPa, 72 NL/min at 0.4 MPa (NSK EX-203c)",
        "protocol": "protocols/torque_speed.yaml (free_running)",
        "achieved": "38.3 NL/min (−9 %) and 75.2 NL/min (+4 %), protocols/torque_speed.yaml seed 0 (with the 2e-11 clearance leakage and the implicit valve-node solve)",
    },
    {
        "parameter": "MechanicsParams.viscous_Nm_s",
        "module": "benchctl.sim.friction",
        "old": 2.0e-6,
        "new": 1.05e-5,
        "unit": "N m s",
        "figure": "free-running speed 22 000 rpm at 0.25 MPa, 27 000 rpm at 0.4 MPa (NSK EX-203c)",
        "protocol": "protocols/torque_speed.yaml (free_running)",
        "achieved": "20 090 rpm (−9 %) and 29 220 rpm (+8 %); the old value gave ≈ 45 000 and 58 000 rpm",
    },
    {
        "parameter": "VaneMotorGeometry.clearance_leakage_kg_s_Pa",
        "module": "benchctl.sim.geometry",
        "old": 0.0,
        "new": 2e-11,
        "unit": "kg/(s Pa)",
        "figure": "positioning at all (0.7 m: 0.5° in ≥ 95 %; 5 m: 1° within 10 s): without clearance leakage a chamber "
                  "sealed at supply pressure between exhaust and downstream inlet locks the shaft below the Prony "
                  "break-away at some angles for ever",
        "protocol": "protocols/positioning_0.7m.yaml, protocols/positioning_5m.yaml",
        "achieved": "0.7 m: 50/50 at 0.5° (Wilson [0.93, 1]); 5 m: 50/50 at 1° within 10 s ([0.93, 1]) with the "
                    "protocols' PID gains; ≈ 1 NL/min of the rated 42 NL/min",
    },
    {
        "parameter": "(none)",
        "module": "benchctl.sim.geometry / benchctl.sim.tubes",
        "old": None,
        "new": None,
        "unit": "",
        "figure": "torque–angle period 72° (thesis §4.3.1); far-end delay of a 5 m tube ≈ L/c = 14.6 ms (§3.2.3)",
        "protocol": "protocols/torque_angle.yaml, protocols/tube_fill.yaml",
        "achieved": "met with the original estimates",
    },
]
"""One row per calibrated parameter: parameter, module, old, new, unit, figure, protocol, achieved."""


def as_rows() -> list[list[str]]:
    """The table as text rows (for reports)."""
    return [[str(r["parameter"]), "" if r["old"] is None else f"{r['old']:g}",
             "" if r["new"] is None else f"{r['new']:g}", str(r["unit"]), str(r["figure"]), str(r["achieved"])]
            for r in CALIBRATION]
