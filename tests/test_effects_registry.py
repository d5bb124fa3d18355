"""Each library effect is one definition: its parameters, ranges, kernel slots, calibration parameters
and signatures live together in its module under ``benchctl/sim/effects/``, and everything that loops
over effects (the simulator's ``pack``, the calibration's candidate tables, the residual tests) reads
them from the registry."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from benchctl.plan import BenchSetup
from benchctl.sim import effects as fx
from benchctl.sim import model as _m
from benchctl.sim.gas import P_ATM


def _setup(**effects) -> BenchSetup:
    """The bench at 4 bar with 5 m tubes and the thesis' Prony brake, ``effects`` switched on."""
    return BenchSetup(4.0e5 + P_ATM, 5.0, 5.0, 5.0, 2.5e-3, 7.32e-3, 5.37e-3, effects=effects)


@pytest.mark.parametrize("name", list(fx.EFFECTS))
def test_every_parameter_of_an_effect_has_a_physical_range_and_a_default_inside_it(name):
    cls = fx.EFFECTS[name]
    assert cls.name == name
    fields = [f.name for f in dataclasses.fields(cls)]
    assert sorted(cls.bounds) == sorted(fields)
    default = cls()
    for k, b in cls.bounds.items():
        assert b.lo <= getattr(default, k) <= b.hi, k


@pytest.mark.parametrize("name", list(fx.EFFECTS))
def test_an_effect_writes_only_its_own_slots_or_the_one_of_the_thesis_model_it_changes(name):
    base = _m.pack(_setup())
    on = _m.pack(_setup(**{name: {}}))
    changed = {_m._PNAMES[i] for i in np.nonzero(on != base)[0]}
    allowed = set(fx.EFFECTS[name].slots) | ({"brake_delay"} if name == "brake_delay" else set())
    assert changed <= allowed, changed - allowed
    if name != "transport_delay":
        assert changed, "switching the effect on with its defaults must change the kernel's parameters"


def test_the_leakage_effect_adds_to_the_clearance_leakage_of_the_motor():
    from benchctl.sim.geometry import VaneMotorGeometry

    P = _m.pack(_setup(vane_leakage={"conductance_kg_s_Pa": 3e-10}))
    assert P[_m.PIDX["fx_leak"]] == VaneMotorGeometry().clearance_leakage_kg_s_Pa + 3e-10


def test_the_ripple_slot_holds_its_phase_in_radians():
    P = _m.pack(_setup(torque_ripple={"amplitude_Nm": 1e-3, "phase_deg": 90.0}))
    assert P[_m.PIDX["fx_ripple_ph"]] == pytest.approx(math.pi / 2)
    from benchctl.sim.effects.torque_ripple import ripple_torque

    # A sin(5φ + 90°) = A cos 5φ: the full amplitude at φ = 0
    assert ripple_torque(P, 0.0) == pytest.approx(1e-3)
    assert ripple_torque(P, math.pi / 10) == pytest.approx(0.0, abs=1e-15)


@pytest.mark.parametrize("name", list(fx.calibration_effects()))
def test_a_calibration_candidate_declares_its_start_grid_and_its_absence_in_its_own_fit_units(name):
    cls = fx.EFFECTS[name]
    n = len(cls.fit)
    assert len(cls.null) == n and cls.starts and all(len(s) == n for s in cls.starts)
    for p in cls.fit:
        assert p.lo <= p.typ <= p.hi
    for start in cls.starts:
        for p, v in zip(cls.fit, start):
            assert p.lo <= v <= p.hi, (p.name, v)
    # the fit's absence and its start points are valid library parameters
    for v in (cls.null,) + tuple(cls.starts):
        fx.resolve_effects({name: cls.from_fit(v)})


@pytest.mark.parametrize("name", list(fx.calibration_effects()))
def test_a_fitted_effect_is_reported_under_the_library_parameter_names(name):
    cls = fx.EFFECTS[name]
    start = cls.starts[-1]
    rep = cls.report(np.asarray(start), np.full(len(start), 1e-6))
    params = set(fx.effect_parameters(name))
    assert set(rep) <= params and set(cls.from_fit(start)) <= params
    assert all({"value", "se"} <= set(v) for v in rep.values())


def test_a_ripple_fitted_as_sine_and_cosine_parts_round_trips_to_amplitude_and_phase():
    cls = fx.EFFECTS["torque_ripple"]
    a, ph = 2.5e-3, math.radians(40.0)
    v = (a * math.cos(ph), a * math.sin(ph))
    assert cls.from_fit(v) == pytest.approx({"amplitude_Nm": a, "phase_deg": 40.0})
    assert cls.report(v, (1e-5, 1e-5))["amplitude_Nm"]["value"] == pytest.approx(a)


def test_the_calibration_tables_are_the_registrys():
    from analysis.calibration import bench, full_bench, mechanics, residuals, signatures

    assert list(mechanics.MECH_EFFECTS) == list(fx.mechanical_effects())
    assert set(bench.BENCH_EFFECTS) == set(fx.calibration_effects())
    assert {n: [tuple(s) for s in v] for n, v in bench.STARTS.items()} == {
        n: list(c.starts) for n, c in fx.calibration_effects().items()
    }
    assert set(full_bench.NULL) == set(fx.calibration_effects())
    assert residuals.SIGNATURES["sign_speed"] == ["coulomb_friction", "torque_offset"]
    for test, effects in residuals.SIGNATURES.items():
        assert all(test in fx.EFFECTS[e].signatures for e in effects)
    assert "torque_ripple" in signatures.EXPLAINED_BY[f"harmonic {signatures.RIPPLE_HARMONIC}"]
    assert mechanics.MECH_NOT_APPLICABLE == ("valve_deadband", "transport_delay", "vane_leakage", "supply_droop")


def test_a_new_effect_takes_a_free_slot_and_the_kernels_layout_is_checked(monkeypatch):
    """Two effects on one slot index is an error when the parameter layout is built."""
    monkeypatch.setitem(fx.EFFECT_SLOTS, "fx_clash", _m.PIDX["J"])
    with pytest.raises(RuntimeError, match="share index"):
        _m._slot_names()
    monkeypatch.setitem(fx.EFFECT_SLOTS, "fx_clash", _m.N_PARAM + 1)
    with pytest.raises(RuntimeError, match="have no name"):
        _m._slot_names()
