"""Which nominal simulator parameters were set to meet which figure (``docs/model.md``).

The one place that records calibration of the *estimates* (``docs/model.md``). Each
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
between the two points (≈ −8 % and +8 %, inside the ±15 % tolerance, with the 0.7 m tubes in 3 segments; −11 % and +6 %
with the 8 segments they have, not recalibrated).

The torque–angle period (72°) and the 5 m tube delay (≈ L/c) needed no
calibration: they follow from the five-vane geometry (eq. 3.3/3.17) and the
segmented tube model (``benchctl.sim.tubes``) with their original estimates.
The 1 m and 2 m delays needed a finer cut of short tubes (a numerical
parameter, not a physical estimate; 5 m keeps its 20 segments).

How the 5 m positioning figure came out of the simulation: with one friction
level for every trial the bench was more benign than the rig (199/200 on seed
0). The rig does not meet its brake at the same friction in every trial
(§3.3.1: two brass plates bolted around the shaft; §4.3.2: "quite scattered";
§3.2.1: friction and stick–slip are what make a vane motor hard to position),
so each independent trial draws its brake's friction factor from its seed.
The size of the scatter was *not* chosen to meet the figure: it is the
project's one estimate of this brake's scatter, the 8 % (1σ) that
``protocols/torque_speed.yaml`` already drew for its repeats, and the rate is
whatever it gives. (Exploratory runs, 60 trials, no scatter, all trials at one
level: break-away +10 % gave 50/60, −10 % 60/60 — the rate is steep in the
break-away level, which is why its scatter matters.)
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
        "achieved": "36.6 NL/min (−13 %) and 73.1 NL/min (+2 %), protocols/torque_speed.yaml seed 0 (with the 2e-11 clearance leakage, the implicit valve-node solve and the 0.7 m tubes in 8 segments; with 3 segments 38.3 and 75.2 NL/min)",
    },
    {
        "parameter": "MechanicsParams.viscous_Nm_s",
        "module": "benchctl.sim.friction",
        "old": 2.0e-6,
        "new": 1.05e-5,
        "unit": "N m s",
        "figure": "free-running speed 22 000 rpm at 0.25 MPa, 27 000 rpm at 0.4 MPa (NSK EX-203c)",
        "protocol": "protocols/torque_speed.yaml (free_running)",
        "achieved": "19 580 rpm (−11 %) and 28 650 rpm (+6 %) with the 0.7 m tubes in 8 segments (20 090 and 29 220 rpm with 3); the old value gave ≈ 45 000 and 58 000 rpm",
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
        "protocols' PID gains at the time, before the brake scatter below; ≈ 1 NL/min of the rated 42 NL/min",
    },
    {
        "parameter": "PronyBrakeConfig.trial_scatter_rel (bench.prony_brake.trial_scatter_rel)",
        "module": "benchctl.protocol.common (drawn by benchctl.backends.sim.trial_setup)",
        "old": 0.0,
        "new": 0.08,
        "unit": "relative 1σ",
        "figure": "positioning, PID, 5 m: 1° within 10 s in 80–97 % of the trials (thesis abstract: 90 %); "
        "source of the value: the torque_speed repeat scatter of the same brake (estimate), not this figure",
        "protocol": "protocols/positioning_5m.yaml (200 trials)",
        "achieved": "5 m PID: 196/200 = 98.0 %, Wilson [0.950, 0.992] (seed 0; 199/200 without the scatter on "
        "the kernel of 2026-12-12); seed 1: 193/200 = 96.5 %; "
        "0.7 m PID 97/100 at 0.5° within 5 s ([0.915, 0.990]; "
        "one miss is a ±60° limit cycle on a brake 19 % loose, two are stalls 0.3-1° off); "
        "5 m brake controller 100/100 at 0.5° within 3 s ([0.963, 1], p90 1.07 s)",
    },
    {
        "parameter": "TubeDiscretisation.min_segments (with min_segment_length_m = 0.0875 m)",
        "module": "benchctl.sim.tubes",
        "old": 2,
        "new": 16,
        "unit": "segments per tube",
        "figure": "far-end delay of the 1 m and 2 m tubes within ±15 % of L/c (2.91 and 5.83 ms), as the 5 m tube's",
        "protocol": "protocols/tube_fill.yaml",
        "achieved": "seed 0: 1 m 2.523 ms (−13.4 %, 11 segments), 2 m 5.417 ms (−7.0 %, 16), 5 m 14.05 ms (−3.5 %, "
        "unchanged: 20); seeds 1, 2 within 0.03 ms; before: 2.18 ms (−25 %) and 5.13 ms (−12 %) with 4 "
        "and 8 segments",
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
    return [
        [
            str(r["parameter"]),
            "" if r["old"] is None else f"{r['old']:g}",
            "" if r["new"] is None else f"{r['new']:g}",
            str(r["unit"]),
            str(r["figure"]),
            str(r["achieved"]),
        ]
        for r in CALIBRATION
    ]
