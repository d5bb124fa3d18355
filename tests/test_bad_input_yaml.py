"""Hostile protocol files: the YAML layer reports each one at its position and never crashes or hangs.

Every case here once gave a traceback, a segfault or a silent misreading: explicit
tags with values not of their form (``KeyError``/``ValueError``), control bytes
(``ReaderError``, raised before the position loader's ``try``), deep nesting and
recursive aliases (``RecursionError``), an alias bomb (``MemoryError`` after 50 s
or a segfault: a position was stored for every expanded path), ``/dev/zero``
(read forever), YAML 1.1 readings (``yes`` a boolean, ``1:30`` the number 90).
"""

from __future__ import annotations

import time

import pytest

from benchctl.protocol import ProtocolError, load_protocol, validate_files
from benchctl.protocol.yamlpos import MAX_ALIAS_NODES, MAX_DEPTH, load_with_positions

VALID = """\
name: test_protocol
experiment: positioning
seed: 0
bench:
  supply_bar: 4.0
controller:
  kind: pid
  kp_V_per_deg: 0.5
trials:
  count: 10
  move_deg: {min: 5.0, max: 90.0}
  timeout_s: 15.0
positioning:
  tolerance_deg: 1.0
  within_s: 10.0
acceptance:
  min_success_rate: 0.9
"""


def problems(tmp_path, text: str | bytes, overrides=()) -> list[str]:
    path = tmp_path / "p.yaml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(ProtocolError) as info:
        load_protocol(path, overrides)
    return [str(p) for p in info.value.problems]


@pytest.mark.parametrize(
    "line, expected",
    [
        ("seed: !!bool 0", "3:7: '0' is not true or false"),
        ("seed: !!int abc", "3:7: 'abc' is not an integer"),
        ("seed: !!float abc", "3:7: 'abc' is not a number"),
        ("seed: !!null 3", "3:7: '3' is not null"),
        ("seed: !!binary aGVsbG8=", "3:7: tag !!binary is not allowed on a scalar"),
        ("seed: !!python/object:os.system ls", "3:7: tag !!python/object:os.system is not allowed"),
        ("seed: !local 1", "3:7: tag !local is not allowed"),
        ("seed: !!set {a, b}", "3:7: tag !!set is not allowed on a mapping"),
    ],
)
def test_a_tag_other_than_the_standard_scalar_ones_or_a_value_not_of_its_form_is_reported_at_it(
    tmp_path, line, expected
):
    (found,) = problems(tmp_path, VALID.replace("seed: 0", line))
    assert found.startswith(f"{tmp_path / 'p.yaml'}:{expected}")


@pytest.mark.parametrize("byte, name", [("\x00", "NUL"), ("\x07", "BEL"), ("\x1b", "ESC")])
def test_control_bytes_are_reported_at_their_line_and_column(tmp_path, byte, name):
    (found,) = problems(tmp_path, VALID.replace("name: test_protocol", f"name: test{byte}protocol"))
    assert (
        found == f"{tmp_path / 'p.yaml'}:1:11: control character U+{ord(byte):04X} ({name}) is not allowed in "
        f"YAML text; remove it"
    )


def test_every_control_byte_is_reported_up_to_ten(tmp_path):
    found = problems(tmp_path, VALID + "x: '" + "\x07" * 30 + "'\n")
    assert len(found) == 11 and found[-1].endswith("and 20 more control characters (is this a text file?)")


@pytest.mark.parametrize("text", ["a: " + "[" * 600 + "]" * 600, "".join("  " * i + f"k{i}:\n" for i in range(500))])
def test_nesting_deeper_than_the_limit_is_refused_not_a_recursion_error(tmp_path, text):
    (found,) = problems(tmp_path, text)
    assert f"nested more than {MAX_DEPTH} levels deep" in found


@pytest.mark.parametrize("text", ["a: &a [*a]", "a: &a {b: *a}", "a: &a [1, [2, *a]]"])
def test_a_recursive_alias_is_refused_at_the_alias(tmp_path, text):
    (found,) = problems(tmp_path, text)
    assert "recursive alias *a" in found and found.startswith(f"{tmp_path / 'p.yaml'}:1:")


def test_an_alias_bomb_is_refused_in_milliseconds(tmp_path):
    bomb = "a0: &a0 [x, x, x, x, x, x, x, x, x]\n" + "".join(
        f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]\n" for i in range(1, 9)
    )
    start = time.perf_counter()
    (found,) = problems(tmp_path, bomb)
    assert time.perf_counter() - start < 5  # was MemoryError after ~50 s, or a segfault
    assert f"at most {MAX_ALIAS_NODES} are accepted" in found


def test_positions_are_recorded_once_per_node_not_per_expanded_path():
    doc = load_with_positions("base: &b {x: 1, y: [1, 2]}\none: *b\ntwo: *b\n")
    assert doc.data["two"] == {"x": 1, "y": [1, 2]}
    assert doc.positions[("two",)].line == 3  # the alias itself
    assert ("two", "x") not in doc.positions  # not expanded: located at the alias
    assert doc.positions[("base", "y", 1)].line == 1


def test_an_alias_under_an_override_does_not_change_its_other_uses(tmp_path):
    text = (
        VALID.replace("  move_deg: {min: 5.0, max: 90.0}", "  move_deg: &m {min: 5.0, max: 90.0}")
        + "sweep:\n  tube_length_m: [0.7]\n"
    )
    path = tmp_path / "p.yaml"
    path.write_text(text)
    loaded = load_protocol(path, ["trials.move_deg.max=45"])
    assert loaded.model.trials.move_deg.max == 45


def test_dev_zero_is_refused_instead_of_read_forever():
    (found,) = validate_files(["/dev/zero"])
    assert str(found).startswith("/dev/zero:1:1: the file is larger than")


def test_a_long_document_is_refused_with_its_own_message(tmp_path):
    (found,) = problems(tmp_path, "# " + "x" * 1_100_000 + "\n" + VALID)
    assert "characters; at most 1000000 are accepted" in found


@pytest.mark.parametrize(
    "value, got",
    [("yes", "'yes'"), ("on", "'on'"), ("1:30", "'1:30'"), ("0b11", "'0b11'"), ("2024-01-01", "'2024-01-01'")],
)
def test_yaml_1_1_readings_stay_text_and_are_reported_as_such(tmp_path, value, got):
    (found,) = problems(tmp_path, VALID.replace("count: 10", f"count: {value}"))
    assert found.endswith(f"trials.count: expected an integer, got {got}")


def test_a_100000_character_value_is_abbreviated_in_its_message(tmp_path):
    (found,) = problems(tmp_path, VALID.replace("name: test_protocol", "name: " + "a" * 100_000))
    assert len(found) < 400 and "(100000 characters)" in found


@pytest.mark.parametrize(
    "override, expected",
    [
        (
            "seed=!!float x",
            "--set:1:1: --set seed=!!float x: the value '!!float x' is not valid YAML ('x' is not a number)",
        ),
        ("bench.nope=1", "--set:1:1: --set bench.nope=1: unknown key 'nope' in bench"),
        (
            "bench.effects.nope.x=1",
            "--set:1:1: --set bench.effects.nope.x=1: bench.effects.nope: unknown effect 'nope'",
        ),
        (
            "bench.effects.coulomb_friction.static_Nm=-1",
            "--set:1:1: --set bench.effects.coulomb_friction.static_Nm=-1: -1 N·m is outside 0 to 2 N·m",
        ),
        (
            "seed=1000000000000000000000000000000",
            "--set:1:1: --set seed=1000000000000000000000000000000: 1000000...(31 digits)",
        ),
        ("trials.setpoints_deg=[1e308]", "--set:1:1: --set trials.setpoints_deg=[1e308]: "),
    ],
)
def test_override_problems_are_reported_at_the_set_option(tmp_path, override, expected):
    found = problems(tmp_path, VALID, [override])
    assert any(p.startswith(expected) for p in found), found


@pytest.mark.parametrize("line", ["  tolerance_deg: 5e-324", "  tolerance_deg: 0"])
def test_a_tolerance_finer_than_the_encoder_can_resolve_is_refused(tmp_path, line):
    (found,) = problems(tmp_path, VALID.replace("  tolerance_deg: 1.0", line))
    assert "must be at least 0.01 deg" in found


@pytest.mark.parametrize(
    "effect, param, value",
    [
        ("coulomb_friction", "static_Nm", -1e-3),
        ("stribeck_friction", "kinetic_Nm", -1e-3),
        ("transport_delay", "delay_s", -0.001),
        ("transport_delay", "delay_s", 1e308),
        ("valve_deadband", "threshold_V", -0.1),
        ("vane_leakage", "conductance_kg_s_Pa", -1e-12),
        ("backlash", "gap_deg", -1.0),
        ("supply_droop", "time_constant_s", 0.0),
    ],
)
def test_effect_parameters_outside_their_physical_range_are_refused(tmp_path, effect, param, value):
    text = VALID.replace("  supply_bar: 4.0", f"  supply_bar: 4.0\n  effects:\n    {effect}: {{{param}: {value!r}}}")
    (found,) = problems(tmp_path, text)
    assert found.startswith(f"{tmp_path / 'p.yaml'}:7:") and f"bench.effects.{effect}.{param}: " in found
    assert "is outside" in found


@pytest.mark.parametrize("line", ["name: " + "9" * 400, "experiment: " + "9" * 400, "seed: " + "9" * 400])
def test_a_400_digit_integer_is_reported_with_its_digits_cut_not_an_overflow(tmp_path, line):
    # found by tests/test_fuzz_protocol.py: formatting the value as a float raised OverflowError
    key = line.split(":")[0]
    found = problems(tmp_path, VALID.replace(f"{key}: " + VALID.split(f"{key}: ")[1].split("\n")[0], line))
    assert any("9999999...(400 digits)" in p for p in found), found
