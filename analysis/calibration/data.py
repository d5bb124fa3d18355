"""Data preparation and checks: which kind of data a run holds, its set-up, and the split.

Two kinds: **mechanics-only** (``torque_drive`` varies, the valves are
idle: ``dir`` = 0) and **full bench** (valve commands ``dir``/``u_prop`` in, ``phi``
and the port pressures out). Imported data with gaps, NaNs, clipped sensors or
too little excitation raise :class:`CalibrationDataError` naming what is missing
(the CLI turns it into exit code 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from benchctl.plan import BenchSetup
from benchctl.protocol.common import BenchConfig
from benchctl.sim.gas import P_ATM

DT = 1e-3
"""The bench's PLC cycle [s]: full-bench records are replayed through the simulator at it."""
Q_ENCODER = 2 * math.pi / 2000
"""The bench encoder's quantum [rad] (2000 counts per revolution)."""
RATE_MIN_HZ = 200.0
"""Slowest uniform sample rate of a mechanics-only record [Hz]: 5 ms per sample still resolves the ~15 ms
drive pulses and the break-away of the thesis shaft; slower records blur stick–slip into the sample."""
RATE_MAX_HZ = 10_000.0
"""Fastest sample rate of a mechanics-only record [Hz] (the shaft model's sub-step is 0.1 ms)."""


def encoder_quantum(phi: np.ndarray) -> tuple[float, bool]:
    """The angle quantum of a record [rad] and whether the record is quantised.

    An encoder's angle changes by whole counts: the smallest non-zero step is one count, and (almost)
    every step is a whole multiple of it. Returns ``(q, True)`` then; for an angle that is not quantised
    (an interpolated or analogue sensor) ``(σ, False)`` with σ the noise level estimated from the second
    differences (σ ≈ std(Δ²φ)/√6 for white noise), which then plays the quantum's part as the resolution.

    Parameters
    ----------
    phi : numpy.ndarray
        The record's angle samples, in rad (NaN steps are ignored).

    Returns
    -------
    q : float
        The quantum, in rad, or the noise level σ (at least 1e-12 rad; ``Q_ENCODER`` for a record of 12 samples
        or fewer).
    quantised : bool
        True when at least 10 non-zero steps exist and over 95 % of them are within 2 % of a whole multiple
        of the smallest one.

    Examples
    --------
    >>> import numpy as np
    >>> q = 2 * np.pi / 4096
    >>> phi = np.floor(np.cumsum(np.full(5000, 0.3 * q)) / q) * q
    >>> round(float(encoder_quantum(phi)[0] / q), 9), encoder_quantum(phi)[1]
    (1.0, True)
    """
    d = np.abs(np.diff(np.asarray(phi, float)))
    d = d[np.isfinite(d)]
    nz = d[d > 1e-12 * max(1.0, float(np.max(np.abs(phi))) if len(phi) else 1.0)]
    if len(nz) >= 10:
        q = float(np.min(nz))
        ratio = nz / q
        if np.mean(np.abs(ratio - np.round(ratio)) < 0.02) > 0.95:
            return q, True
    dd = np.diff(np.asarray(phi, float), 2)
    sigma = float(np.std(dd[np.isfinite(dd)]) / math.sqrt(6.0)) if len(dd) > 10 else Q_ENCODER
    return max(sigma, 1e-12), False


class CalibrationDataError(ValueError):
    """The run cannot be calibrated; the message says what is missing."""


@dataclass
class Prepared:
    kind: str  # "mechanics" | "bench"
    setup: BenchSetup
    bench_config: dict
    trials: list[pd.DataFrame]  # one contiguous segment per trial, sorted by t
    notes: list[str] = field(default_factory=list)
    #: the Prony brake's trial-to-trial friction scatter (relative, 1σ) of closed-loop trials; 0: one level
    brake_scatter_rel: float = 0.0
    #: where the set-up came from (the run's protocol, or declared with an imported record)
    setup_source: str = ""
    #: sample interval of the record [s] (uniform)
    dt_s: float = 1e-3
    #: encoder quantum [rad]: the smallest angle step of the record
    q_rad: float = 2 * math.pi / 2000


HOW_TO_DECLARE = (
    "declare the set-up the record was measured on: `benchctl import FILE.csv --setup SETUP.yaml` (a "
    "bench: section as in a protocol; prony_brake: {static_mNm: ..., kinetic_mNm: ...} or null for a "
    "shaft without the brake) or `--set bench.prony_brake=null`; see docs/calibration.md, 'Set-up'"
)


def _bench_of(manifest: dict, notes: list[str]) -> tuple[BenchSetup, dict, str]:
    """The set-up the record was made on, its JSON form and where it came from.

    A simulated or rig run carries the protocol it ran (its ``bench`` section, defaults filled in); an
    imported record carries the set-up declared with it (:mod:`benchctl.protocol.setup`). A record without
    one is refused: the brake's and the load's friction are part of the model (eq. 3.15), and a default
    assumed for them is a wrong model whenever the record's shaft had another load.
    """
    from benchctl.protocol.setup import MeasuredBenchConfig

    proto = (manifest or {}).get("protocol") or {}
    bench = proto.get("bench") if isinstance(proto, dict) else None
    imported = isinstance(proto, dict) and proto.get("experiment") == "imported"
    if not isinstance(bench, dict):
        raise CalibrationDataError(
            "the record declares no set-up, and the model depends on it (the Prony brake's "
            "and the NPS load's friction act on the shaft): " + HOW_TO_DECLARE
        )
    bench = dict(bench)
    if bench.get("effects") and not imported:
        # the effects a simulated run was made with are what calibration must find: never given to the model
        notes.append("the set-up lists simulator effects; calibration ignores them (it starts from the thesis model)")
    bench["effects"] = {}
    model = MeasuredBenchConfig if imported else BenchConfig
    try:
        cfg = model.model_validate(bench)
    except (ValueError, TypeError) as exc:  # pydantic's ValidationError is a ValueError
        raise CalibrationDataError(f"the bench set-up in the manifest is not valid: {exc}") from None
    if imported:
        source = f"declared with the record ({proto.get('setup_source') or 'manifest.json'})"
    else:
        where = (manifest or {}).get("protocol_path") or proto.get("name") or proto.get("experiment") or "manifest.json"
        source = f"the protocol the run was made with ({where})"
    return cfg.to_setup(), cfg.model_dump(mode="json"), source


def _plan_of(manifest: dict):
    """The plan of the protocol in the manifest (a pure function of it), or None (imported data, an
    unknown kind, a protocol that no longer validates)."""
    from benchctl import experiments

    proto = (manifest or {}).get("protocol")
    if not isinstance(proto, dict) or not proto.get("experiment"):
        return None
    try:
        mod = experiments.get(proto["experiment"])
        return mod.plan(mod.ProtocolModel.model_validate(proto))
    except (KeyError, ValueError):  # an unknown kind; a protocol that no longer validates (ValidationError)
        return None


def closed_loop_scatter(plan) -> float:
    """The Prony brake's trial-to-trial friction scatter (relative, 1σ) of a plan of closed-loop trials,
    0 for anything else (or ``plan`` None): each closed-loop trial meets the brake at its own level
    (:func:`benchctl.backends.sim.trial_setup`), which the full-bench shaft fit takes as a random effect
    (:meth:`.shaft_fit.ShaftFit._shaft_fit`).

    Parameters
    ----------
    plan : benchctl.plan.Plan or None
        The plan of the run's protocol (:func:`_plan_of` the manifest).

    Returns
    -------
    float
        The set-up's ``prony_scatter_rel`` (relative, 1 sigma) when a step of the plan holds more than one
        closed-loop trial, else 0.
    """
    from benchctl.plan import ClosedLoopTrials

    if plan is None or not any(isinstance(st, ClosedLoopTrials) and len(st.trials) > 1 for st in plan.steps):
        return 0.0
    return float(getattr(plan.setup, "prony_scatter_rel", 0.0) or 0.0)


def trial_setups(plan) -> dict[int, BenchSetup]:
    """The trials whose plan step ran at a set-up of its own (``plan``: :func:`_plan_of` the manifest).

    A plan is a pure function of its protocol (:mod:`benchctl.experiments`), so the set-up each recorded
    trial ran at can be read off the plan again: ``torque_speed`` sets the supply and the Prony brake per
    run, ``tube_fill`` the tube lengths. Returns ``{trial: setup}`` for the steps whose set-up differs
    from the plan's own; empty when every trial ran at the plan's (or ``plan`` is None: the manifest
    holds no protocol that validates, as for imported data).

    Parameters
    ----------
    plan : benchctl.plan.Plan or None
        The plan of the run's protocol, or None.

    Returns
    -------
    dict of int to benchctl.plan.BenchSetup
        Trial number to the set-up of each open-loop step whose set-up is given and differs from the plan's.
    """
    from benchctl.plan import OpenLoopSequence

    if plan is None:
        return {}
    return {
        st.trial: st.setup
        for st in plan.steps
        if isinstance(st, OpenLoopSequence) and st.setup is not None and st.setup != plan.setup
    }


def _check_signal(df: pd.DataFrame, name: str, trial, problems: list[str]) -> None:
    a = df[name].to_numpy(float)
    bad = ~np.isfinite(a)
    if bad.any():
        problems.append(
            f"trial {trial}: signal '{name}' has {int(bad.sum())} NaN/inf samples "
            f"(first at t = {df['t'].to_numpy()[np.argmax(bad)]:.3f} s)"
        )
        return
    if len(a) > 100:
        for side, v in (("upper", a.max()), ("lower", a.min())):
            at = np.isclose(a, v, rtol=0, atol=1e-12 + 1e-9 * abs(v))
            run = _longest_run(at)
            # commands (dir, u_prop, brake) are set, not sensed: holding a level is not clipping
            if run >= 50 and name not in ("phi", "dir", "u_prop", "brake") and np.ptp(a) > 0:
                problems.append(
                    f"trial {trial}: signal '{name}' sits at its {side} limit {v:g} for {run} "
                    "consecutive samples: the sensor looks clipped"
                )


def _longest_run(mask: np.ndarray) -> int:
    if not mask.any():
        return 0
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return int((np.nonzero(d == -1)[0] - np.nonzero(d == 1)[0]).max())


def prepare(run, kind: str | None = None) -> Prepared:
    """Check a ``RunData``-like run and cut it into per-trial segments.

    Parameters
    ----------
    run : object
        A ``RunData``-like run: ``samples`` (a DataFrame with ``t`` in s, ``phi`` in rad and the kind's
        signals, optionally ``trial``) and ``manifest`` (with the protocol's ``bench`` set-up).
    kind : str, optional
        ``"mechanics"`` (needs ``torque_drive``) or ``"bench"`` (needs ``dir``, ``u_prop``, ``p_a``, ``p_b``,
        sampled at 1 ms). None: mechanics when ``torque_drive`` varies and the valves are idle (``|dir|`` below
        0.5 or no ``dir``), else bench.

    Returns
    -------
    Prepared
        The kind, the set-up (its effects cleared), the trials sorted by ``t``, notes, the closed-loop brake
        scatter (bench data only), the sample interval in s and the angle quantum in rad.

    Raises
    ------
    CalibrationDataError
        With every problem found (missing signals, NaNs, gaps, clipping, no excitation).
    """
    notes: list[str] = []
    df = getattr(run, "samples", None)
    if df is None or len(df) == 0:
        raise CalibrationDataError("the run has no samples")
    for need in ("t", "phi"):
        if need not in df.columns:
            others = [c for c in df.columns if c not in ("t", "trial")]
            raise CalibrationDataError(
                f"the run has no '{need}' signal; calibration needs the shaft angle 'phi' "
                "and the time 't'"
                + (
                    f" (its signals: {', '.join(others[:12])}; name a "
                    f"logger's column with `benchctl import FILE --column {need}=HEADER`)"
                    if others
                    else ""
                )
            )
    has_drive = "torque_drive" in df.columns and np.nanstd(df["torque_drive"].to_numpy(float)) > 0
    if kind is None:
        valves_idle = "dir" not in df.columns or np.nanmax(np.abs(df["dir"].to_numpy(float))) < 0.5
        kind = "mechanics" if has_drive and valves_idle else "bench"
    if kind == "mechanics":
        need = ["torque_drive"]
    else:
        need = ["dir", "u_prop", "p_a", "p_b"]
    missing = [c for c in need if c not in df.columns]
    if missing:
        what = (
            "mechanics-only data needs the drive torque 'torque_drive'"
            if kind == "mechanics"
            else "full-bench data needs the valve commands 'dir', 'u_prop' and the port pressures 'p_a', 'p_b'"
        )
        raise CalibrationDataError(f"missing signal(s) {', '.join(missing)}: {what}")
    setup, cfgd, source = _bench_of(getattr(run, "manifest", {}) or {}, notes)
    plan = _plan_of(getattr(run, "manifest", {}) or {})
    own = trial_setups(plan)
    recorded = set(df["trial"].dropna().astype(int).unique()) if "trial" in df.columns else {0}
    own = {k: v for k, v in own.items() if k in recorded}
    if own:
        ex = own[min(own)]
        raise CalibrationDataError(
            f"{len(own)} of the {len(recorded)} trials ran at a set-up of their own (e.g. trial {min(own)}: supply "
            f"{(ex.p_supply_pa - P_ATM) / 1e5:.2f} bar gauge, Prony brake {ex.prony_kinetic_Nm * 1e3:.2f} mN m "
            f"kinetic, tubes {ex.tube_a_m:g}/{ex.tube_exhaust_m:g}/{ex.tube_b_m:g} m); calibration fits the model of "
            "one bench set-up: calibrate a run made at one set-up (a positioning, identification or "
            "exhaust_downstream run, or imported data)"
        )
    scatter = closed_loop_scatter(plan)
    if scatter > 0:
        how = (
            "the shaft fit gives each trial its own brake level (a random effect with that scatter as its prior)"
            if kind == "bench"
            else "the mechanics model has one level, so the fitted f takes up part of the scatter"
        )
        notes.append(
            f"the trials are closed-loop trials, each at its own Prony brake friction ({scatter:.0%} 1σ "
            f"trial to trial): {how}; see docs/calibration.md, 'Positioning campaigns'"
        )
    problems: list[str] = []
    trials = []
    steps: list[float] = []
    groups = df.groupby("trial", sort=True) if "trial" in df.columns else [(0, df)]
    if kind == "mechanics":
        from analysis.calibration.gaps import EXACT_FRACTION, SEGMENT_MIN_S, uniform_segments

        q_raw, quantised_raw = encoder_quantum(df["phi"].to_numpy(float))
    for tr, g in groups:
        g = g.sort_values("t", kind="stable").reset_index(drop=True)
        t = g["t"].to_numpy(float)
        if len(t) < 2:
            continue
        if kind == "mechanics":  # a logger's record: jitter, dropped samples, pauses (see .gaps)
            segs, grid = uniform_segments(g, ["phi", "torque_drive"], q_raw, quantised_raw)
            if grid.problem:
                problems.append(f"trial {tr}: {grid.problem}")
                continue
            notes.extend(grid.notes(tr))
            if not segs:
                problems.append(f"trial {tr}: no segment of at least {SEGMENT_MIN_S:g} s without a long gap")
                continue
            med = (
                grid.interval_s
                if grid.jitter_max_s > EXACT_FRACTION * grid.interval_s
                else float(np.median(np.diff(t)))
            )
            if not RATE_MIN_HZ * 0.999 <= 1.0 / med <= RATE_MAX_HZ * 1.001:
                problems.append(
                    f"trial {tr}: sampled at {1.0 / med:.4g} Hz (interval {med * 1e3:.3g} ms); "
                    f"mechanics calibration takes uniform records of {RATE_MIN_HZ:g} Hz to {RATE_MAX_HZ:g} Hz"
                )
            else:
                steps.append(med)
            for seg in segs:
                for name in ["phi"] + need:
                    _check_signal(seg, name, tr, problems)
                trials.append(seg)
            continue
        # full bench: its commands are replayed cycle by cycle at the PLC's period, so no grid is made
        dt = np.diff(t)
        med = float(np.median(dt))
        step = DT
        gaps = np.nonzero(dt > 1.5 * step)[0]
        if abs(med - DT) > 0.05 * DT:
            problems.append(
                f"trial {tr}: sampled every {med * 1e3:.3g} ms (median); full-bench calibration replays "
                "records through the simulator at the PLC's 1 kHz cycle: record (or resample) at 1 ms"
            )
        elif len(gaps):
            problems.append(
                f"trial {tr}: {len(gaps)} gap(s) in time (the largest {dt.max() * 1e3:.3g} ms at "
                f"t = {t[gaps[np.argmax(dt[gaps])]]:.3f} s); calibration replays uniform records without gaps"
            )
        elif np.any(dt < 0.5 * step):
            problems.append(f"trial {tr}: samples closer than {step * 1e3:.3g} ms or repeated (t not uniform)")
        else:
            steps.append(med)
        for name in ["phi"] + need + [c for c in ("p_exhaust", "p_supply") if c in g.columns]:
            _check_signal(g, name, tr, problems)
        trials.append(g)
    if problems:
        raise CalibrationDataError("the data cannot be calibrated:\n  " + "\n  ".join(problems))
    dt_s = float(np.median(steps)) if steps else DT
    if steps and (max(steps) - min(steps)) > 0.01 * dt_s:
        raise CalibrationDataError(
            f"the trials are sampled at different rates ({1 / max(steps):.4g} to "
            f"{1 / min(steps):.4g} Hz): calibration takes one uniform rate per record"
        )
    n_total = sum(len(g) for g in trials)
    if n_total * dt_s < 3.0:
        raise CalibrationDataError(
            f"only {n_total} samples ({n_total * dt_s:.2f} s): calibration needs at least 3 s "
            "of data (an estimation and a validation part)"
        )
    q_rad, quantised = encoder_quantum(np.concatenate([g["phi"].to_numpy(float) for g in trials]))
    if kind == "bench" and not (quantised and abs(q_rad / Q_ENCODER - 1.0) < 0.05):
        raise CalibrationDataError(
            f"the angle's quantum is {math.degrees(q_rad):.4g}° ({'quantised' if quantised else 'not quantised'}); "
            "full-bench calibration models the bench's 2000-count encoder (0.18°)"
        )
    if not quantised:
        notes.append(
            f"the angle is not quantised (no encoder counts): its noise, {math.degrees(q_rad):.3g}° from the "
            "second differences, is taken as its resolution"
        )
    if kind == "bench" and setup.p_supply_pa <= P_ATM + 1.0:
        raise CalibrationDataError(
            "full-bench calibration needs the supply pressure: declare bench.supply_bar with "
            "the record (`benchctl import ... --set bench.supply_bar=4`)"
        )
    # excitation
    phi = np.concatenate([g["phi"].to_numpy(float) for g in trials])
    moves = sum(int(np.count_nonzero(np.diff(g["phi"].to_numpy(float)))) for g in trials)
    if moves < 200:
        raise CalibrationDataError(
            f"too little excitation: the shaft angle changes in only {moves} samples "
            f"(range {math.degrees(np.ptp(phi)):.2f}°); the shaft must move"
        )
    if kind == "mechanics":
        T = np.concatenate([g["torque_drive"].to_numpy(float) for g in trials])
        signs = 0
        for g in trials:
            d = np.diff(g["phi"].to_numpy(float))
            sg = np.sign(d[d != 0])
            signs += int(np.count_nonzero(np.diff(sg)))
        if np.ptp(T) <= 0 or signs < 4:
            raise CalibrationDataError(
                "too little excitation: mechanics-only calibration needs the shaft driven in "
                f"both directions several times (direction reversals seen: {signs})"
            )
    else:
        u = np.concatenate([g["u_prop"].to_numpy(float) for g in trials])
        if np.count_nonzero(u > 5.05) < 200:
            raise CalibrationDataError(
                "too little excitation: the exhaust valve command 'u_prop' is above 5 V "
                "(open) in fewer than 200 samples; the valves must be exercised"
            )
    return Prepared(
        kind,
        setup,
        cfgd,
        trials,
        notes,
        brake_scatter_rel=scatter if kind == "bench" else 0.0,
        setup_source=source,
        dt_s=dt_s,
        q_rad=q_rad,
    )
