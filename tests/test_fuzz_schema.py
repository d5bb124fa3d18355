"""What ``validate`` accepts, ``run`` can run: protocols drawn from the schema's own bounds.

Hypothesis takes an example protocol, moves one to three of its numbers to
values drawn inside the bounds ``benchctl schema`` publishes for them (edges
included) and switches on simulator effects with parameters drawn inside
:data:`benchctl.sim.effects.BOUNDS`. Whatever validates must give a plan
(``run --dry-run``); for positioning a one-trial run on the simulator must
complete and be analysed (exit 0 or 1, never 3). Values such as a 5e-324 deg
tolerance, a 1e308 s delay or a 1e-300 bar supply once validated and then
failed after the run.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from benchctl import experiments
from benchctl.cli import app
from benchctl.protocol import ProtocolError, json_schema, load_protocol
from benchctl.sim import effects as fx

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = int(os.environ.get("BENCHCTL_FUZZ_EXAMPLES", "120"))
RUNS = max(3, EXAMPLES // 40)
SCHEMA = json_schema()
DEFS = SCHEMA["definitions"]
BASES = {p.name: load_protocol(p).data for p in sorted((ROOT / "protocols").glob("*.yaml"))}


def _deref(node: dict) -> dict:
    while True:
        if "$ref" in node:
            node = DEFS[node["$ref"].rsplit("/", 1)[1]]
        elif "allOf" in node and len(node["allOf"]) == 1 and "properties" not in node:
            node = {**{k: v for k, v in node.items() if k != "allOf"}, **node["allOf"][0]}
        else:
            return node


def _member(node: dict, data: Any) -> dict:
    """The member of a union schema that describes ``data``."""
    node = _deref(node)
    for key in ("anyOf", "oneOf"):
        for m in node.get(key, []):
            m = _deref(m)
            if "allOf" in m:
                m = _deref(m["allOf"][0])
            if data is None and m.get("type") == "null":
                return m
            if isinstance(data, dict) and "properties" in m:
                kind = m["properties"].get("kind", {})
                if "kind" not in data or data["kind"] in kind.get("enum", [kind.get("const")]):
                    return m
            if isinstance(data, (int, float)) and m.get("type") in ("number", "integer"):
                return m
            if isinstance(data, list) and m.get("type") == "array":
                return m
    return node


def numeric_leaves(data: Any, node: dict, path: tuple = ()) -> list[tuple[tuple, dict]]:
    """``(path, schema)`` of every number in ``data`` whose schema has both bounds."""
    node = _member(node, data)
    out = []
    if isinstance(data, dict):
        for k, v in data.items():
            sub = node.get("properties", {}).get(k)
            if sub is not None:
                out += numeric_leaves(v, sub, path + (k,))
    elif isinstance(data, list) and isinstance(node.get("items"), dict):
        for i, v in enumerate(data):
            out += numeric_leaves(v, node["items"], path + (i,))
    elif isinstance(data, (int, float)) and not isinstance(data, bool) and node.get("type") in ("number", "integer"):
        lo = node.get("minimum", node.get("exclusiveMinimum"))
        hi = node.get("maximum", node.get("exclusiveMaximum"))
        if lo is not None and hi is not None:
            out.append((path, node))
    return out


def value_in(node: dict):
    lo = node.get("minimum", node.get("exclusiveMinimum"))
    hi = node.get("maximum", node.get("exclusiveMaximum"))
    if node["type"] == "integer":
        lo = math.ceil(lo) + (1 if "exclusiveMinimum" in node and float(lo).is_integer() else 0)
        hi = math.floor(hi) - (1 if "exclusiveMaximum" in node and float(hi).is_integer() else 0)
        return st.integers(int(lo), int(hi))
    return st.floats(lo, hi, exclude_min="exclusiveMinimum" in node, exclude_max="exclusiveMaximum" in node)


def dotted(path: tuple) -> str:
    return ".".join(str(p) for p in path)


@st.composite
def drawn_protocol(draw, names=tuple(BASES)) -> tuple[str, list[str]]:
    name = draw(st.sampled_from(names))
    data = BASES[name]
    leaves = numeric_leaves(data, DEFS[f"protocol.{data['experiment']}"])
    overrides = []
    for path, node in draw(st.lists(st.sampled_from(leaves), min_size=1, max_size=3, unique_by=lambda x: x[0])):
        overrides.append(f"{dotted(path)}={draw(value_in(node))!r}")
    if "effects" in data.get("bench", {}) and draw(st.booleans()):
        for effect in draw(st.lists(st.sampled_from(sorted(fx.EFFECTS)), max_size=3, unique=True)):
            params = {}
            for p in fx.effect_parameters(effect):
                b = fx.BOUNDS[(effect, p)]
                params[p] = draw(st.floats(b.lo, b.hi))
            if "kinetic_Nm" in params:
                params["kinetic_Nm"] = min(params["kinetic_Nm"], params["static_Nm"])
            overrides.append(f"bench.effects.{effect}={params!r}")
    return name, overrides


runner = CliRunner()
FUZZ = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck))


def test_every_example_protocol_has_bounded_numbers_to_draw():
    for name, data in BASES.items():
        assert numeric_leaves(data, DEFS[f"protocol.{data['experiment']}"]), name


@FUZZ
@given(drawn=drawn_protocol())
def test_a_protocol_that_validates_gives_a_plan(drawn):
    name, overrides = drawn
    try:
        loaded = load_protocol(ROOT / "protocols" / name, overrides)
    except ProtocolError:
        return  # a cross-field check refused the combination: fine, it was refused before running
    plan = experiments.get(loaded.model.experiment).plan(loaded.model)
    assert math.isfinite(plan.simulated_seconds()) and plan.simulated_seconds() > 0
    res = runner.invoke(
        app, ["run", str(ROOT / "protocols" / name), "--dry-run", *[a for o in overrides for a in ("--set", o)]]
    )
    assert res.exit_code == 0, (res.exit_code, res.output[-1500:])


#: A one-trial run kept short: the drawn protocol's numbers, one trial of at most 1.5 s.
SHORT = ["trials.count=1", "trials.timeout_s=1.5", "positioning.within_s=1.5"]


@settings(max_examples=RUNS, deadline=None, suppress_health_check=list(HealthCheck))
@given(drawn=drawn_protocol(names=("positioning_0.7m.yaml", "positioning_5m.yaml")))
def test_a_positioning_protocol_that_validates_runs_one_trial_and_is_analysed(tmp_path_factory, drawn):
    name, overrides = drawn
    overrides = [
        o for o in overrides if not o.startswith(("trials.count=", "trials.timeout_s=", "positioning.within_s="))
    ]
    overrides += SHORT
    try:
        load_protocol(ROOT / "protocols" / name, overrides)
    except ProtocolError:
        return
    out = tmp_path_factory.mktemp("run")
    res = runner.invoke(
        app,
        [
            "run",
            str(ROOT / "protocols" / name),
            "--out",
            str(out),
            "-q",
            "--workers",
            "1",
            "--executor",
            "local",
            *[a for o in overrides for a in ("--set", o)],
        ],
    )
    assert res.exit_code in (0, 1), (overrides, res.exit_code, res.output[-2000:])
    assert "analysis failed" not in res.output
