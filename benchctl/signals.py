"""Signal names, units and MCAP topics shared by the backends, the recorder and the analysis.

These names are a contract (``docs/architecture.md``, "Signals"): MCAP
fields, CSV columns and analysis keys all use them. All values are SI; pressures
are absolute pascal.
"""

from __future__ import annotations

#: Topic carrying one message per 1 kHz sample: ``{"trial", "t", <signals>...}``.
STATE_TOPIC = "/bench/state"
#: Topic carrying discrete events: ``{"trial", "t", "kind", "detail"}``.
EVENT_TOPIC = "/bench/events"

#: name -> (unit, meaning)
SIGNALS: dict[str, tuple[str, str]] = {
    "t": ("s", "time since start of the trial or sequence"),
    "phi": ("rad", "motor shaft angle from the encoder (quantised, 2000 counts/rev)"),
    "phi_ref": ("rad", "set-point"),
    "u_prop": ("V", "proportional exhaust valve command, 0-10 V, 5 V closed"),
    "dir": ("-", "directional valves: +1 inlet A supplied, -1 inlet B supplied, 0 both vented"),
    "brake": ("-", "1 disc brake engaged, 0 released"),
    "p_supply": ("Pa", "supply pressure (absolute)"),
    "p_a": ("Pa", "inlet A pressure at the motor (absolute)"),
    "p_b": ("Pa", "inlet B pressure at the motor (absolute)"),
    "p_exhaust": ("Pa", "exhaust pressure at the motor (absolute)"),
    "torque": ("N*m", "load cell torque behind the Prony brake"),
    "torque_drive": ("N*m", "torque applied to the shaft by an external drive"),
}

#: Signals every backend delivers for a closed-loop or open-loop trial.
BENCH_SIGNALS: tuple[str, ...] = (
    "phi",
    "phi_ref",
    "u_prop",
    "dir",
    "brake",
    "p_supply",
    "p_a",
    "p_b",
    "p_exhaust",
    "torque",
)

#: Standard atmosphere [Pa]: the pressure an absolute-pascal signal reads at ambient, and what a gauge
#: reading is referred to (ISO 2533; the thesis' pressures are gauge bar).
P_ATM_PA = 101_325.0

#: Column-name suffixes a measured record may carry instead of the SI unit, per SI unit: a column
#: ``<signal>_<suffix>`` (``phi_deg``, ``torque_drive_mNm``, ``p_a_bar``) is ``<signal>`` in SI after
#: ``value · scale + offset``. Pressures without ``g`` are absolute, with ``g`` gauge (referred to
#: :data:`P_ATM_PA`). Suffixes are case-sensitive (``mPa`` and ``MPa`` differ by 10⁹).
UNIT_SUFFIXES: dict[str, dict[str, tuple[float, float]]] = {
    "rad": {"deg": (0.017453292519943295, 0.0), "mrad": (1e-3, 0.0), "rev": (6.283185307179586, 0.0)},
    "N*m": {"mNm": (1e-3, 0.0), "Nmm": (1e-3, 0.0), "Ncm": (1e-2, 0.0), "kNm": (1e3, 0.0)},
    "Pa": {
        "kPa": (1e3, 0.0),
        "MPa": (1e6, 0.0),
        "bar": (1e5, 0.0),
        "mbar": (1e2, 0.0),
        "psi": (6894.757293168361, 0.0),
        "barg": (1e5, P_ATM_PA),
        "kPag": (1e3, P_ATM_PA),
        "psig": (6894.757293168361, P_ATM_PA),
    },
    "V": {"mV": (1e-3, 0.0)},
}

#: Sample period of the PLC loop and of every recorded signal (thesis §3.3.1, Beckhoff EtherCAT).
SAMPLE_PERIOD_S = 1e-3
