"""Exhaust and downstream port pressures under chirp excitation (thesis §4.2.3).

The extra tube between the exhaust line and the downstream inlet (Fig. 3.10,
(V) in Fig. 3.11) should make the downstream inlet sit at exhaust pressure, so
that no compression work is done at the end of the cycle. The motor is driven
with inlet A supplied and a chirp on the exhaust valve command, and the
pressures at the exhaust port (``p_exhaust``) and the downstream inlet B
(``p_b``) are recorded for comparison.
"""

from __future__ import annotations

from typing import Literal, Optional

import numpy as np
from pydantic import Field, model_validator

from benchctl.plan import OpenLoopSequence, OperatorStep, Plan
from benchctl.protocol.common import ProtocolBase, StrictModel, cross_field_error

KIND = "exhaust_downstream"


class ChirpSettings(StrictModel):
    """Section ``chirp``: exhaust-valve command u(t) = u_mean + amplitude·sin(2π∫f dt), f from f0 to f1 (linear)."""

    f0_Hz: float = Field(0.2, gt=0, le=100, description="start frequency [Hz]")
    f1_Hz: float = Field(10.0, gt=0, le=250, description="end frequency [Hz]")
    duration_s: float = Field(8.0, gt=0, le=600, description="chirp duration [s]")
    u_mean_V: float = Field(7.0, ge=5.0, le=10.0, description="mean exhaust command [V]")
    u_amplitude_V: float = Field(2.0, ge=0, le=5.0, description="amplitude [V]; u is clipped to 0-10 V")
    lead_in_s: float = Field(0.5, ge=0, le=60, description="run at u_mean before the chirp starts [s]")

    @model_validator(mode="after")
    def _order(self) -> "ChirpSettings":
        if self.f1_Hz <= self.f0_Hz:
            raise cross_field_error("f1_Hz", f"f1_Hz = {self.f1_Hz:g} Hz must be above f0_Hz = {self.f0_Hz:g} Hz")
        return self


class ExhaustDownstreamAcceptance(StrictModel):
    """Section ``acceptance``: the extra tube does its job when both hold.

    What §4.2.3 asks is whether the extra tube takes the end-of-cycle
    compression out of the motor ("if these pressures are exactly equal, no work
    is done by compression"; §3.4: the tubes were added "to decrease negative
    work"). Exact equality is the ideal, not a measurable criterion: at speed
    the motor pumps the air it carries from the exhaust window into inlet B
    and that air must flow back through the tube, so p_b exceeds p_exhaust by
    the pressure drop of that flow, and each port pulsates with its own vane
    passings (above the 1 kHz Nyquist frequency at these speeds, so aliased into
    the samples). An RMS of the raw difference ≤ 0.05 bar judges those two and
    fails a working tube (0.41 bar, of which 0.25 bar is the aliased pulsation
    above the chirp band). The criteria are therefore: the
    downstream port follows the exhaust across the chirp band (coherence), and
    its mean excess is at most ``max_excess_fraction`` of the excess a sealed
    downstream port would see, p_e (e_c^n − 1) of eq. (3.8) with the
    compression ratio e_c of the land between the exhaust and inlet B.
    """

    min_coherence: float = Field(0.9, ge=0, le=1, description="mean coherence over the chirp band at least this")
    max_excess_fraction: float = Field(
        0.5,
        gt=0,
        le=1,
        description="mean (p_b − p_exhaust) at most this fraction of the sealed-port compression p_e (e_c^n − 1) "
        "(eq. 3.8): the tube removes at least the rest",
    )
    max_rms_difference_bar: Optional[float] = Field(
        None,
        gt=0,
        le=10,
        description="optional: RMS of the raw p_exhaust − p_b at most this [bar] (not judged by default: "
        "it measures the vane pulsation and the flow-driven drop, see above)",
    )


class ProtocolModel(ProtocolBase):
    """An exhaust/downstream protocol (``experiment: exhaust_downstream``)."""

    experiment: Literal["exhaust_downstream"] = Field(..., description="experiment kind: exhaust_downstream")
    chirp: ChirpSettings = Field(default_factory=ChirpSettings, description="exhaust-valve chirp")
    acceptance: ExhaustDownstreamAcceptance = Field(default_factory=ExhaustDownstreamAcceptance, description="verdict")


def chirp_command(c: ChirpSettings) -> np.ndarray:
    """The 1 kHz exhaust command: lead-in at u_mean, then the linear chirp.

    Parameters
    ----------
    c : ChirpSettings
        The ``chirp`` section: ``lead_in_s`` and ``duration_s`` in s, ``f0_Hz`` and ``f1_Hz`` in Hz,
        ``u_mean_V`` and ``u_amplitude_V`` in V.

    Returns
    -------
    numpy.ndarray
        The command per 1 ms sample, in V, clipped to [0, 10] V: ``u_mean_V`` for the lead-in, then
        ``u_mean_V + u_amplitude_V * sin(phase)`` with the frequency rising linearly from ``f0_Hz`` to ``f1_Hz``.
    """
    n_lead = int(round(c.lead_in_s * 1000))
    t = np.arange(int(round(c.duration_s * 1000))) * 1e-3
    ph = 2 * np.pi * (c.f0_Hz * t + 0.5 * (c.f1_Hz - c.f0_Hz) / c.duration_s * t * t)
    u = np.concatenate([np.full(n_lead, c.u_mean_V), c.u_mean_V + c.u_amplitude_V * np.sin(ph)])
    return np.clip(u, 0.0, 10.0)


def plan(protocol: ProtocolModel) -> Plan:
    """One open-loop chirp, inlet A supplied, from a vented bench (the lead-in runs the motor up).

    Parameters
    ----------
    protocol : ProtocolModel
        A validated exhaust-downstream protocol.

    Returns
    -------
    Plan
        Experiment ``exhaust_downstream``: the operator step (sensor placement) and the chirp sequence
        (``dir`` +1, brake off).

    Examples
    --------
    >>> from benchctl.protocol import load_protocol
    >>> p = plan(load_protocol("protocols/exhaust_downstream.yaml").model)
    >>> len(p.steps[-1].inputs["u_prop"])
    9000
    """
    u = chirp_command(protocol.chirp)
    n = u.size
    seq = OpenLoopSequence(
        name="chirp",
        inputs={"dir": np.ones(n), "u_prop": u, "brake": np.zeros(n)},
        seed=protocol.seed,
        trial=0,
        initial="vented",
        dir0=1,
    )
    return Plan(
        experiment=KIND,
        setup=protocol.bench.to_setup(),
        steps=(OperatorStep("Pressure sensors on the exhaust port and on the downstream inlet B"), seq),
    )
