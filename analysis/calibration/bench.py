"""Full-bench calibration (valve commands in; angle and port pressures out) — not finished.

Planned formulation (see docs/calibration.md): replay every trial from its
primed, at-rest start through :class:`benchctl.sim.Simulator` (rows = trials ×
finite-difference columns), fit the valve conductances and the dry friction,
and score the shaft speed over 20 ms blocks (the angle itself drifts in free
run) together with the port pressures. Until it is written, full-bench data is
refused with a clear message instead of a wrong answer.
"""
from __future__ import annotations

from analysis.calibration.data import CalibrationDataError


class BenchProblem:
    kind = "bench"

    def __init__(self, prep):
        raise CalibrationDataError(
            "full-bench calibration (valve commands in, angle and pressures out) is not implemented yet; "
            "calibrate mechanics-only data (a run with 'torque_drive' and idle valves) instead")
