"""Identification experiment (thesis §4.2.4 "Dynamic response"): chirp train and PRBS, open loop.

The plant is G = φ/u_p: the proportional exhaust valve command ``u_prop`` [V]
to the shaft angle ``phi`` [rad], with the directional valve held (``dir``
fixed). Around an operating point where the motor turns steadily, a change of
``u_prop`` changes the *speed*; the angle integrates it. The excitation is
therefore superposed on a constant command ``operating_point.u_prop_V`` at
which the shaft keeps turning, and the analysis identifies the rate
φ̇ = Δφ/Ts (then integrates the model, see :mod:`analysis.experiments.identification`).

Sequences (all 1 kHz, zero-order hold, as the PLC logs them):

* trial 0, ``chirp_train``: start-up (directional valve briefly reversed to
  rock the rotor off a dead angle, then a kick at ``start.kick_V``), settling at
  the operating point, then ``chirp.repeats`` chirps from ``f0_hz`` to
  ``f1_hz``, each followed by ``chirp.rest_s`` at the operating point. The
  thesis ran 10 chirps with 5 s rests, dropped the first 2 and averaged the
  other 8.
* trial 1, ``prbs``: continues from the state trial 0 left (still turning),
  settles, then ``prbs.periods`` periods of a maximum-length PRBS of
  ``2^n_bits - 1`` bits of ``bit_ms`` each.

The analysis resamples to ``sampling.resample_hz`` (thesis: 500 Hz).
"""

from __future__ import annotations

from typing import Annotated, Literal, Optional

import numpy as np
from pydantic import Field, model_validator

from benchctl.plan import OpenLoopSequence, Plan
from benchctl.protocol.common import Hint, ProtocolBase, StrictModel, cross_field_error

KIND = "identification"

#: Command range of the proportional valve in which it throttles the exhaust (thesis §4.2.4: 5-10 V).
U_CLOSED_V = 5.0
U_MAX_V = 10.0
#: Rate of the PLC loop and of every logged signal [Hz].
LOG_HZ = 1000

_VOLT = Hint(unit="V", range="the proportional valve is commanded between 5 V (closed) and 10 V (fully open)")


class StartConfig(StrictModel):
    """Section ``operating_point.start``: getting the shaft turning from the stalled, primed bench.

    The primed bench stands still with the exhaust closed; at some angles the
    vane torque at full pressure difference is below the Prony brake's
    break-away torque, so opening the exhaust alone may not start it. Briefly
    reversing the directional valve rocks the rotor off such an angle; the kick
    then brings it up to speed.
    """

    reverse_s: Annotated[float, Hint(unit="s")] = Field(
        0.1, ge=0, le=2, description="time with the directional valve reversed at the start [s] (0: none)"
    )
    kick_V: Annotated[float, _VOLT] = Field(
        8.0, gt=U_CLOSED_V, le=U_MAX_V, description="exhaust valve command of the kick [V], 5 < u <= 10"
    )
    kick_s: Annotated[float, Hint(unit="s")] = Field(
        0.5, ge=0, le=10, description="duration of the kick after the reversal [s]"
    )


class OperatingPointConfig(StrictModel):
    """Section ``operating_point``: the steady motion the excitation is superposed on."""

    dir: Literal[1, -1] = Field(
        1,
        description="directional valve held during the experiment: +1 inlet A supplied, -1 inlet B "
        "(0 vents both inlets: the motor cannot turn)",
    )
    u_prop_V: Annotated[float, _VOLT] = Field(
        ...,
        gt=U_CLOSED_V,
        le=U_MAX_V,
        description="constant exhaust valve command of the operating point [V], 5 < u <= 10; "
        "pick one at which the shaft turns steadily but not near its rated speed",
    )
    settle_s: Annotated[float, Hint(unit="s")] = Field(
        3.0, ge=0, le=60, description="time at the operating point before the chirps start [s]"
    )
    start: StartConfig = Field(default_factory=StartConfig, description="start-up from the primed bench")


class ChirpConfig(StrictModel):
    """Section ``chirp``: the swept-sine train (thesis: 10 chirps with 5 s rest, first 2 dropped, 8 averaged)."""

    f0_hz: Annotated[float, Hint(unit="Hz")] = Field(..., gt=0, le=500, description="start frequency [Hz]")
    f1_hz: Annotated[float, Hint(unit="Hz")] = Field(
        ...,
        gt=0,
        le=500,
        description="end frequency [Hz], above f0_hz and below the Nyquist frequency of the resampled data",
    )
    duration_s: Annotated[float, Hint(unit="s")] = Field(
        ..., gt=0, le=600, description="duration of one sweep [s]; at least one period of f0_hz"
    )
    method: Literal["linear", "logarithmic"] = Field(
        "logarithmic", description="frequency law of the sweep: 'logarithmic' (equal time per decade) or 'linear'"
    )
    amplitude_V: Annotated[float, Hint(unit="V")] = Field(
        ..., gt=0, le=5, description="sweep amplitude around the operating point [V]"
    )
    rest_s: Annotated[float, Hint(unit="s")] = Field(
        5.0, ge=0, le=600, description="rest at the operating point after each sweep [s] (thesis: 5 s)"
    )
    repeats: int = Field(10, ge=1, le=1000, description="number of consecutive sweeps (thesis: 10)")
    discard: int = Field(
        2, ge=0, le=1000, description="leading sweeps dropped as transient before averaging (thesis: 2)"
    )

    @model_validator(mode="after")
    def _consistent(self) -> "ChirpConfig":
        if self.f1_hz <= self.f0_hz:
            raise cross_field_error(
                "f1_hz",
                f"{self.f1_hz:g} Hz is not above f0_hz = {self.f0_hz:g} Hz: the sweep must rise from f0_hz to f1_hz",
            )
        if self.duration_s * self.f0_hz < 1.0:
            raise cross_field_error(
                "duration_s",
                f"{self.duration_s:g} s is shorter than one period of f0_hz = {self.f0_hz:g} Hz "
                f"({1.0 / self.f0_hz:g} s): the lowest frequency would not be excited",
            )
        if self.discard >= self.repeats:
            raise cross_field_error(
                "discard", f"discarding {self.discard} of {self.repeats} sweeps leaves none to average"
            )
        return self

    @property
    def period_s(self) -> float:
        return self.duration_s + self.rest_s


class PrbsConfig(StrictModel):
    """Section ``prbs``: a maximum-length pseudo-random binary sequence around the operating point."""

    n_bits: int = Field(9, ge=3, le=20, description="shift-register length; one period has 2^n_bits - 1 bits")
    bit_ms: int = Field(
        20,
        ge=1,
        le=10_000,
        description="duration of one bit [ms] (whole PLC periods); its spectrum is flat to about 1/(2 bit)",
    )
    amplitude_V: Annotated[float, Hint(unit="V")] = Field(
        ..., gt=0, le=5, description="levels are operating point ± amplitude [V]"
    )
    periods: int = Field(3, ge=1, le=100, description="number of PRBS periods")
    discard: int = Field(1, ge=0, le=100, description="leading periods dropped as transient")
    settle_s: Annotated[float, Hint(unit="s")] = Field(
        2.0, ge=0, le=60, description="time at the operating point before the PRBS [s]"
    )

    @model_validator(mode="after")
    def _consistent(self) -> "PrbsConfig":
        if self.discard >= self.periods:
            raise cross_field_error("discard", f"discarding {self.discard} of {self.periods} periods leaves none")
        return self

    @property
    def period_s(self) -> float:
        return (2**self.n_bits - 1) * self.bit_ms / 1000.0


class SamplingConfig(StrictModel):
    """Section ``sampling``: logged at the PLC rate, resampled for identification (thesis: 1 kHz → 500 Hz)."""

    log_hz: Literal[1000] = Field(1000, description="logging rate [Hz]: the PLC's 1 kHz")
    resample_hz: Annotated[
        float, Hint(unit="Hz", range="the identification rate must be above 0 Hz and at most the 1000 Hz logging rate")
    ] = Field(500.0, gt=0, le=LOG_HZ, description="rate the analysis resamples to [Hz] (thesis: 500)")


#: The signals an identification run records (:data:`benchctl.signals.SIGNALS` but time and the set-point).
RecordedSignal = Literal[
    "phi", "u_prop", "dir", "brake", "p_supply", "p_a", "p_b", "p_exhaust", "torque", "torque_drive"
]


class IdentificationSettings(StrictModel):
    """Section ``identification``: what the analysis identifies."""

    input: RecordedSignal = Field("u_prop", description="input signal (a recorded bench signal)")
    output: RecordedSignal = Field("phi", description="output signal (a recorded bench signal)")
    max_lag: int = Field(25, ge=1, le=500, description="lags of the residual correlation tests (MATLAB resid: 25)")
    confidence: float = Field(0.99, gt=0.5, lt=1, description="confidence of the residual tests (MATLAB: 0.99)")


class IdentificationAcceptance(StrictModel):
    """Section ``acceptance``: the run's verdict."""

    min_fit_sim_pct: Optional[Annotated[float, Hint(unit="%")]] = Field(
        None,
        ge=-100,
        le=100,
        description="the chosen model's simulation fit on the validation data must reach this [%]",
    )
    require_residual_tests: bool = Field(False, description="the chosen model must pass the residual independence test")


class ProtocolModel(ProtocolBase):
    """An identification protocol (``experiment: identification``)."""

    experiment: Literal["identification"] = Field(..., description="experiment kind: identification")
    operating_point: OperatingPointConfig = Field(..., description="steady motion the excitation rides on")
    chirp: ChirpConfig = Field(..., description="swept-sine train")
    prbs: PrbsConfig = Field(..., description="PRBS run (validation data)")
    sampling: SamplingConfig = Field(default_factory=SamplingConfig, description="logging and resampling rates")
    identification: IdentificationSettings = Field(
        default_factory=IdentificationSettings, description="signals and residual tests of the analysis"
    )
    acceptance: IdentificationAcceptance = Field(
        default_factory=IdentificationAcceptance, description="acceptance criterion of the run"
    )

    @model_validator(mode="after")
    def _physical(self) -> "ProtocolModel":
        u0 = self.operating_point.u_prop_V
        nyq = self.sampling.resample_hz / 2.0
        for sec, amp in (("chirp", self.chirp.amplitude_V), ("prbs", self.prbs.amplitude_V)):
            if u0 - amp <= U_CLOSED_V:
                raise cross_field_error(
                    f"{sec}.amplitude_V",
                    f"operating point {u0:g} V - amplitude {amp:g} V = {u0 - amp:g} V is not above 5 V: "
                    "at 5 V and below the proportional valve is closed and the motor stops "
                    "(the thesis commands 5-10 V)",
                )
            if u0 + amp > U_MAX_V:
                raise cross_field_error(
                    f"{sec}.amplitude_V",
                    f"operating point {u0:g} V + amplitude {amp:g} V = {u0 + amp:g} V is above the "
                    "10 V limit of the proportional valve",
                )
        if self.chirp.f1_hz >= nyq:
            raise cross_field_error(
                "chirp.f1_hz",
                f"{self.chirp.f1_hz:g} Hz is not below the Nyquist frequency {nyq:g} Hz of the "
                f"data resampled to sampling.resample_hz = {self.sampling.resample_hz:g} Hz",
            )
        band = 1000.0 / (2.0 * self.prbs.bit_ms)
        if band > nyq:
            raise cross_field_error(
                "prbs.bit_ms",
                f"{self.prbs.bit_ms} ms bits excite up to {band:g} Hz, above the Nyquist "
                f"frequency {nyq:g} Hz of the resampled data: use bits of at least "
                f"{1000.0 / self.sampling.resample_hz:g} ms",
            )
        return self


# ============================================================================ plan


def _ms(s: float) -> int:
    return int(round(s * LOG_HZ))


def layout(protocol: ProtocolModel) -> dict:
    """Where the excitation lies in each recorded sequence (times since the sequence start, s).

    Pure, shared by the plan and the analysis. Keys ``chirp`` and ``prbs``, each
    ``{"trial", "start_s", "period_s", "count", "discard"}`` (``count``: sweeps
    or PRBS periods), plus ``"chirp"["sweep_s"]``.

    Parameters
    ----------
    protocol : ProtocolModel
        A validated identification protocol.

    Returns
    -------
    dict
        ``{"chirp": {...}, "prbs": {...}}`` as described above; times in s, rounded to whole samples of the
        1 kHz log except the PRBS ``period_s`` (a whole number of ms by construction).
    """
    op = protocol.operating_point
    c, p = protocol.chirp, protocol.prbs
    start = (_ms(op.start.reverse_s) + _ms(op.start.kick_s) + _ms(op.settle_s)) / LOG_HZ
    return {
        "chirp": {
            "trial": 0,
            "start_s": start,
            "period_s": _ms(c.period_s) / LOG_HZ,
            "sweep_s": c.duration_s,
            "count": c.repeats,
            "discard": c.discard,
        },
        "prbs": {
            "trial": 1,
            "start_s": _ms(p.settle_s) / LOG_HZ,
            "period_s": p.period_s,
            "count": p.periods,
            "discard": p.discard,
        },
    }


def chirp_train_input(protocol: ProtocolModel) -> tuple[np.ndarray, np.ndarray]:
    """``(u_prop, dir)`` of trial 0 at 1 kHz: start-up, settling, the chirps with their rests.

    Parameters
    ----------
    protocol : ProtocolModel
        A validated identification protocol (``operating_point`` and ``chirp`` sections).

    Returns
    -------
    u_prop : numpy.ndarray
        Proportional-valve command per 1 ms sample, in V: the start-up kick at ``start.kick_V`` (during the
        reverse and kick phases), the operating point ``u_prop_V`` while settling, then ``repeats`` periods
        of one sweep of ``amplitude_V`` around ``u_prop_V`` followed by its rest.
    dir : numpy.ndarray
        Directional-valve side per sample (float, +1 or -1): the opposite of ``operating_point.dir`` during
        the reverse phase, ``operating_point.dir`` afterwards.
    """
    op, c = protocol.operating_point, protocol.chirp
    n_rev, n_kick, n_settle = _ms(op.start.reverse_s), _ms(op.start.kick_s), _ms(op.settle_s)
    tt = np.arange(_ms(c.duration_s)) / LOG_HZ
    from scipy import signal  # here, not at import: a run that designs no input does not load scipy.signal

    # phi=-90: each sweep starts at the operating point (sin), so the rests join without a step
    sweep = c.amplitude_V * signal.chirp(tt, c.f0_hz, c.duration_s, c.f1_hz, method=c.method, phi=-90)
    one = np.concatenate([sweep, np.zeros(_ms(c.period_s) - sweep.size)])
    sweeps = op.u_prop_V + np.tile(one, c.repeats)
    u = np.concatenate([np.full(n_rev + n_kick, op.start.kick_V), np.full(n_settle, op.u_prop_V), sweeps])
    d = np.full(u.size, float(op.dir))
    d[:n_rev] = -float(op.dir)
    return u, d


def prbs_input(protocol: ProtocolModel) -> tuple[np.ndarray, np.ndarray]:
    """``(u_prop, dir)`` of trial 1 at 1 kHz: settling, then the PRBS periods.

    Parameters
    ----------
    protocol : ProtocolModel
        A validated identification protocol (``operating_point`` and ``prbs`` sections).

    Returns
    -------
    u_prop : numpy.ndarray
        Proportional-valve command per 1 ms sample, in V: ``u_prop_V`` for ``prbs.settle_s``, then ``periods``
        periods of the maximum-length sequence of ``n_bits``, each bit ``bit_ms`` long, at
        ``u_prop_V`` ± ``amplitude_V``.
    dir : numpy.ndarray
        Directional-valve side per sample (float), ``operating_point.dir`` throughout.
    """
    op, p = protocol.operating_point, protocol.prbs
    from scipy import signal

    bits = signal.max_len_seq(p.n_bits)[0].astype(float) * 2.0 - 1.0  # maximum-length sequence, ±1
    seq = op.u_prop_V + p.amplitude_V * np.tile(np.repeat(bits, p.bit_ms * LOG_HZ // 1000), p.periods)
    u = np.concatenate([np.full(_ms(p.settle_s), op.u_prop_V), seq])
    return u, np.full(u.size, float(op.dir))


def plan(protocol: ProtocolModel) -> Plan:
    """Two open-loop sequences: the chirp train (trial 0, from the primed bench) and the PRBS (trial 1, continued).

    Parameters
    ----------
    protocol : ProtocolModel
        A validated identification protocol; its ``seed`` gives the two sequences' seeds.

    Returns
    -------
    Plan
        Experiment ``identification``, the bench set-up in SI units and the two :class:`OpenLoopSequence` steps.

    Examples
    --------
    >>> from benchctl.protocol import load_protocol
    >>> p = plan(load_protocol("protocols/identification_0.7m.yaml").model)
    >>> [s.name for s in p.steps], [s.trial for s in p.steps]
    (['chirp_train', 'prbs'], [0, 1])
    """
    u0, d0 = chirp_train_input(protocol)
    u1, d1 = prbs_input(protocol)
    seeds = [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(protocol.seed).spawn(2)]
    dir0 = protocol.operating_point.dir
    steps = (
        OpenLoopSequence(
            name="chirp_train", inputs={"u_prop": u0, "dir": d0}, seed=seeds[0], trial=0, initial="primed", dir0=dir0
        ),
        OpenLoopSequence(
            name="prbs", inputs={"u_prop": u1, "dir": d1}, seed=seeds[1], trial=1, initial="continue", dir0=dir0
        ),
    )
    return Plan(experiment=KIND, setup=protocol.bench.to_setup(), steps=steps)
