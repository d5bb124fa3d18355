"""Fuzzing the protocol loader and the CLI: whatever the text, a protocol loads or every problem is one located line.

Hypothesis mutates the example protocols the way a careless user (or a broken
editor) would: lines removed, duplicated or swapped, values replaced by other
YAML (wrong types, huge or tiny numbers, tags, anchors and aliases, flow
collections, deep nesting), keys renamed, control and non-ASCII characters
inserted, the text cut anywhere. The property: ``load_protocol`` returns a
validated protocol or raises :class:`ProtocolError` whose problems each print as
``file:line:col: message`` on one line of bounded length; ``benchctl validate``
exits 0 or 2 and prints no traceback; ``benchctl run --dry-run --set KEY=VALUE``
with random keys and values exits 0 or 2.

CI runs :data:`EXAMPLES` cases per property (a few hundred in all); set
``BENCHCTL_FUZZ_EXAMPLES`` (e.g. 5000) for a longer search.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from benchctl.cli import app
from benchctl.protocol import LoadedProtocol, ProtocolError, load_protocol

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = int(os.environ.get("BENCHCTL_FUZZ_EXAMPLES", "120"))
PROTOCOLS = sorted(p for p in (ROOT / "protocols").glob("*.yaml"))
TEXTS = [p.read_text(encoding="utf-8") for p in PROTOCOLS]
#: A problem line: file, line, column, then a message of one line.
PROBLEM_RE = re.compile(r"^(?P<file>.+?|--set):(?P<line>\d+):(?P<col>\d+): \S.*$")
MAX_MESSAGE_CHARS = 600

FUZZ = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck))

scalars = st.one_of(
    st.sampled_from(
        [
            "yes",
            "no",
            "on",
            "off",
            "~",
            "null",
            "true",
            "False",
            "1:30",
            "0777",
            "0x1F",
            "0o17",
            "1_000",
            "1e308",
            "-1e308",
            "1e-324",
            "5e-324",
            ".inf",
            "-.inf",
            ".nan",
            "2024-01-01",
            "''",
            '""',
            "!!bool 0",
            "!!int abc",
            "!!float x",
            "!!str 1",
            "!!null x",
            "!!binary aGk=",
            "!foo 1",
            "!!python/object:os.system x",
            "&a 1",
            "*a",
            "*undefined",
            "<<: *a",
            "[]",
            "{}",
            "[1, [2, [3]]]",
            "{a: 1, a: 2}",
            "&r [*r]",
            "? [a]",
            "|",
            ">",
            "'unclosed",
            '"unclosed',
            "- x",
            "x: y: z",
            "\t1",
            "1" * 5000,
            "a" * 2000,
            "-0",
            "+.5",
            "9" * 400,
        ]
    ),
    st.integers(min_value=-(10**30), max_value=10**30).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.text(max_size=40).map(lambda s: repr(s)),
)
chars = st.sampled_from(
    [
        "\x00",
        "\x07",
        "\x1b",
        "\x7f",
        "\x85",
        "\u2028",
        "\ufeff",
        "\ud7ff",
        "é",
        "\t",
        "\r",
        "\n",
        ":",
        "-",
        "#",
        "&",
        "*",
        "!",
        "%",
        "@",
        "`",
        "{",
        "[",
        "'",
        '"',
        "|",
        ">",
        "?",
        ",",
    ]
)


@st.composite
def mutated(draw) -> str:
    lines = draw(st.sampled_from(TEXTS)).splitlines()
    for _ in range(draw(st.integers(1, 4))):
        op = draw(
            st.sampled_from(
                ["value", "value", "delete", "duplicate", "swap", "char", "rename", "cut", "nest", "indent", "bomb"]
            )
        )
        if not lines:
            lines = ["x"]
        i = draw(st.integers(0, len(lines) - 1))
        line = lines[i]
        if op == "value" and ":" in line:
            key = line.split(":", 1)[0]
            lines[i] = f"{key}: {draw(scalars)}"
        elif op == "delete":
            del lines[i]
        elif op == "duplicate":
            lines.insert(i, line)
        elif op == "swap":
            j = draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
        elif op == "char":
            k = draw(st.integers(0, len(line)))
            lines[i] = line[:k] + draw(chars) + line[k:]
        elif op == "rename" and ":" in line:
            key, rest = line.split(":", 1)
            lines[i] = key + draw(st.sampled_from(["_", "x", "_deg", "s"])) + ":" + rest
        elif op == "cut":
            k = draw(st.integers(0, len(line)))
            lines = lines[:i] + [line[:k]]
        elif op == "nest":
            depth = draw(st.integers(1, 600))
            lines.insert(i, "deep: " + "[" * depth + "]" * depth)
        elif op == "indent":
            lines[i] = " " * draw(st.integers(1, 5)) + line
        elif op == "bomb":
            n = draw(st.integers(2, 9))
            lines.append("b0: &b0 [x, x, x, x, x, x, x, x, x]")
            lines += [f"b{k}: &b{k} [{', '.join([f'*b{k - 1}'] * 9)}]" for k in range(1, n)]
    return "\n".join(lines) + draw(st.sampled_from(["\n", "", "\n\n"]))


def check_problems(problems) -> None:
    assert problems, "a ProtocolError must name at least one problem"
    for p in problems:
        text = str(p)
        assert "\n" not in text and "\r" not in text, text[:200]
        assert PROBLEM_RE.match(text), text[:200]
        assert len(p.message) <= MAX_MESSAGE_CHARS, text[:200]
        assert p.line >= 1 and p.col >= 1


@FUZZ
@given(text=mutated())
def test_any_mutated_protocol_loads_or_reports_located_one_line_problems(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("fuzz") / "p.yaml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    try:
        loaded = load_protocol(path)
    except ProtocolError as exc:
        check_problems(exc.problems)
    else:
        assert isinstance(loaded, LoadedProtocol)


@FUZZ
@given(data=st.binary(max_size=400))
def test_arbitrary_bytes_load_or_report_located_problems(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("fuzz") / "p.yaml"
    path.write_bytes(data)
    with pytest.raises(ProtocolError) as info:  # no byte string of this size is a valid protocol
        load_protocol(path)
    check_problems(info.value.problems)


keys = st.one_of(
    st.sampled_from(
        [
            "seed",
            "name",
            "backend",
            "bench.supply_bar",
            "bench.tubes.exhaust_m",
            "bench.effects",
            "bench.effects.coulomb_friction.static_Nm",
            "bench.effects.transport_delay.delay_s",
            "bench.effects.nope.x",
            "bench.nope",
            "trials.count",
            "trials.setpoints_deg",
            "trials.move_deg.max",
            "positioning.tolerance_deg",
            "controller.kind",
            "controller",
            "acceptance",
            "sweep",
            "trials.setpoints_deg.0",
            "trials.setpoints_deg.99",
            "a..b",
            ".",
            "",
            "x" * 300,
        ]
    ),
    st.text(alphabet="abcdefghijklmnopqrstuvwxyz_.0123456789", max_size=30),
)


@FUZZ
@given(key=keys, value=scalars, use_eq=st.booleans())
def test_any_set_override_is_applied_or_reported_at_the_set_option(key, value, use_eq):
    override = f"{key}={value}" if use_eq else key + value
    try:
        load_protocol(ROOT / "protocols" / "positioning_0.7m.yaml", [override])
    except ProtocolError as exc:
        check_problems(exc.problems)


runner = CliRunner()


@settings(max_examples=max(10, EXAMPLES // 4), deadline=None, suppress_health_check=list(HealthCheck))
@given(text=mutated())
def test_validate_on_a_mutated_file_exits_0_or_2_without_a_traceback(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("fuzz") / "p.yaml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    res = runner.invoke(app, ["validate", str(path)])
    assert res.exit_code in (0, 2), (res.exit_code, res.output[-2000:], res.exception)
    assert "Traceback" not in res.output
    assert res.exception is None or isinstance(res.exception, SystemExit)


@settings(max_examples=max(10, EXAMPLES // 4), deadline=None, suppress_health_check=list(HealthCheck))
@given(key=keys, value=scalars)
def test_run_dry_run_with_any_set_exits_0_or_2(key, value):
    res = runner.invoke(
        app, ["run", str(ROOT / "protocols" / "positioning_0.7m.yaml"), "--dry-run", "--set", f"{key}={value}"]
    )
    assert res.exit_code in (0, 2), (res.exit_code, res.output[-2000:], res.exception)
    assert res.exception is None or isinstance(res.exception, SystemExit)
