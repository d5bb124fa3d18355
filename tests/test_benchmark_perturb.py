"""The independent-calibration benchmark's bookkeeping: perturbed copies are grouped by their record
and a record is stable only when every copy adds the same effects; its options refuse what they do
not apply to."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _bench():
    spec = importlib.util.spec_from_file_location(
        "calibration_independent", ROOT / "benchmarks" / "calibration_independent.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _row(effect, seed, copy, added, J_err):
    case = dict(effect=effect, size=1.0, scale=1.0, seed=seed, rate_hz=1000.0, prony=True, duration_s=20.0)
    name = f"{effect}_s{seed}" + (f"_p{copy}" if copy else "")  # as run_case names the copies
    run = {"case": dict(case, perturb=copy), "name": name, "result": {}}
    return run, {"added": added, "param_err": {"J": J_err, "c": 0.0, "f": 0.0}}


def test_a_record_is_stable_only_when_every_perturbed_copy_adds_the_same_effects():
    ci = _bench()
    rows = [
        _row("torque_offset", 0, 0, ["torque_offset"], -0.010),
        _row("torque_offset", 0, 1, ["torque_offset"], -0.012),
        _row("torque_offset", 0, 2, ["torque_offset"], -0.011),
        _row("torque_ripple", 1, 0, ["torque_ripple"], 0.02),
        _row("torque_ripple", 1, 1, ["torque_ripple", "coulomb_friction"], -0.01),
        _row("torque_ripple", 1, 2, ["torque_ripple"], 0.03),
    ]
    lines, stats = ci.perturb_summary(rows)
    assert stats["records"] == 2 and stats["stable"] == 1
    assert stats["J_spread_max"] == pytest.approx(0.04)
    ripple = next(x for x in lines if x.startswith("| torque_ripple_s1 |"))
    assert "2/3" in ripple and "torque_ripple + coulomb_friction ×1" in ripple


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--label", "LuGre"], "--label"),
        (["--setups", "--friction", "lugre"], "--friction"),
        (["--perturb", "-1"], "--perturb"),
    ],
)
def test_options_that_do_not_apply_are_refused_before_anything_runs(argv, message, capsys):
    ci = _bench()
    with pytest.raises(SystemExit) as e:
        ci.main(argv + ["--benchctl", "/bin/true"])
    assert e.value.code == 2
    assert message in capsys.readouterr().err
