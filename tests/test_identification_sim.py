"""On the simulator: identified models from 0.7 m and 5 m tubes differ as the tube physics says.

Longer tubes delay the pressure change at the motor (transport L/c plus filling
of the tube volume, docs/model.md "Tubes"): the 5 m model must show the larger
input delay and the lower bandwidth. The slowest identification test (about 25 s): short chirps and a
short PRBS, not the thesis' full-size excitation.
"""

from pathlib import Path

import pytest

from analysis.experiments import identification as ident
from analysis.runs import load_run
from benchctl import experiments
from benchctl.protocol import load_protocol
from benchctl.runner import execute

PROTOCOLS = Path(__file__).resolve().parents[1] / "protocols"
SHORT = [
    "chirp.f0_hz=0.5",
    "chirp.f1_hz=15",
    "chirp.duration_s=3",
    "chirp.rest_s=1",
    "chirp.repeats=3",
    "chirp.discard=1",
    "operating_point.settle_s=1.5",
    "prbs.n_bits=7",
    "prbs.bit_ms=20",
    "prbs.periods=2",
    "prbs.discard=1",
    "prbs.settle_s=1.0",
]


def _identified(tmp_path, name):
    lp = load_protocol(PROTOCOLS / f"{name}.yaml", SHORT)
    plan = experiments.get("identification").plan(lp.model)
    out = execute(
        plan,
        protocol=lp.data,
        protocol_path=None,
        backend="sim",
        backend_options={"workers": 1},
        runs_root=tmp_path,
        seed=lp.model.seed,
    )
    assert out.status == "complete", out.reason
    run = load_run(out.run_dir)
    res = ident.analyse(run, figures=False)["results"]
    return out.run_dir, res


@pytest.fixture(scope="module")
def both(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sim_ident")
    return {name: _identified(tmp, f"identification_{name}") for name in ("0.7m", "5m")}


def test_5m_tubes_give_a_larger_delay_and_a_lower_bandwidth_than_0p7m(both):
    (_, short), (_, long_) = both["0.7m"], both["5m"]
    assert long_["delay_s"] > short["delay_s"]
    assert long_["bandwidth_hz"] is not None and short["bandwidth_hz"] is not None
    assert long_["bandwidth_hz"] < short["bandwidth_hz"]


def test_identification_run_reports_every_model_and_saves_a_loadable_phi_model_that_integrates(both):
    import numpy as np

    from analysis.ident import load_model

    run_dir, res = both["0.7m"]
    assert res["preprocessing"] == "diff" and res["operating_point"]["speed_min_rad_s"] > 0  # shaft kept turning
    assert {m["structure"] for m in res["models"]} == set(ident.DEFAULT_SET)
    for m in res["models"]:
        assert {
            "structure",
            "orders",
            "fit_sim_pct",
            "fit_1step_pct",
            "aic",
            "whiteness_passed",
            "independence_passed",
            "params",
        } <= set(m)
    chosen = res["models"][res["chosen"]]
    assert chosen["fit_sim_pct"] > 0
    m = load_model(run_dir / "model.json")
    # G = phi/u_p integrates: a pole at z = 1, and a step in u ramps phi
    assert np.min(np.abs(m.pole() - 1.0)) < 1e-9
    y = m.simulate(np.ones(400))
    assert np.all(np.diff(y[-50:]) > 0) if chosen["continuous"]["dc_gain"] > 0 else True
    assert m.report["signals"]["output"] == "phi"
