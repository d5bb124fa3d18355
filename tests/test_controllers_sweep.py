"""sweep: section expands into the product of scenarios."""
from benchctl.experiments.positioning import SweepConfig, plan, scenarios
from benchctl.protocol import load_protocol


def test_sweep_product():
    m = load_protocol("protocols/positioning_5m.yaml").model
    sw = SweepConfig(tube_length_m=[0.7, 5.0], supply_bar=[3.0, 4.0],
                     prony_brake=[{"static_mNm": 7.32, "kinetic_mNm": 5.37}, {"static_mNm": 12, "kinetic_mNm": 9}],
                     controller=[{"kind": "pid", "kp_V_per_deg": 0.1}, {"kind": "brake"}])
    sc = scenarios(m.model_copy(update={"sweep": sw}))
    assert len(sc) == 16
    names = [n for n, _ in sc]
    assert names[0] == "L0p7m-3bar-prony7p32-pid" and names[-1] == "L5m-4bar-prony12-brake"
    _, s = sc[-1]
    assert s.bench.tubes.inlet_a_m == s.bench.tubes.exhaust_m == 5.0
    assert s.bench.supply_bar == 4.0 and s.bench.prony_brake.static_mNm == 12
    assert s.controller.kind == "brake" and s.sweep is None
    assert plan(s).setup.tube_a_m == 5.0


def test_no_sweep_is_one_scenario():
    m = load_protocol("protocols/positioning_5m.yaml").model
    assert [n for n, _ in scenarios(m)] == [m.name]
