"""Protocol validation: every problem of a file is reported at its file:line:col, in physical terms.

Each test writes a protocol to ``tmp_path`` and checks the exact position
prefix and the wording the user sees. ``VALID`` below is a correct protocol;
tests change single lines of it, so its line numbers are the ones asserted.
"""

from __future__ import annotations

import sys
import textwrap

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from benchctl import experiments
from benchctl.plan import BenchSetup
from benchctl.protocol import (
    LoadedProtocol,
    Problem,
    ProtocolError,
    load_protocol,
    parse_override,
    validate_files,
)
from benchctl.protocol.common import BenchConfig

VALID = """\
name: test_protocol
experiment: positioning
bench:
  supply_bar: 4.0
  tubes:
    inlet_a_m: 0.7
    inlet_b_m: 0.7
    exhaust_m: 0.7
  prony_brake:
    static_mNm: 7.32
    kinetic_mNm: 5.37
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


def edit(old: str, new: str, text: str = VALID) -> str:
    """``VALID`` with the one line containing ``old`` replaced by ``new`` (indentation kept)."""
    lines = text.splitlines(keepends=True)
    hits = [i for i, line in enumerate(lines) if old in line]
    assert len(hits) == 1, f"{old!r} matches lines {hits}"
    i = hits[0]
    indent = lines[i][: len(lines[i]) - len(lines[i].lstrip())]
    lines[i] = "".join(indent + part + "\n" for part in new.split("\n")) if new else ""
    return "".join(lines)


def write(tmp_path, text: str, name: str = "protocol.yaml") -> str:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return str(path)


def problems_of(path: str, overrides=()) -> list[str]:
    with pytest.raises(ProtocolError) as info:
        load_protocol(path, overrides)
    return [str(p) for p in info.value.problems]


def only_problem(path: str, overrides=()) -> str:
    found = problems_of(path, overrides)
    assert len(found) == 1, found
    return found[0]


# ----------------------------------------------------------------------------- valid protocols


def test_valid_protocol_loads_into_the_positioning_model_with_defaults_resolved(tmp_path):
    path = write(tmp_path, VALID)
    loaded = load_protocol(path)
    assert isinstance(loaded, LoadedProtocol)
    assert loaded.model.experiment == "positioning"
    assert loaded.data["trials"]["start"] == "random"  # default filled in
    assert loaded.data["bench"]["tubes"]["inner_diameter_mm"] == 2.5
    assert loaded.data["controller"]["kind"] == "pid"
    assert str(loaded.path) == path


@pytest.mark.parametrize("name", ["positioning_5m.yaml", "positioning_0.7m.yaml"])
def test_example_protocols_are_valid(name):
    loaded = load_protocol(f"protocols/{name}")
    assert loaded.model.experiment == "positioning"
    assert validate_files([f"protocols/{name}"]) == []


def test_bench_converts_to_si_setup_with_absolute_supply_pressure():
    bench = BenchConfig.model_validate(
        {
            "supply_bar": 4.0,
            "tubes": {"inlet_a_m": 5, "inlet_b_m": 5, "exhaust_m": 1, "inner_diameter_mm": 2.5},
            "prony_brake": {"static_mNm": 7.32, "kinetic_mNm": 5.37},
            "nps_load": {},
            "effects": {"coulomb_friction": {"static_Nm": 0.001}},
        }
    )
    setup = bench.to_setup()
    assert isinstance(setup, BenchSetup)
    assert setup.p_supply_pa == pytest.approx(4.0e5 + 101325)
    assert (setup.tube_a_m, setup.tube_b_m, setup.tube_exhaust_m) == (5, 5, 1)
    assert setup.tube_inner_diameter_m == pytest.approx(2.5e-3)
    assert setup.prony_static_Nm == pytest.approx(7.32e-3)
    assert setup.prony_kinetic_Nm == pytest.approx(5.37e-3)
    assert setup.nps_load == pytest.approx({"spring_preload_Nm": 3e-3, "static_Nm": 7.32e-3, "kinetic_Nm": 5.5e-3})
    assert setup.effects == {"coulomb_friction": {"static_Nm": 0.001}}


def test_problem_prints_as_file_line_col_message():
    assert str(Problem("p.yaml", 3, 5, "boom")) == "p.yaml:3:5: boom"


# ----------------------------------------------------------------------------- unknown keys, types, missing keys


def test_unknown_key_is_reported_at_the_key_with_did_you_mean(tmp_path):
    path = write(tmp_path, edit("tolerance_deg: 1.0", "tolerence_deg: 1.0"))
    found = problems_of(path)
    assert f"{path}:20:3: unknown key 'tolerence_deg' in positioning (did you mean 'tolerance_deg'?)" in found
    # the real key is now missing, reported at its section
    assert any(p.startswith(f"{path}:19:1: missing required key 'tolerance_deg' in positioning") for p in found)


def test_unknown_key_without_close_match_lists_the_valid_keys(tmp_path):
    path = write(tmp_path, edit("supply_bar: 4.0", "supply_bar: 4.0\ncolour: blue"))
    assert only_problem(path) == (
        f"{path}:5:3: unknown key 'colour' in bench (valid keys: supply_bar, tubes, prony_brake, nps_load, effects)"
    )


def test_wrong_type_is_reported_at_the_value(tmp_path):
    path = write(tmp_path, edit("count: 10", "count: ten"))
    assert only_problem(path) == f"{path}:16:10: trials.count: expected an integer, got 'ten'"


@pytest.mark.parametrize(
    "text, got", [('"10"', "'10'"), ("true", "true"), ("yes", "'yes'"), ("1:30", "'1:30'"), ("10.5", "10.5")]
)
def test_count_is_not_silently_coerced_from_other_types(tmp_path, text, got):
    path = write(tmp_path, edit("count: 10", f"count: {text}"))
    assert only_problem(path) == f"{path}:16:10: trials.count: expected an integer, got {got}"


def test_a_section_given_as_a_scalar_is_reported_as_not_a_mapping(tmp_path):
    text = edit("inlet_a_m: 0.7", "", edit("inlet_b_m: 0.7", "", edit("exhaust_m: 0.7", "")))
    path = write(tmp_path, edit("tubes:", "tubes: 5", text))
    assert only_problem(path) == f"{path}:5:10: bench.tubes: expected a mapping (indented 'key: value' lines), got 5"


def test_literal_choice_misspelt_gets_did_you_mean(tmp_path):
    path = write(tmp_path, edit("count: 10", "count: 10\nstart: rnadom"))
    assert only_problem(path) == (
        f"{path}:17:10: trials.start: expected one of 'random', 'previous', got 'rnadom' (did you mean 'random'?)"
    )


def test_missing_required_key_is_reported_at_its_parent_mapping(tmp_path):
    path = write(tmp_path, edit("count: 10", ""))
    assert only_problem(path) == f"{path}:15:1: missing required key 'count' in trials: number of trials"


def test_missing_section_is_reported_at_top_level(tmp_path):
    text = edit("min_success_rate: 0.9", "", edit("acceptance:", ""))
    path = write(tmp_path, text)
    assert only_problem(path).startswith(f"{path}:1:1: missing required key 'acceptance' at top level")


def test_unknown_controller_kind_gets_did_you_mean(tmp_path):
    path = write(tmp_path, edit("kind: pid", "kind: pdi"))
    msg = only_problem(path)
    assert msg.startswith(f"{path}:13:9: controller.kind: unknown controller kind 'pdi' (did you mean 'pid'?); known: ")
    assert "'pid'" in msg.split("known:")[1]


def test_missing_controller_kind_is_reported_at_the_controller(tmp_path):
    path = write(tmp_path, edit("kind: pid", ""))
    msg = only_problem(path)
    assert msg.startswith(f"{path}:12:1: missing required key 'kind' in controller (one of: ")
    assert "'pid'" in msg.split("one of:")[1]


def test_controller_gain_out_of_range_is_reported_at_the_value(tmp_path):
    path = write(tmp_path, edit("kp_V_per_deg: 0.5", "kp_V_per_deg: 200.0"))
    assert only_problem(path) == f"{path}:14:17: controller.kp_V_per_deg: 200.0 V/deg is above the maximum of 100 V/deg"


def test_bad_effect_name_is_reported_at_the_name(tmp_path):
    path = write(tmp_path, edit("supply_bar: 4.0", "supply_bar: 4.0\neffects:\n  Coulomb-Friction: {}"))
    assert only_problem(path).startswith(f"{path}:6:5: bench.effects: 'Coulomb-Friction': effect names are lower-case")


# ----------------------------------------------------------------------------- physical ranges


def test_supply_above_6_bar_gauge_is_rejected_at_its_line(tmp_path):
    path = write(tmp_path, edit("supply_bar: 4.0", "supply_bar: 7.0"))
    assert only_problem(path).startswith(
        f"{path}:4:15: bench.supply_bar: 7.0 bar gauge is above the 6 bar limit of the bench"
    )


def test_supply_of_6_bar_gauge_is_accepted(tmp_path):
    load_protocol(write(tmp_path, edit("supply_bar: 4.0", "supply_bar: 6")))


@pytest.mark.parametrize("value", ["0", "-1.0", "1e-300", "0.4"])
def test_supply_at_or_near_atmospheric_is_rejected(tmp_path, value):
    # 1e-300 bar gauge would run the bench at exactly atmospheric pressure: nothing drives the motor
    path = write(tmp_path, edit("supply_bar: 4.0", f"supply_bar: {value}"))
    message = only_problem(path)
    assert message.startswith(f"{path}:4:15: bench.supply_bar: {value} bar gauge: the supply must be above")
    assert "at least 0.5 bar gauge" in message


@pytest.mark.parametrize("value", ["-1.0", "20.5"])
def test_tube_length_outside_0_to_20_m_is_rejected_at_its_line(tmp_path, value):
    path = write(tmp_path, edit("exhaust_m: 0.7", f"exhaust_m: {value}"))
    assert only_problem(path) == (
        f"{path}:8:16: bench.tubes.exhaust_m: {value} m: tube length must be between 0 and 20 m"
    )


@pytest.mark.parametrize("value", ["0", "0.0", "-0.5", "5e-324", "0.001"])
def test_tolerance_below_a_hundredth_of_a_degree_is_rejected(tmp_path, value):
    # the encoder resolves 0.18 deg; 5e-324 deg was accepted and the run's analysis then failed
    path = write(tmp_path, edit("tolerance_deg: 1.0", f"tolerance_deg: {value}"))
    assert only_problem(path).startswith(
        f"{path}:20:18: positioning.tolerance_deg: {value} deg: the positioning tolerance must be at least 0.01 deg"
    )


def test_prony_kinetic_above_static_is_rejected_at_kinetic(tmp_path):
    path = write(tmp_path, edit("kinetic_mNm: 5.37", "kinetic_mNm: 8.0"))
    message = only_problem(path)
    assert message.startswith(f"{path}:11:18: bench.prony_brake.kinetic_mNm: 8 mN·m is above static_mNm = 7.32 mN·m")
    assert "cannot exceed" in message


def test_prony_default_kinetic_above_a_low_static_is_reported_at_the_brake(tmp_path):
    text = edit("kinetic_mNm: 5.37", "", edit("static_mNm: 7.32", "static_mNm: 3.0"))
    message = only_problem(write(tmp_path, text))
    assert ":9:3: bench.prony_brake.kinetic_mNm: 5.37 mN·m is above static_mNm = 3 mN·m" in message
    assert "default" in message


def test_within_s_longer_than_the_trial_timeout_is_rejected(tmp_path):
    path = write(tmp_path, edit("within_s: 10.0", "within_s: 20.0"))
    assert only_problem(path).startswith(
        f"{path}:21:13: positioning.within_s: 20 s is longer than trials.timeout_s = 15 s"
    )


def test_trials_need_exactly_one_of_move_deg_and_setpoints_deg(tmp_path):
    neither = write(tmp_path, edit("move_deg: {min: 5.0, max: 90.0}", ""), "neither.yaml")
    assert only_problem(neither).startswith(f"{neither}:15:1: trials: needs one of 'move_deg'")
    both = write(tmp_path, edit("timeout_s: 15.0", "timeout_s: 15.0\nsetpoints_deg: [10, 20]"), "both.yaml")
    assert only_problem(both) == (
        f"{both}:19:18: trials.setpoints_deg: give either 'move_deg' or 'setpoints_deg', not both"
    )


def test_move_range_with_max_below_min_is_rejected_at_max(tmp_path):
    path = write(tmp_path, edit("move_deg: {min: 5.0, max: 90.0}", "move_deg: {min: 50.0, max: 9.0}"))
    assert only_problem(path) == f"{path}:17:30: trials.move_deg.max: max = 9 deg is below min = 50 deg"


# ----------------------------------------------------------------------------- YAML-level problems


def test_yaml_syntax_error_is_reported_at_the_error_mark(tmp_path):
    path = write(tmp_path, edit("count: 10", "count: [10"))
    message = only_problem(path)
    assert message.startswith(f"{path}:17:")
    assert "YAML syntax error" in message and "flow sequence" in message


def test_tab_indentation_is_a_syntax_error_at_its_line(tmp_path):
    path = write(tmp_path, VALID.replace("  count: 10", "\tcount: 10"))
    message = only_problem(path)
    assert message.startswith(f"{path}:16:1: YAML syntax error")
    assert message.endswith("(indent with spaces: YAML does not allow tabs)")


def test_duplicate_key_is_reported_at_the_second_occurrence(tmp_path):
    path = write(tmp_path, edit("count: 10", "count: 10\ncount: 20"))
    assert only_problem(path) == (
        f"{path}:17:3: duplicate key 'count' in trials "
        "(first given on line 16; YAML would silently keep only the last one)"
    )


def test_top_level_that_is_not_a_mapping_is_rejected(tmp_path):
    path = write(tmp_path, "- name: x\n- experiment: positioning\n")
    assert only_problem(path) == (
        f"{path}:1:1: the top level of a protocol must be a mapping (name:, experiment:, bench:, ...), got a list"
    )


def test_empty_file_is_rejected(tmp_path):
    assert only_problem(write(tmp_path, "# nothing\n")).endswith(
        "the file is empty; a protocol is a mapping with keys such as name:, experiment:, bench:"
    )


def test_unknown_experiment_gets_did_you_mean(tmp_path):
    path = write(tmp_path, edit("experiment: positioning", "experiment: positoning"))
    msg = only_problem(path)
    assert msg.startswith(
        f"{path}:2:13: experiment: unknown experiment kind 'positoning' (did you mean 'positioning'?); known kinds: "
    )
    assert "'positioning'" in msg.split("known kinds:")[1]


def test_unknown_experiment_still_reports_problems_in_the_common_sections(tmp_path):
    text = edit("supply_bar: 4.0", "supply_bar: 7.0", edit("experiment: positioning", "experiment: torque_angel"))
    found = problems_of(write(tmp_path, text))
    assert [p.split(": ", 2)[1] for p in found] == ["experiment", "bench.supply_bar"]


def test_several_problems_in_one_file_are_all_reported_sorted_by_line(tmp_path):
    text = VALID
    for old, new in [
        ("tolerance_deg: 1.0", "tolerance_deg: 0"),
        ("supply_bar: 4.0", "supply_bar: 7.0"),
        ("count: 10", "count: ten"),
        ("exhaust_m: 0.7", "exhaust_m: -1.0"),
        ("kind: pid", "kind: pid\nkp: 1"),
    ]:
        text = edit(old, new, text)
    found = problems_of(write(tmp_path, text))
    assert [p.split(":")[1] for p in found] == ["4", "8", "14", "17", "21"]
    assert found[2].endswith("unknown key 'kp' in controller (did you mean 'kp_V_per_deg'?)")


def test_problems_never_surface_as_a_traceback_for_non_string_keys(tmp_path):
    path = write(tmp_path, edit("count: 10", "count: 10\n1: 2"))
    assert only_problem(path) == f"{path}:17:3: key 1 in trials is not a name: keys must be text"


# ----------------------------------------------------------------------------- --set overrides


def test_set_override_is_applied_and_typed_by_yaml(tmp_path):
    path = write(tmp_path, VALID)
    loaded = load_protocol(path, ["trials.count=20", "bench.tubes.exhaust_m=5", "trials.direction=positive"])
    assert loaded.model.trials.count == 20
    assert loaded.data["bench"]["tubes"]["exhaust_m"] == 5.0
    assert loaded.data["trials"]["direction"] == "positive"


def test_set_override_may_create_a_key_absent_from_the_file(tmp_path):
    loaded = load_protocol(write(tmp_path, VALID), ["rig.port=852", "bench.nps_load={}"])
    assert loaded.model.rig.port == 852
    assert loaded.model.bench.nps_load.spring_preload_mNm == 3.0


def test_set_override_later_wins(tmp_path):
    loaded = load_protocol(write(tmp_path, VALID), ["trials.count=20", "trials.count=30"])
    assert loaded.model.trials.count == 30


def test_set_creating_an_unknown_key_is_reported_with_did_you_mean(tmp_path):
    path = write(tmp_path, VALID)
    assert only_problem(path, ["positioning.tolerence_deg=0.5"]) == (
        "--set:1:1: --set positioning.tolerence_deg=0.5: "
        "unknown key 'tolerence_deg' in positioning (did you mean 'tolerance_deg'?)"
    )


def test_set_bad_value_is_reported_against_the_override_not_the_file(tmp_path):
    path = write(tmp_path, VALID)
    assert (
        only_problem(path, ["trials.count=abc"]) == "--set:1:1: --set trials.count=abc: expected an integer, got 'abc'"
    )
    assert only_problem(path, ["bench.supply_bar=7"]).startswith(
        "--set:1:1: --set bench.supply_bar=7: 7 bar gauge is above the 6 bar limit of the bench"
    )


def test_set_of_a_whole_section_names_the_inner_key(tmp_path):
    path = write(tmp_path, VALID)
    assert only_problem(path, ["bench.tubes={exhaust_m: 30}"]) == (
        "--set:1:1: --set bench.tubes={exhaust_m: 30}: bench.tubes.exhaust_m: 30 m: "
        "tube length must be between 0 and 20 m"
    )


def test_file_problems_come_before_override_problems(tmp_path):
    path = write(tmp_path, edit("supply_bar: 4.0", "supply_bar: 7.0"))
    found = problems_of(path, ["trials.count=0"])
    assert found[0].startswith(f"{path}:4:15: ")
    assert found[1] == "--set:1:1: --set trials.count=0: 0 is below the minimum of 1"


@pytest.mark.parametrize(
    "override, reason",
    [
        ("trials.count", "no '='"),
        ("=20", "key before '=' is empty"),
        ("trials..count=20", "empty part"),
        ("trials.count.max=20", "trials.count is not a mapping (it is 10)"),
        ("trials.count=[20", "is not valid YAML"),
    ],
)
def test_malformed_set_is_reported_quoting_the_override(tmp_path, override, reason):
    message = only_problem(write(tmp_path, VALID), [override])
    assert message.startswith(f"--set:1:1: --set {override}: ")
    assert reason in message


def test_parse_override_types_the_value_like_yaml():
    assert parse_override("trials.count=20") == (("trials", "count"), 20)
    assert parse_override("name=a=b") == (("name",), "a=b")
    assert parse_override("trials.setpoints_deg=[10, -10]") == (("trials", "setpoints_deg"), [10, -10])


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(p=st.floats(min_value=-10, max_value=20, allow_nan=False))
def test_supply_override_is_accepted_exactly_in_the_0_5_to_6_bar_gauge_window(tmp_path, p):
    path = write(tmp_path, VALID)
    if 0.5 <= p <= 6:
        loaded = load_protocol(path, [f"bench.supply_bar={p!r}"])
        assert loaded.model.bench.to_setup().p_supply_pa == pytest.approx(p * 1e5 + 101325)
    else:
        message = only_problem(path, [f"bench.supply_bar={p!r}"])
        assert message.startswith(f"--set:1:1: --set bench.supply_bar={p!r}: ")
        assert "bar gauge" in message


# ----------------------------------------------------------------------------- validate_files


def test_validate_files_reports_every_file(tmp_path):
    good = write(tmp_path, VALID, "good.yaml")
    bad = write(tmp_path, edit("supply_bar: 4.0", "supply_bar: 7.0"), "bad.yaml")
    missing = str(tmp_path / "missing.yaml")
    found = [str(p) for p in validate_files([good, bad, missing])]
    assert len(found) == 2
    assert found[0].startswith(f"{bad}:4:15: ")
    assert found[1] == f"{missing}:1:1: file not found"


def test_validate_files_reports_a_file_that_is_not_text(tmp_path):
    path = tmp_path / "binary.yaml"
    path.write_bytes(b"name: x\n\xff\xfe\n")
    assert [str(p) for p in validate_files([path])] == [f"{path}:2:1: the file is not UTF-8 text (byte 0xff)"]


# ----------------------------------------------------------------------------- registry


def test_registry_discovers_positioning():
    assert experiments.get("positioning").KIND == "positioning"
    assert "positioning" in experiments.kinds()
    with pytest.raises(KeyError, match="known kinds: .*positioning"):
        experiments.get("nope")


TOY_KIND = '''
from typing import Literal
from pydantic import Field
from benchctl.protocol.common import ProtocolBase, StrictModel

KIND = "toy"

class ToySettings(StrictModel):
    """Section ``toy``."""
    repeats: int = Field(..., ge=1, description="how many times")

class ProtocolModel(ProtocolBase):
    """A toy protocol."""
    experiment: Literal["toy"] = Field(..., description="experiment kind: toy")
    toy: ToySettings = Field(..., description="toy settings")
'''


@pytest.fixture
def toy_kind(tmp_path, monkeypatch):
    """An extra experiment module on the package path, as a new kind would be added."""
    pkg = tmp_path / "extra_kinds"
    pkg.mkdir()
    (pkg / "toy.py").write_text(TOY_KIND)
    monkeypatch.setattr(experiments, "__path__", list(experiments.__path__) + [str(pkg)])
    monkeypatch.setattr(experiments, "_registry", None)
    yield
    sys.modules.pop("benchctl.experiments.toy", None)
    experiments._registry = None


def test_a_new_experiment_module_is_discovered_and_validated_without_other_edits(tmp_path, toy_kind):
    assert set(experiments.kinds()) >= {"positioning", "toy"}
    path = write(
        tmp_path,
        textwrap.dedent("""\
        name: toy1
        experiment: toy
        bench: {supply_bar: 3}
        toy:
          repeats: 0
        """),
    )
    assert only_problem(path) == f"{path}:5:12: toy.repeats: 0 is below the minimum of 1"


# ----------------------------------------------------------------------------- YAML number quirks


def test_exponent_numbers_without_a_dot_are_read_as_numbers(tmp_path):
    # PyYAML alone (YAML 1.1) would read 1e1 as the string '1e1'
    loaded = load_protocol(
        write(
            tmp_path,
            edit("count: 10", "count: 10\nsetpoints_deg: [1e1, -2E1]", edit("move_deg: {min: 5.0, max: 90.0}", "")),
        )
    )
    assert loaded.model.trials.setpoints_deg == [10.0, -20.0]


def test_not_a_number_is_rejected(tmp_path):
    path = write(tmp_path, edit("timeout_s: 15.0", "timeout_s: .nan"))
    assert only_problem(path) == f"{path}:18:14: trials.timeout_s: expected a finite number, got nan"
