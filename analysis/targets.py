"""The figures the simulator must reproduce (``docs/model.md``, "What the simulator reproduces"), and how to read them from a run's results.

Each target names the experiment whose ``results.json`` carries the figure,
a getter, the target value and its tolerance. :func:`compare` gives the rows
the report prints: simulated figure beside target, pass or fail. Nothing here
feeds back into the simulator: the values come from running the protocols.
"""

from __future__ import annotations

import math
from typing import Any, Callable

from benchctl.sim.gas import SPEED_OF_SOUND


def _free(p_mpa: float, key: str) -> Callable[[dict], Any]:
    def get(r: dict):
        for f in r.get("free_running") or []:
            if abs(f.get("supply_MPa", -1) - p_mpa) < 1e-9:
                return f.get(key)
        return None

    return get


def _tube(length: float, key: str) -> Callable[[dict], Any]:
    def get(r: dict):
        for t in r.get("tubes") or []:
            if abs(t.get("length_m", -1) - length) < 1e-9:
                return t.get(key)
        return None

    return get


#: (figure, source, experiment kind, getter, target, relative or absolute tolerance, unit)
TARGETS: list[dict[str, Any]] = [
    {
        "figure": "torque–angle period",
        "source": "thesis §4.3.1",
        "experiment": "torque_angle",
        "get": lambda r: r.get("period_deg"),
        "target": 72.0,
        "abs_tol": 5.0,
        "unit": "deg",
    },
    {
        "figure": "free-running speed at 0.25 MPa",
        "source": "NSK EX-203c datasheet",
        "experiment": "torque_speed",
        "get": _free(0.25, "speed_rpm"),
        "target": 22000.0,
        "rel_tol": 0.15,
        "unit": "rpm",
    },
    {
        "figure": "air consumption at 0.25 MPa",
        "source": "NSK EX-203c datasheet",
        "experiment": "torque_speed",
        "get": _free(0.25, "air_NL_min"),
        "target": 42.0,
        "rel_tol": 0.20,
        "unit": "NL/min",
    },
    {
        "figure": "free-running speed at 0.4 MPa",
        "source": "NSK EX-203c datasheet",
        "experiment": "torque_speed",
        "get": _free(0.4, "speed_rpm"),
        "target": 27000.0,
        "rel_tol": 0.15,
        "unit": "rpm",
    },
    {
        "figure": "air consumption at 0.4 MPa",
        "source": "NSK EX-203c datasheet",
        "experiment": "torque_speed",
        "get": _free(0.4, "air_NL_min"),
        "target": 72.0,
        "rel_tol": 0.20,
        "unit": "NL/min",
    },
    *(
        {
            "figure": f"far-end delay, {L:g} m tube",
            "source": "thesis §3.2.3 (L/c)",
            "experiment": "tube_fill",
            "get": _tube(L, "delay_ms"),
            "target": L / SPEED_OF_SOUND * 1e3,
            "rel_tol": 0.15,
            "unit": "ms",
        }
        for L in (1.0, 2.0, 5.0)
    ),
]


def _fmt(v: float, unit: str) -> str:
    if abs(v) >= 1000:
        return f"{v:,.0f} {unit}".replace(",", " ")
    return f"{v:.3g} {unit}"


def compare(kind: str, results: dict) -> list[dict[str, Any]]:
    """Rows ``{figure, source, target, value, passed, simulated}`` for the targets of ``kind``.

    Parameters
    ----------
    kind : str
        The experiment kind (``torque_angle``, ``torque_speed``, ``tube_fill``, ...); kinds without
        targets give no rows.
    results : dict
        That experiment's ``results.json`` content (None counts as empty).

    Returns
    -------
    list of dict
        One row per target of ``kind``, in :data:`TARGETS` order: ``target`` and ``value`` as formatted
        strings with the unit (``value`` an en dash when missing), ``simulated`` the raw value,
        ``passed`` whether it is a finite number within the tolerance.
    """
    rows = []
    for t in TARGETS:
        if t["experiment"] != kind:
            continue
        v = t["get"](results or {})
        if "abs_tol" in t:
            lo, hi = t["target"] - t["abs_tol"], t["target"] + t["abs_tol"]
            tgt = f"{_fmt(t['target'], t['unit'])} ± {t['abs_tol']:g} {t['unit']}"
        else:
            lo, hi = t["target"] * (1 - t["rel_tol"]), t["target"] * (1 + t["rel_tol"])
            tgt = f"{_fmt(t['target'], t['unit'])} ± {t['rel_tol'] * 100:.0f} %"
        ok = isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi
        rows.append(
            {
                "figure": t["figure"],
                "source": t["source"],
                "target": tgt,
                "value": "–" if v is None else _fmt(float(v), t["unit"]),
                "simulated": v,
                "passed": bool(ok),
            }
        )
    return rows
