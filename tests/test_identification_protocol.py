"""Identification protocols: physical validation of the excitation, and the plan's shape (thesis §4.2.4)."""

from pathlib import Path

import numpy as np
import pytest

from benchctl import experiments
from benchctl.protocol import ProtocolError, load_protocol

PROTOCOLS = Path(__file__).resolve().parents[1] / "protocols"
P07 = PROTOCOLS / "identification_0.7m.yaml"


def _problems(overrides):
    with pytest.raises(ProtocolError) as info:
        load_protocol(P07, overrides)
    return [str(p) for p in info.value.problems]


@pytest.mark.parametrize("name", ["identification_0.7m", "identification_5m"])
def test_thesis_identification_protocols_are_valid_and_differ_only_in_tube_length(name):
    m = load_protocol(PROTOCOLS / f"{name}.yaml").model
    assert m.experiment == "identification"
    ref = load_protocol(P07).model
    assert m.chirp == ref.chirp and m.prbs == ref.prbs and m.operating_point == ref.operating_point


def test_thesis_excitation_ten_chirps_five_second_rest_two_dropped_resampled_to_500_hz():
    m = load_protocol(P07).model
    assert (m.chirp.repeats, m.chirp.rest_s, m.chirp.discard) == (10, 5.0, 2)
    assert m.sampling.log_hz == 1000 and m.sampling.resample_hz == 500


def test_excitation_swinging_below_five_volts_is_rejected_because_the_valve_closes():
    (msg,) = _problems(["operating_point.u_prop_V=6.0", "chirp.amplitude_V=1.5"])
    assert "chirp.amplitude_V" in msg and "5 V" in msg and "closed" in msg


def test_excitation_above_ten_volts_is_rejected_at_the_valve_limit():
    (msg,) = _problems(["operating_point.u_prop_V=9.6", "prbs.amplitude_V=0.5"])
    assert "prbs.amplitude_V" in msg and "10 V" in msg


def test_operating_point_at_the_closed_valve_is_rejected():
    (msg,) = _problems(["operating_point.u_prop_V=5.0"])
    assert "operating_point.u_prop_V" in msg


def test_chirp_band_must_stay_below_the_nyquist_frequency_of_the_resampled_data():
    (msg,) = _problems(["chirp.f1_hz=300"])
    assert "chirp.f1_hz" in msg and "Nyquist" in msg and "250" in msg


def test_chirp_must_last_at_least_one_period_of_its_lowest_frequency():
    (msg,) = _problems(["chirp.f0_hz=0.01"])
    assert "chirp.duration_s" in msg and "period" in msg


def test_discarding_every_chirp_leaves_nothing_to_average():
    (msg,) = _problems(["chirp.discard=10"])
    assert "chirp.discard" in msg


def test_prbs_bits_shorter_than_the_resampled_period_alias():
    (msg,) = _problems(["prbs.bit_ms=1"])
    assert "prbs.bit_ms" in msg and "Nyquist" in msg


def test_directional_valve_vented_is_not_an_operating_point():
    msgs = _problems(["operating_point.dir=0"])
    assert any("operating_point.dir" in m for m in msgs)


def _plan(overrides=()):
    m = load_protocol(P07, list(overrides)).model
    return m, experiments.get("identification").plan(m)


def test_plan_is_a_chirp_train_from_the_primed_bench_then_a_prbs_continuing_it():
    m, p = _plan()
    a, b = p.steps
    assert (a.name, a.trial, a.initial) == ("chirp_train", 0, "primed")
    assert (b.name, b.trial, b.initial) == ("prbs", 1, "continue")
    assert p.setup.tube_exhaust_m == m.bench.tubes.exhaust_m


def test_chirp_train_holds_the_operating_point_in_every_rest_and_sweeps_the_amplitude():
    m, p = _plan(["chirp.repeats=4", "chirp.discard=1", "chirp.duration_s=6", "chirp.rest_s=2"])
    from benchctl.experiments.identification import layout

    lay = layout(m)["chirp"]
    u = np.asarray(p.steps[0].inputs["u_prop"])
    k0, per, sw = (int(round(lay[k] * 1000)) for k in ("start_s", "period_s", "sweep_s"))
    assert len(u) == k0 + 4 * per
    u0, amp = m.operating_point.u_prop_V, m.chirp.amplitude_V
    for i in range(4):
        seg = u[k0 + i * per : k0 + (i + 1) * per]
        assert np.allclose(seg[sw:], u0)  # rest at the operating point
        assert seg[:sw].max() == pytest.approx(u0 + amp, abs=1e-3)
        assert seg[:sw].min() == pytest.approx(u0 - amp, abs=1e-3)
    # the sweeps are identical (they can be averaged)
    assert np.array_equal(u[k0 : k0 + per], u[k0 + 3 * per : k0 + 4 * per])
    # the directional valve is held except for the start-up reversal
    d = np.asarray(p.steps[0].inputs["dir"])
    assert np.all(d[int(m.operating_point.start.reverse_s * 1000) :] == m.operating_point.dir)


def test_prbs_has_the_maximum_length_period_of_its_register_and_two_levels():
    m, p = _plan(["prbs.n_bits=7", "prbs.bit_ms=10", "prbs.periods=2", "prbs.discard=1"])
    u = np.asarray(p.steps[1].inputs["u_prop"])
    settle = int(round(m.prbs.settle_s * 1000))
    assert len(u) == settle + 2 * (2**7 - 1) * 10
    u0, amp = m.operating_point.u_prop_V, m.prbs.amplitude_V
    exc = u[settle:]
    assert set(np.round(exc, 9)) == {round(u0 - amp, 9), round(u0 + amp, 9)}
    assert np.array_equal(exc[:1270], exc[1270:])  # periodic
    assert abs(np.mean(exc[:1270] - u0)) <= amp / 127 + 1e-12  # MLS: one more +1 than -1
