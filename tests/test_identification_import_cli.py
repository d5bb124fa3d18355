"""`benchctl import` (measured CSV -> run folder) and `benchctl identify` on imported data."""

import json

import numpy as np
import pytest
from scipy.signal import lfilter
from typer.testing import CliRunner

from benchctl.cli import app

runner = CliRunner()


def _import(tmp_path, text, name="data.csv", *args):
    p = tmp_path / name
    p.write_text(text)
    return runner.invoke(app, ["import", str(p), "--out", str(tmp_path / "runs"), *args])


def _only_run(tmp_path):
    runs = [d for d in (tmp_path / "runs").iterdir() if d.is_dir()]
    assert len(runs) == 1
    return runs[0]


def test_import_keeps_known_and_unknown_columns_and_non_uniform_time_as_recorded(tmp_path):
    from analysis.runs import load_run

    res = _import(
        tmp_path,
        "t,u_prop,phi,my_sensor\n0,6,0,0\n0.001,6.1,0.5,1\n0.002,6.2,1.0,2\n0.005,6.2,1.5,3\n",
        "m.csv",
        "--name",
        "bench_day1",
    )
    assert res.exit_code == 0, res.output
    d = _only_run(tmp_path)
    assert "bench_day1" in d.name
    run = load_run(d)
    assert run.manifest["protocol"]["experiment"] == "imported" and run.manifest["status"] == "complete"
    assert list(run.samples["t"]) == [0.0, 0.001, 0.002, 0.005]  # recorded as is, not resampled
    assert list(run.samples["my_sensor"]) == [0.0, 1.0, 2.0, 3.0]  # an unknown column is kept, not dropped
    res = json.loads((d / "results.json").read_text())
    assert res["samples"] == 4 and res["uniform"] is False and res["gaps"] == 1
    assert (d / "figures" / "signals.png").is_file()
    rep = runner.invoke(app, ["report", str(d), "--format", "md"])
    assert rep.exit_code == 0, rep.output
    assert "Imported data" in (d / "report.md").read_text()


@pytest.mark.parametrize(
    "text,line,words",
    [
        ("u,phi\n1,2\n", 1, "no 't' column"),
        ("t,u\n0,1\n0.002,1\n0.001,2\n", 4, "time does not increase"),
        ("t,u_prop\n0,1\n0.001,abc\n", 3, "not a number"),
        ("t,u\n0,1\n0.001,2,3\n", 3, "cells"),
        ("", 1, "empty file"),
    ],
)
def test_bad_csv_is_refused_with_its_line_and_exit_2_without_traceback(tmp_path, text, line, words):
    res = _import(tmp_path, text, "bad.csv")
    assert res.exit_code == 2
    out = " ".join(res.output.split())
    assert f"bad.csv:{line}:" in out and words in out
    assert "Traceback" not in out
    assert not (tmp_path / "runs").exists() or not any((tmp_path / "runs").iterdir())


@pytest.fixture(scope="module")
def known_system_run(tmp_path_factory):
    """An imported CSV from a known OE system y = (0.5 q^-2 + 0.3 q^-3)/(1 - 1.2 q^-1 + 0.5 q^-2) u + white noise."""
    tmp = tmp_path_factory.mktemp("known")
    rng = np.random.default_rng(1)
    N, Ts = 3000, 0.01
    u = np.sign(rng.standard_normal(N))
    y = lfilter([0, 0, 0.5, 0.3], [1, -1.2, 0.5], u) + 0.02 * rng.standard_normal(N)
    p = tmp / "known.csv"
    np.savetxt(
        p, np.c_[np.arange(N) * Ts, u, y, rng.standard_normal(N)], delimiter=",", header="t,volt,resp,aux", comments=""
    )
    res = runner.invoke(app, ["import", str(p), "--out", str(tmp / "runs")])
    assert res.exit_code == 0, res.output
    return next(d for d in (tmp / "runs").iterdir() if d.is_dir())


def _identify(run_dir, *args):
    return runner.invoke(app, ["identify", str(run_dir), "--input", "volt", "--output", "resp", "--no-figures", *args])


def test_identify_recovers_the_known_oe_system_within_its_standard_errors(known_system_run, tmp_path):
    res = _identify(
        known_system_run, "--model", "oe", "--orders", "2,2,2", "--format", "json", "--save", str(tmp_path / "m.json")
    )
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    (m,) = doc["models"]
    assert m["structure"] == "oe" and m["orders"] == [2, 2, 2]
    for name, true in (("B", [0.5, 0.3]), ("F", [-1.2, 0.5])):
        for est, sd, t in zip(m["params"][name], m["std"][name], true):
            assert abs(est - t) < 4 * sd + 1e-3
    assert m["fit_sim_pct"] > 95 and m["independence_passed"] and m["whiteness_passed"]
    from analysis.ident import load_model

    assert load_model(tmp_path / "m.json").orders == (2, 2, 2)


def test_identify_default_set_reports_every_structure_with_the_contract_keys_and_saves_the_chosen(known_system_run):
    res = _identify(known_system_run, "--format", "json")
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert {m["structure"] for m in doc["models"]} == {"arx", "armax", "oe", "bj", "n4sid"}
    for m in doc["models"]:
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
    assert doc["delay_samples"] == 2  # the true system's two-sample delay
    assert doc["chosen"] is not None and doc["order_scan"]
    assert (known_system_run / "model.json").is_file()


@pytest.mark.parametrize(
    "model,orders", [("arx", "2,2"), ("armax", "2,2,1"), ("oe", "1,2,3,4"), ("bj", "1,1,1,1"), ("n4sid", "2,1")]
)
def test_wrong_number_of_orders_for_the_structure_is_exit_2_naming_the_matlab_order_vector(
    known_system_run, model, orders
):
    res = _identify(known_system_run, "--model", model, "--orders", orders)
    assert res.exit_code == 2
    assert model in res.output and "orders" in res.output


def test_unknown_column_is_exit_2_listing_the_available_columns(known_system_run):
    res = runner.invoke(app, ["identify", str(known_system_run), "--input", "volts", "--output", "resp"])
    assert res.exit_code == 2
    out = " ".join(res.output.split())
    assert "volts" in out and "volt" in out and "resp" in out and "aux" in out
