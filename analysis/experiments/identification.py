"""Identification experiment (thesis §4.2.4): LTI models G = φ/u_p from chirp and PRBS data.

Pipeline of :func:`analyse` (one run of ``experiment: identification``):

1. Trial 0 (chirp train) and trial 1 (PRBS), logged at 1 kHz, are resampled
   to ``sampling.resample_hz`` (thesis: 500 Hz) with an anti-alias FIR.
2. **Differencing.** With the directional valve held the motor turns, and the
   angle integrates the speed: φ ramps, and G = φ/u_p has a pole at s = 0. The
   models are therefore identified on the *rate* ω = Δφ/Ts (rad/s), with means
   removed (``preprocessing: "diff"`` in the results); a rate model G_ω is
   integrated afterwards, G = Ts/(1 - z⁻¹) · G_ω, to give the φ model saved in
   ``model.json``. Averaging is done on ω too (an angle is not periodic).
3. Estimation data: the chirps after the first ``chirp.discard`` averaged
   (thesis: 10 chirps, first 2 dropped, 8 averaged). Validation data: the PRBS
   after its first ``prbs.discard`` periods — an independent input.
4. Default model set (:data:`DEFAULT_SET`) with the delay from
   :func:`analysis.ident.delayest`, an ARX order scan, fit % as MATLAB
   ``compare`` (simulation and one-step prediction, on the validation data),
   AIC, residual tests as ``resid`` (whiteness, independence; lags ±max_lag at
   ``confidence``), continuous-time equivalents (ZOH inverse), bandwidth.
5. Chosen model: best validation simulation fit among the *adequate* ones
   (stable, residuals independent of the input; whiteness too for structures
   with a noise model); if none is adequate, the best fit, with a note.

The same engine (:func:`identify`, :func:`prepare`, :func:`write_figures`,
:func:`save_chosen`) serves ``benchctl identify`` on any run.

Bandwidth (``bandwidth_hz``) is the -3 dB frequency of the rate model G_ω
(for G = φ/u_p itself, which integrates, it is the corner of the low-pass in
front of the integrator).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from analysis import stats
from analysis.ident import (
    IOData,
    ORDER_NAMES,
    PolyModel,
    SSModel,
    aic,
    average_periods,
    compare,
    d2c,
    delayest,
    estimate,
    etfe,
    impulse_estimate,
    order_scan,
    resid,
    save_model,
)

KIND = "identification"

#: Default model set: structure -> function of the delay nk giving MATLAB orders (data at ~500 Hz).
DEFAULT_SET: dict[str, Any] = {
    "arx": lambda nk: (4, 4, nk),
    "armax": lambda nk: (2, 2, 2, nk),
    "oe": lambda nk: (1, 2, nk),
    "bj": lambda nk: (2, 1, 1, 2, nk),
    "n4sid": lambda nk: (3,),
}
#: Structures whose noise model should whiten the residuals (OE has none: only independence is asked of it).
_NOISE_MODEL = {"arx", "armax", "bj", "n4sid"}
#: Block rows of n4sid (past and future horizon) unless the data are too short.
N4SID_HORIZON = 30
#: Largest delay searched by :func:`delay_estimate` [samples].
MAX_DELAY_SAMPLES = 60

FIGURES = ("figures/data.png", "figures/bode.png", "figures/compare.png", "figures/resid.png")


# =========================================================================== data preparation


def uniform(t, *cols) -> tuple[np.ndarray, list[np.ndarray], bool]:
    """Put signals sampled at times ``t`` on a uniform grid (median step), linearly interpolated.

    Returns ``(t_uniform, cols_uniform, was_uniform)``; signals already on a
    uniform grid (steps within 1 %) are returned as they are.

    Parameters
    ----------
    t : array_like
        Sample times in s, increasing.
    *cols : array_like
        Signals sampled at ``t`` (any unit), each of the length of ``t``.

    Returns
    -------
    t_uniform : ndarray
        Grid from ``t[0]`` with the median step, in s, up to ``t[-1]``.
    cols_uniform : list of ndarray
        The signals on that grid (float arrays).
    was_uniform : bool
        True if ``t`` was already uniform and nothing was interpolated.

    Raises
    ------
    ValueError
        Fewer than 3 samples, or the median step is not positive.
    """
    t = np.asarray(t, dtype=float)
    dt = np.diff(t)
    if t.size < 3:
        raise ValueError("need at least 3 samples")
    h = float(np.median(dt))
    if not h > 0:
        raise ValueError("time does not increase")
    if np.all(np.abs(dt - h) <= 0.01 * h):
        return t, [np.asarray(c, dtype=float) for c in cols], True
    tu = t[0] + np.arange(int(math.floor((t[-1] - t[0]) / h)) + 1) * h
    return tu, [np.interp(tu, t, np.asarray(c, dtype=float)) for c in cols], False


def prepare(
    t, u, y, *, resample_hz: float | None = None, preprocess: str = "mean", integrating: bool = False
) -> tuple[IOData, dict]:
    """Uniform, resampled, pre-processed :class:`IOData` from raw columns.

    ``preprocess``: ``"mean"`` removes means, ``"linear"`` linear trends,
    ``"diff"`` differences the output (y ← Δy/Ts, for an integrating output
    such as a turning shaft's angle) and then removes means. Returns the data
    and an ``info`` dict (``Ts``, ``fs_hz``, ``resampled_from_hz``,
    ``uniform_input``, ``preprocessing``, offsets).

    Parameters
    ----------
    t : array_like
        Sample times in s (made uniform with :func:`uniform`).
    u : array_like
        Input samples (e.g. ``u_prop`` in V).
    y : array_like
        Output samples (e.g. ``phi`` in rad).
    resample_hz : float, optional
        Target sample rate in Hz (:meth:`IOData.resample`); default None keeps
        the native rate, as does a target equal to it.
    preprocess : {'mean', 'linear', 'diff'}, optional
        Pre-processing, see above (default ``'mean'``).
    integrating : bool, optional
        Not used by this function.

    Returns
    -------
    data : IOData
        Pre-processed data; for ``'diff'`` the output is the rate Δy/Ts (for
        an angle in rad/s) and the record is one sample shorter.
    info : dict
        ``uniform_input`` (bool, from :func:`uniform`), ``fs_native_hz``
        (rate of the raw grid, Hz), ``Ts`` (s) and ``fs_hz`` (Hz) after
        resampling, ``u_mean`` and ``y_mean`` (means removed, in the units of
        ``u`` and of the possibly differenced ``y``) and ``preprocessing``.

    Raises
    ------
    ValueError
        Unknown ``preprocess``, or ``t`` rejected by :func:`uniform`.
    """
    if preprocess not in ("mean", "linear", "diff"):
        raise ValueError("preprocess must be 'mean', 'linear' or 'diff'")
    t, (u, y), was_uniform = uniform(t, u, y)
    Ts = float(np.median(np.diff(t)))
    d = IOData(y, u, Ts)
    info: dict[str, Any] = {"uniform_input": was_uniform, "fs_native_hz": 1.0 / Ts}
    if resample_hz and abs(resample_hz * Ts - 1.0) > 1e-9:
        d = d.resample(float(resample_hz))
    info["Ts"] = d.Ts
    info["fs_hz"] = 1.0 / d.Ts
    if preprocess == "diff":
        y1 = np.diff(d.y1) / d.Ts
        d = IOData(y1, d.u1[1:], d.Ts)
    info["u_mean"] = float(d.u1.mean())
    info["y_mean"] = float(d.y1.mean())
    d = d.detrend("linear" if preprocess == "linear" else "constant")
    info["preprocessing"] = preprocess
    return d, info


# =========================================================================== models


def parse_orders(structure: str, text: str) -> tuple[int, ...]:
    """``"2,2,1"`` → ``(2, 2, 1)``, checked against the MATLAB order vector of ``structure``.

    Parameters
    ----------
    structure : str
        Lower-case key of :data:`~analysis.ident.ORDER_NAMES` (``'arx'``,
        ``'armax'``, ``'oe'``, ``'bj'``, ``'n4sid'``).
    text : str
        Comma-separated integers (spaces ignored), as given to
        ``benchctl identify --orders``.

    Returns
    -------
    tuple of int
        The orders, one per order name of ``structure``.

    Raises
    ------
    ValueError
        Not integers, the wrong number of orders, a negative order, ``nx < 1``
        for n4sid or ``nb < 1`` for the polynomial structures.
    KeyError
        Unknown ``structure``.
    """
    names = ORDER_NAMES[structure]
    try:
        vals = tuple(int(x) for x in str(text).replace(" ", "").split(",") if x != "")
    except ValueError:
        raise ValueError(
            f"--orders {text!r}: comma-separated integers expected, {structure} takes {','.join(names)}"
        ) from None
    if len(vals) != len(names):
        raise ValueError(
            f"--orders {text!r}: {structure} takes {len(names)} orders ({','.join(names)}), got {len(vals)}"
        )
    if any(v < 0 for v in vals):
        raise ValueError(f"--orders {text!r}: orders must be >= 0")
    if structure == "n4sid" and vals[0] < 1:
        raise ValueError("--orders: n4sid needs nx >= 1")
    if structure != "n4sid" and vals[names.index("nb")] < 1:
        raise ValueError(f"--orders {text!r}: nb must be >= 1")
    return vals


def delay_estimate(est: IOData, max_nk: int = MAX_DELAY_SAMPLES) -> dict:
    """Input delay in samples: MATLAB ``delayest`` (ARX(2,2,nk) loss) and the first significant
    coefficient of the prewhitened impulse response (``cra``).

    Parameters
    ----------
    est : IOData
        Estimation data.
    max_nk : int, optional
        Largest delay searched in samples (default :data:`MAX_DELAY_SAMPLES`),
        capped at ``est.N // 20`` and at least 1; ``delayest`` searches
        ``1..max_nk``, the impulse response has ``max_nk + 10`` lags.

    Returns
    -------
    dict
        ``delay_samples`` and ``delay_s`` (in s) from ``delayest``;
        ``delay_impulse_samples`` (-1 if no lag is significant or the
        estimate failed) and ``delay_impulse_s`` (in s, None in that case).
    """
    max_nk = int(max(1, min(max_nk, est.N // 20)))
    nk = delayest(est, 2, 2, range(1, max_nk + 1))
    try:
        ie = impulse_estimate(est, n=max_nk + 10, prewhiten=10)
        nk_cra = int(ie.delay)
    except (ValueError, np.linalg.LinAlgError):
        nk_cra = -1
    return {
        "delay_samples": int(nk),
        "delay_s": nk * est.Ts,
        "delay_impulse_samples": nk_cra,
        "delay_impulse_s": None if nk_cra < 0 else nk_cra * est.Ts,
    }


def _delay_ss(m: SSModel, d: int) -> SSModel:
    """``m`` with its input delayed by ``d`` samples (a shift register of ``d`` extra states)."""
    if d <= 0:
        return m
    A, B, C, D, K = m.ss_data()
    n, nu = A.shape[0], B.shape[1]
    N = n + d
    Aa = np.zeros((N, N))
    Aa[:n, :n] = A
    Aa[:n, N - 1 : N] = B  # plant driven by the last register state
    Aa[n + 1 :, n : N - 1] = np.eye(d - 1) if d > 1 else Aa[n + 1 :, n : N - 1]
    Ba = np.zeros((N, nu))
    Ba[n, 0] = 1.0
    Ca = np.zeros((1, N))
    Ca[0, :n] = C[0]
    Ca[0, N - 1] = D[0, 0]
    Ka = np.zeros((N, 1))
    Ka[:n] = K
    out = SSModel(
        Aa,
        Ba,
        Ca,
        np.zeros((1, nu)),
        Ka,
        Ts=m.Ts,
        noise_variance=m.noise_variance,
        report={**m.report, "input_delay_samples": int(d), "plant_states": int(n)},
    )
    out.orders = m.orders
    return out


def _n4sid_delayed(est: IOData, nx: int, nk: int) -> SSModel:
    d = max(int(nk) - 1, 0)  # n4sid (D = 0) has the one-sample delay of a strictly proper model
    data = est.shift_input(d) if d else est
    # a long horizon: at 500 Hz the dynamics span many samples (a short one gives spurious unstable modes)
    horizon = max(N4SID_HORIZON, 2 * nx + 2)
    while horizon > 2 * nx + 2 and data.N - 2 * horizon + 1 < 2 * horizon * 2:
        horizon //= 2
    m = estimate(data, "n4sid", (nx,), horizon=max(horizon, 2 * nx + 2))
    return _delay_ss(m, d)


def is_stable(m) -> bool:
    """Whether every pole of ``m`` lies strictly inside the unit circle.

    Parameters
    ----------
    m : IdModel
        Discrete-time model.

    Returns
    -------
    bool
        True if all poles have ``|z| < 1`` (also for a model without poles);
        False if the poles cannot be computed.
    """
    try:
        p = m.pole()
    except (np.linalg.LinAlgError, ValueError):  # no poles to compute: not shown to be stable
        return False
    return bool(np.all(np.abs(p) < 1.0)) if len(p) else True


def continuous(m, *, plant_states: int | None = None) -> dict:
    """Continuous-time equivalent (ZOH inverse) of the deterministic part: poles [rad/s], DC gain, delay [s].

    For an :class:`SSModel` carrying an input delay as shift-register states
    (``report['input_delay_samples']``), only the plant states
    (``report['plant_states']``) are converted and the delay is given as a
    dead time.

    Parameters
    ----------
    m : IdModel
        Discrete-time model.
    plant_states : int, optional
        Not used; the number of plant states is read from ``m.report``.

    Returns
    -------
    dict
        ``poles_rad_s`` (``[re, im]`` pairs in rad/s), ``dc_gain`` (output
        unit per input unit; inf for a pole at s = 0), ``delay_s`` (in s),
        ``num`` and ``den`` (transfer-function coefficients in descending
        powers of s); or only ``error`` (message) if the conversion failed.
    """
    out: dict[str, Any] = {}
    try:
        if isinstance(m, SSModel) and m.report.get("input_delay_samples"):
            n = int(m.report.get("plant_states"))
            A, B, C = m.A[:n, :n], m.A[:n, -1:], m.C[:, :n]
            cm = d2c((A, B, C, np.zeros((1, 1))), Ts=m.Ts)
            cm.input_delay = m.report["input_delay_samples"] * m.Ts
        else:
            cm = d2c(m)
        p = cm.pole()
        num, den = cm.tf_data()
        with np.errstate(all="ignore"):
            g0 = float(np.real(num[-1] / den[-1])) if den[-1] != 0 else math.inf
        out.update(
            poles_rad_s=[[float(z.real), float(z.imag)] for z in p],
            dc_gain=g0,
            delay_s=float(cm.input_delay),
            num=[float(x) for x in np.real(num)],
            den=[float(x) for x in np.real(den)],
        )
    except (ValueError, np.linalg.LinAlgError) as e:
        out["error"] = str(e)
    return out


def bandwidth_hz(m, f_max: float | None = None) -> float | None:
    """-3 dB frequency of ``m``'s deterministic part relative to its DC gain [Hz] (None if never reached).

    Parameters
    ----------
    m : IdModel
        Discrete-time model; its gain at 1e-9 rad/s is taken as the DC gain.
    f_max : float, optional
        Upper end of the search in Hz (default: the Nyquist frequency
        ``0.5/m.Ts``); the search grid has 600 logarithmic points from 1 mHz.

    Returns
    -------
    float or None
        First frequency in Hz where the gain falls below DC gain/sqrt(2),
        log-interpolated between grid points (1 mHz if already below there);
        None if the DC gain is zero or not finite, or the gain never falls
        that low up to ``f_max``.
    """
    f_max = f_max or 0.5 / m.Ts
    f = np.logspace(-3, math.log10(f_max), 600)
    g = np.abs(m.freqresp(2 * np.pi * f))
    g0 = float(np.abs(m.freqresp([1e-9])[0]))
    if not np.isfinite(g0) or g0 == 0:
        return None
    below = np.nonzero(g < g0 / math.sqrt(2.0))[0]
    if not len(below):
        return None
    i = int(below[0])
    if i == 0:
        return float(f[0])
    # log-linear interpolation between the bracketing points
    x0, x1 = math.log(f[i - 1]), math.log(f[i])
    y0, y1 = math.log(g[i - 1]), math.log(g[i])
    yt = math.log(g0 / math.sqrt(2.0))
    return float(math.exp(x0 + (yt - y0) * (x1 - x0) / (y1 - y0))) if y1 != y0 else float(f[i])


def summarize(m, est: IOData, val: IOData, *, max_lag: int = 25, confidence: float = 0.99) -> dict:
    """The JSON record of one model (keys of ``benchctl identify --format json``).

    Parameters
    ----------
    m : IdModel
        Estimated model.
    est : IOData
        Estimation data (AIC and the estimation fit).
    val : IOData
        Validation data (fit %, residual tests).
    max_lag : int, optional
        Lags of the residual tests (default 25).
    confidence : float, optional
        Confidence level of the residual tests (default 0.99).

    Returns
    -------
    dict
        JSON-safe record: ``structure``, ``orders``, ``order_names``,
        ``fit_sim_pct`` and ``fit_1step_pct`` (validation), ``fit_sim_estimation_pct``,
        ``aic`` (estimation data), residual verdicts and p-values, ``stable``,
        ``adequate`` (stable, independence passed and, for structures with a
        noise model, whiteness passed), ``n_params``, ``params``, ``std``,
        ``poles_z``, ``continuous`` (:func:`continuous`), ``bandwidth_hz``
        (None if unstable) and, for a delayed n4sid model,
        ``input_delay_samples``.
    """
    stable = is_stable(m)
    cmp = compare(m, val)
    r = resid(m, val, max_lag=max_lag, confidence=confidence)
    cmp_est = compare(m, est, k=(np.inf,))
    adequate = stable and r.independence_passed and (r.whiteness_passed or m.structure not in _NOISE_MODEL)
    rec = {
        "structure": m.structure,
        "orders": list(m.orders),
        "order_names": list(ORDER_NAMES[m.structure]),
        "fit_sim_pct": cmp["fit_sim_pct"],
        "fit_1step_pct": cmp["fit_1step_pct"],
        "fit_sim_estimation_pct": cmp_est["fit_sim_pct"],
        "aic": aic(m, est),
        "whiteness_passed": r.whiteness_passed,
        "independence_passed": r.independence_passed,
        "whiteness_pvalue": r.whiteness_pvalue,
        "independence_pvalue": r.independence_pvalue,
        "stable": stable,
        "adequate": bool(adequate),
        "n_params": m.n_params,
        "params": m.params,
        "std": m.std,
        "poles_z": [[float(z.real), float(z.imag)] for z in m.pole()],
        "continuous": continuous(m),
        "bandwidth_hz": bandwidth_hz(m) if stable else None,
    }
    if isinstance(m, SSModel) and m.report.get("input_delay_samples"):
        rec["input_delay_samples"] = int(m.report["input_delay_samples"])
    return stats.json_safe(rec)


def identify(
    est: IOData,
    val: IOData,
    specs: Iterable[tuple[str, Sequence[int]]] | None = None,
    *,
    max_lag: int = 25,
    confidence: float = 0.99,
    scan: bool = True,
) -> dict:
    """Estimate models on ``est``, validate on ``val``, choose one.

    Parameters
    ----------
    est : IOData
        Estimation data.
    val : IOData
        Validation data.
    specs : iterable of (structure, orders), optional
        Default: :data:`DEFAULT_SET` with ``nk`` from :func:`delay_estimate`
        (n4sid: its input shifted by ``nk - 1`` and the delay kept as states).
    max_lag : int, optional
        Lags of the residual tests (default 25).
    confidence : float, optional
        Confidence level of the residual tests (default 0.99).
    scan : bool, optional
        Also run the ARX order scan ``na, nb = 1..4`` at the estimated
        ``nk`` (default True).

    Returns
    -------
    dict
        ``models`` (records of :func:`summarize`), ``fitted`` (model objects,
        same order), ``delay`` (see :func:`delay_estimate`), ``order_scan``
        (ARX table rows), ``chosen`` (index), ``chosen_reason``; also
        ``errors`` (structure, orders and message of every model that failed)
        and ``nk`` (the delay used, at least 1).
    """
    delay = delay_estimate(est)
    nk = max(1, delay["delay_samples"])
    if specs is None:
        specs = [(s, f(nk)) for s, f in DEFAULT_SET.items()]
    fitted, records, errors = [], [], []
    for structure, orders in specs:
        structure = structure.lower()
        try:
            if structure == "n4sid":
                m = _n4sid_delayed(est, int(orders[0]), nk)
            else:
                m = estimate(est, structure, orders)
            with np.errstate(all="ignore"):
                rec = summarize(m, est, val, max_lag=max_lag, confidence=confidence)
        except Exception as e:  # one failing structure must not lose the others
            errors.append({"structure": structure, "orders": list(orders), "error": str(e)})
            continue
        fitted.append(m)
        records.append(rec)
    scan_rows: list[dict] = []
    if scan:
        try:
            df = order_scan(est, "arx", {"na": range(1, 5), "nb": range(1, 5), "nk": [nk]}, validation=val)
            keep = [
                c
                for c in ("na", "nb", "nk", "n_params", "aic", "fit_1step_pct", "fit_sim_pct", "val_fit_sim_pct")
                if c in df
            ]
            scan_rows = [
                stats.json_safe(
                    {k: (int(v) if k in ("na", "nb", "nk", "n_params") else float(v)) for k, v in row.items()}
                )
                for row in df[keep].to_dict("records")
            ]
        except (ValueError, np.linalg.LinAlgError):
            scan_rows = []
    chosen, reason = choose(records)
    return {
        "models": records,
        "fitted": fitted,
        "errors": errors,
        "delay": delay,
        "nk": nk,
        "order_scan": scan_rows,
        "chosen": chosen,
        "chosen_reason": reason,
    }


def choose(records: Sequence[Mapping]) -> tuple[int | None, str]:
    """Index of the best validation simulation fit among adequate models (else among stable ones, else any).

    Parameters
    ----------
    records : sequence of mapping
        Model records of :func:`summarize` (``fit_sim_pct``, ``adequate``,
        ``stable``); a missing fit counts as the worst.

    Returns
    -------
    index : int or None
        Position of the chosen record; None if ``records`` is empty.
    reason : str
        Why it was chosen.
    """

    def fit(i):
        v = records[i].get("fit_sim_pct")
        return -math.inf if v is None else v

    idx = list(range(len(records)))
    if not idx:
        return None, "no model could be estimated"
    for pool, why in (
        (
            [i for i in idx if records[i].get("adequate")],
            "best validation fit among the models passing the residual tests",
        ),
        (
            [i for i in idx if records[i].get("stable")],
            "no model passed the residual tests: best validation fit among the stable models",
        ),
        (idx, "no stable model: best validation fit"),
    ):
        if pool:
            return max(pool, key=fit), why
    return None, "no model"  # pragma: no cover


# =========================================================================== integration and saving


def integrate(m, Ts: float | None = None):
    """φ model from a rate model: ``G = Ts/(1 - z⁻¹) G_ω`` (inverse of y ← Δy/Ts).

    Polynomial models get the integrator in A (ARX, ARMAX) or in F (OE, BJ;
    for BJ also in D) and ``Ts`` in B; state-space models get one extra
    state. The noise variance is scaled by ``Ts**2``; the parameter covariance
    is not carried over.

    Parameters
    ----------
    m : PolyModel or SSModel
        Rate model (output in rad/s for an angle).
    Ts : float, optional
        Sample time in s of the differencing; default ``m.Ts``.

    Returns
    -------
    PolyModel or SSModel
        The integrated model, same type and sample time, ``report`` with
        ``integrated: True``.
    """
    Ts = m.Ts if Ts is None else Ts
    integ = np.array([1.0, -1.0])
    if isinstance(m, PolyModel):
        o = dict(zip(ORDER_NAMES[m.structure], m.orders))
        A, B, C, D, F = m.A, m.B * Ts, m.C, m.D, m.F
        nv = None if m.noise_variance is None else float(m.noise_variance) * Ts**2
        if m.structure in ("arx", "armax"):
            A = np.convolve(A, integ)
            o["na"] += 1
        else:
            F = np.convolve(F, integ)
            o["nf"] += 1
            if m.structure == "bj":
                D = np.convolve(D, integ)
                o["nd"] += 1
        orders = tuple(o[n] for n in ORDER_NAMES[m.structure])
        return PolyModel(
            m.structure,
            orders,
            m.Ts,
            A=A,
            B=B,
            C=C,
            D=D,
            F=F,
            noise_variance=nv,
            report={**m.report, "integrated": True},
        )
    A, B, C, D, K = m.ss_data()
    n = A.shape[0]
    Aa = np.zeros((n + 1, n + 1))
    Aa[:n, :n] = A
    Aa[n, :n] = Ts * C[0]
    Aa[n, n] = 1.0
    Ba = np.vstack([B, Ts * D])
    Ca = np.hstack([Ts * C, [[1.0]]])
    Ka = np.vstack([K / Ts, [[1.0]]])
    nv = None if m.noise_variance is None else np.asarray(m.noise_variance, dtype=float) * Ts**2
    out = SSModel(
        Aa,
        Ba,
        Ca,
        Ts * D,
        Ka,
        Ts=m.Ts,
        noise_variance=nv,
        report={**m.report, "integrated": True},
        structure=m.structure,
    )
    return out


def save_chosen(path: Path | str, m, *, signals: Mapping[str, Any], integrated_from_rate: bool) -> Path:
    """Write the chosen model with :func:`analysis.ident.save_model`; ``report['signals']`` says what it maps.

    Parameters
    ----------
    path : str or pathlib.Path
        Output JSON file (``model.json``).
    m : IdModel
        Chosen model.
    signals : mapping
        Stored as ``report['signals']`` (input and output names and units,
        operating point, run id, ...).
    integrated_from_rate : bool
        ``m`` is a rate model: save :func:`integrate` of it instead.

    Returns
    -------
    pathlib.Path
        The path written.
    """
    mm = integrate(m) if integrated_from_rate else m
    mm.report = {**mm.report, "signals": dict(signals)}
    return save_model(path, mm)


# =========================================================================== figures


def write_figures(
    run_path: Path,
    est: IOData,
    val: IOData,
    out: Mapping,
    *,
    prefix: str = "",
    y_label: str = "y",
    u_label: str = "u",
    band_hz: tuple[float, float] | None = None,
    raw: Mapping[str, Any] | None = None,
) -> list[str]:
    """Bode (models vs ETFE of the estimation data), validation comparison, residual correlations,
    and (``raw``) an overview of the recorded signals. Returns paths relative to ``run_path``.

    Parameters
    ----------
    run_path : pathlib.Path
        Run folder; images go to ``run_path / "figures"``.
    est : IOData
        Estimation data (ETFE in the Bode plot).
    val : IOData
        Validation data (simulated comparison, residuals).
    out : mapping
        Result of :func:`identify`: ``fitted``, ``models``, ``chosen`` and
        optionally ``max_lag`` and ``confidence`` for the residual plot
        (defaults 25 and 0.99).
    prefix : str, optional
        Prefix of the file names (default none: ``figures/bode.png`` etc.).
    y_label, u_label : str, optional
        Axis labels of output and input.
    band_hz : tuple of float, optional
        Excitation band ``(f0, f1)`` in Hz; the ETFE is drawn only from
        ``0.8 f0`` to ``1.25 f1``. Default: all frequencies.
    raw : mapping, optional
        ``t`` (s) and recorded signals for ``data.png``; no overview when
        absent.

    Returns
    -------
    list of str
        Written images, relative to ``run_path`` (``figures/<prefix>bode.png``,
        ``compare.png``, and ``data.png``/``resid.png`` when drawn).
    """
    from analysis import figures as F

    written: list[str] = []
    fitted, recs, ci = out["fitted"], out["models"], out["chosen"]
    fig_dir = Path(run_path) / "figures"

    if raw:
        keys = [k for k in raw if k != "t"]
        fig, axes = F.new_figure(len(keys), 1, figsize=(8.0, 1.8 * len(keys)), sharex=True, squeeze=False)
        for ax, k in zip(axes[:, 0], keys):
            ax.plot(F.decimate(raw["t"], 5), F.decimate(np.asarray(raw[k]), 5), color=F.COLORS["data"])
            ax.set_ylabel(k)
        axes[-1, 0].set_xlabel("t [s]")
        F.save(fig, fig_dir / f"{prefix}data.png")
        written.append(f"figures/{prefix}data.png")

    # Bode
    fe = etfe(est, smooth=3)
    fh = fe.w / (2 * np.pi)
    sel = fh > 0
    if band_hz:
        sel &= (fh >= band_hz[0] * 0.8) & (fh <= band_hz[1] * 1.25)
    fig, (a1, a2) = F.new_figure(2, 1, figsize=(8.0, 6.0), sharex=True)
    a1.loglog(fh[sel], np.abs(fe.G[sel]), ".", ms=2, color=F.COLORS["muted"], label="ETFE (spectral estimate)")
    a2.semilogx(fh[sel], np.degrees(np.unwrap(np.angle(fe.G[sel]))), ".", ms=2, color=F.COLORS["muted"])
    f = np.logspace(math.log10(max(fh[sel].min() if sel.any() else 1e-2, 1e-3)), math.log10(0.5 / est.Ts), 300)
    for i, (m, r) in enumerate(zip(fitted, recs)):
        G = m.freqresp(2 * np.pi * f)
        lw = 2.0 if i == ci else 1.0
        lab = f"{r['structure']}{tuple(r['orders'])} fit {r['fit_sim_pct']:.1f} %" + (" (chosen)" if i == ci else "")
        a1.loglog(f, np.abs(G), lw=lw, label=lab)
        a2.semilogx(f, np.degrees(np.unwrap(np.angle(G))), lw=lw)
    a1.set_ylabel(f"|{y_label}/{u_label}|")
    a2.set_ylabel("phase [deg]")
    a2.set_xlabel("f [Hz]")
    a1.legend(loc="lower left")
    a1.set_title("Bode: identified models vs the spectral estimate (estimation data)")
    F.save(fig, fig_dir / f"{prefix}bode.png")
    written.append(f"figures/{prefix}bode.png")

    # Compare on validation data
    fig, ax = F.new_figure(1, 1)
    t = val.t
    ax.plot(t, val.y1, color=F.COLORS["reference"], lw=1.2, label="measured (validation)")
    for i, (m, r) in enumerate(zip(fitted, recs)):
        yh = compare(m, val, k=(np.inf,))["yhat"][np.inf]
        ax.plot(t, yh, lw=1.5 if i == ci else 0.8, label=f"{r['structure']} {r['fit_sim_pct']:.1f} %")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(y_label + " (means removed)")
    ax.legend(loc="upper right", ncol=2)
    ax.set_title("Simulated output on the validation data (fit as MATLAB compare)")
    F.save(fig, fig_dir / f"{prefix}compare.png")
    written.append(f"figures/{prefix}compare.png")

    # Residuals of the chosen model
    if ci is not None:
        m = fitted[ci]
        rr = resid(m, val, max_lag=int(out.get("max_lag", 25)), confidence=float(out.get("confidence", 0.99)))
        fig, (b1, b2) = F.new_figure(2, 1, figsize=(8.0, 5.0))
        b1.bar(rr.lags, rr.acf, width=0.6, color=F.COLORS["data"])
        b1.axhline(rr.acf_bound, color=F.COLORS["limit"], ls="--")
        b1.axhline(-rr.acf_bound, color=F.COLORS["limit"], ls="--")
        b1.set_ylabel("ε autocorrelation")
        b1.set_title(
            f"Residuals of {m.structure}{tuple(m.orders)} on validation data "
            f"({100 * rr.confidence:.0f} % bounds): whiteness {'passed' if rr.whiteness_passed else 'failed'}, "
            f"independence {'passed' if rr.independence_passed else 'failed'}"
        )
        b2.bar(rr.lags, rr.xcf, width=0.6, color=F.COLORS["secondary"])
        b2.axhline(rr.xcf_bound, color=F.COLORS["limit"], ls="--")
        b2.axhline(-rr.xcf_bound, color=F.COLORS["limit"], ls="--")
        b2.set_ylabel("ε–u cross-correlation")
        b2.set_xlabel("lag [samples]")
        F.save(fig, fig_dir / f"{prefix}resid.png")
        written.append(f"figures/{prefix}resid.png")
    return written


# =========================================================================== the experiment


def _trial(samples, trial: int) -> dict[str, np.ndarray]:
    s = samples[samples["trial"] == trial]
    return {c: s[c].to_numpy(dtype=float) for c in s.columns if c != "trial"}


def _segment(cols: Mapping[str, np.ndarray], t0: float, t1: float) -> dict[str, np.ndarray]:
    t = cols["t"]
    sel = (t >= t0 - 1e-9) & (t < t1 - 1e-9)
    return {k: v[sel] for k, v in cols.items()}


def experiment_data(run, protocol) -> tuple[IOData, IOData, dict]:
    """Estimation (averaged chirps, rate) and validation (PRBS, rate) data of an identification run.

    Parameters
    ----------
    run : analysis.runs.RunData
        The run; ``samples`` must hold the chirp and PRBS trials of
        :func:`benchctl.experiments.identification.layout`.
    protocol : benchctl.experiments.identification.ProtocolModel
        The validated protocol (input and output signals, resampling rate,
        chirp and PRBS layout).

    Returns
    -------
    est : IOData
        Averaged chirp periods after the discarded ones, means removed; the
        output is the rate in rad/s when the output is ``phi``.
    val : IOData
        PRBS after its discarded periods, pre-processed the same way.
    info : dict
        ``input``, ``output``, ``resample_hz``, ``preprocessing``, ``layout``,
        ``chirps_recorded``, ``chirps_averaged``, ``speed_rad_s`` (mean and
        min of the rate, None unless differenced), ``u_mean_V``,
        ``stalled_fraction``, ``pressures`` (means in bar, absolute) and
        ``raw`` (chirp-trial columns for the overview figure).

    Raises
    ------
    ValueError
        A signal is missing, too few chirp periods were recorded, or there is
        no PRBS data.
    """
    from benchctl.experiments.identification import layout

    lay = layout(protocol)
    ident = protocol.identification
    fs = protocol.sampling.resample_hz
    inp, outp = ident.input, ident.output
    diff = outp == "phi"
    info: dict[str, Any] = {
        "input": inp,
        "output": outp,
        "resample_hz": fs,
        "preprocessing": "diff" if diff else "mean",
        "layout": lay,
    }
    # chirps
    c = lay["chirp"]
    cols = _trial(run.samples, c["trial"])
    for k in (inp, outp):
        if k not in cols:
            raise ValueError(f"trial {c['trial']} has no signal {k!r}")
    seg = _segment(cols, c["start_s"] - 0.1, c["start_s"] + c["count"] * c["period_s"] + 0.1)
    d, pinfo = prepare(seg["t"], seg[inp], seg[outp], resample_hz=fs, preprocess="mean")
    # resampled, means removed; now cut exactly at the excitation start, difference, average
    k0 = int(round(0.1 / d.Ts))
    period = int(round(c["period_s"] / d.Ts))
    y = d.y1[k0:]
    u = d.u1[k0:]
    if diff:
        y = np.diff(d.y1[k0 - 1 :]) / d.Ts
    n_avail = min(len(y) // period, c["count"])
    if n_avail <= c["discard"]:
        raise ValueError(f"only {n_avail} complete chirp period(s) recorded; {c['discard']} are to be discarded")
    raw = IOData(y[: n_avail * period], u[: n_avail * period], d.Ts)
    est = average_periods(raw, period, discard=c["discard"])
    info["chirps_recorded"] = int(n_avail)
    info["chirps_averaged"] = int(n_avail - c["discard"])
    info["speed_rad_s"] = {"mean": float(np.mean(y)) if diff else None, "min": float(np.min(y)) if diff else None}
    info["u_mean_V"] = float(np.mean(seg[inp]))
    info["stalled_fraction"] = float(np.mean(np.abs(y) < 1e-9)) if diff else None
    est = est.detrend("constant")
    # PRBS
    p = lay["prbs"]
    cols1 = _trial(run.samples, p["trial"])
    if outp not in cols1 or not len(cols1.get("t", [])):
        raise ValueError(f"no PRBS data (trial {p['trial']}) recorded")
    seg1 = _segment(cols1, p["start_s"] + p["discard"] * p["period_s"] - 0.1, p["start_s"] + p["count"] * p["period_s"])
    d1, _ = prepare(seg1["t"], seg1[inp], seg1[outp], resample_hz=fs, preprocess="diff" if diff else "mean")
    k1 = int(round(0.1 / d1.Ts))
    val = d1[k1:].detrend("constant")
    pressures = {}
    for k in ("p_a", "p_b", "p_exhaust", "p_supply"):
        if k in seg:
            pressures[f"{k}_mean_bar"] = float(np.nanmean(seg[k]) / 1e5)
    info["pressures"] = pressures
    info["raw"] = {k: cols[k] for k in ("t", inp, outp, "p_a", "p_b", "p_exhaust") if k in cols}
    return est, val, info


def analyse(run, *, figures: bool = True) -> dict[str, Any]:
    """Identification results of a run: models, delay, bandwidth, chosen model in ``model.json``.

    Parameters
    ----------
    run : analysis.runs.RunData
        Needs ``.manifest`` (the protocol under ``"protocol"``, validated with
        ``ProtocolModel``), ``.samples`` and ``.path``.
    figures : bool, optional
        Write the figures of :func:`write_figures` (default True).

    Returns
    -------
    dict
        ``results`` (JSON-safe record for ``results.json``: data description,
        operating point, delay, model records, order scan, chosen model,
        ``bandwidth_hz``, ``fit_sim_pct``, ``acceptance``, notes) and
        ``figures`` (paths relative to ``run.path``).

    Raises
    ------
    ValueError
        From :func:`experiment_data`.
    pydantic.ValidationError
        The manifest's protocol is not a valid identification protocol.
    """
    from benchctl.experiments.identification import ProtocolModel

    manifest = run.manifest or {}
    proto_d = manifest.get("protocol") or {}
    protocol = ProtocolModel.model_validate(proto_d)
    est, val, info = experiment_data(run, protocol)
    ident = protocol.identification
    out = identify(est, val, max_lag=ident.max_lag, confidence=ident.confidence)
    out["max_lag"], out["confidence"] = ident.max_lag, ident.confidence
    notes: list[str] = []
    diff = info["preprocessing"] == "diff"
    if diff:
        notes.append(
            "phi integrates the shaft speed (the motor turns): models are identified on the rate "
            "d(phi)/dt = (phi(t) - phi(t-1))/Ts with means removed; model.json holds the phi model "
            "G = Ts/(1 - z^-1) * G_rate"
        )
        if info.get("stalled_fraction"):
            notes.append(
                f"the shaft stood still in {100 * info['stalled_fraction']:.1f} % of the chirp samples: "
                "the operating point is too close to stalling"
            )
    ci = out["chosen"]
    chosen = out["models"][ci] if ci is not None else None
    written: list[str] = []
    if ci is not None:
        save_chosen(
            Path(run.path) / "model.json",
            out["fitted"][ci],
            signals={
                "input": ident.input,
                "output": ident.output,
                "input_unit": "V",
                "output_unit": "rad",
                "operating_point_u_V": protocol.operating_point.u_prop_V,
                "dir": protocol.operating_point.dir,
                "identified_on": "rate d(phi)/dt [rad/s], integrated" if diff else ident.output,
                "rate_model_dc_gain": chosen["continuous"].get("dc_gain"),
                "run_id": Path(run.path).name,
            },
            integrated_from_rate=diff,
        )
    if figures:
        ylab = "dφ/dt [rad/s]" if diff else ident.output
        written = write_figures(
            Path(run.path),
            est,
            val,
            out,
            y_label=ylab,
            u_label=ident.input,
            band_hz=(protocol.chirp.f0_hz, protocol.chirp.f1_hz),
            raw=info["raw"],
        )
    acc = protocol.acceptance
    criteria = []
    fit = chosen["fit_sim_pct"] if chosen else None
    if acc.min_fit_sim_pct is not None:
        criteria.append(
            {
                "name": "chosen_fit_sim_pct",
                "value": fit,
                "op": ">=",
                "threshold": acc.min_fit_sim_pct,
                "passed": bool(fit is not None and fit >= acc.min_fit_sim_pct),
            }
        )
    if acc.require_residual_tests:
        ok = bool(chosen and chosen["independence_passed"])
        criteria.append(
            {"name": "chosen_independence_passed", "value": ok, "op": "==", "threshold": True, "passed": ok}
        )
    if not criteria:
        criteria.append(
            {
                "name": "model_chosen",
                "value": chosen is not None,
                "op": "==",
                "threshold": True,
                "passed": chosen is not None,
            }
        )
    results: dict[str, Any] = {
        "experiment": KIND,
        "protocol": proto_d.get("name"),
        "tube_length_m": proto_d.get("bench", {}).get("tubes", {}).get("exhaust_m"),
        "input": ident.input,
        "output": ident.output,
        "preprocessing": info["preprocessing"],
        "Ts": est.Ts,
        "fs_hz": 1.0 / est.Ts,
        "estimation": {
            "data": "chirps averaged",
            "chirps_recorded": info["chirps_recorded"],
            "chirps_averaged": info["chirps_averaged"],
            "samples": est.N,
        },
        "validation": {"data": "PRBS", "samples": val.N},
        "operating_point": {
            "u_prop_V": protocol.operating_point.u_prop_V,
            "dir": protocol.operating_point.dir,
            **(
                {"speed_mean_rad_s": info["speed_rad_s"]["mean"], "speed_min_rad_s": info["speed_rad_s"]["min"]}
                if diff
                else {}
            ),
            **info["pressures"],
        },
        **out["delay"],
        "models": out["models"],
        "model_errors": out["errors"],
        "order_scan": out["order_scan"],
        "chosen": ci,
        "chosen_reason": out["chosen_reason"],
        "chosen_model": None
        if chosen is None
        else {
            "structure": chosen["structure"],
            "orders": chosen["orders"],
            "fit_sim_pct": chosen["fit_sim_pct"],
            "bandwidth_hz": chosen["bandwidth_hz"],
            "file": "model.json",
        },
        "bandwidth_hz": None if chosen is None else chosen["bandwidth_hz"],
        "fit_sim_pct": fit,
        "notes": notes,
    }
    results["acceptance"] = {"passed": all(c["passed"] for c in criteria), "criteria": criteria}
    return {"results": stats.json_safe(results), "figures": written}


# =========================================================================== report section


def _f(x, fmt="{:.1f}"):
    return "\u2013" if x is None else fmt.format(x)


def models_table_rows(models: Sequence[Mapping], chosen: int | None) -> list[list[str]]:
    """Rows of the report's model table (columns of :data:`MODEL_HEADER`).

    Parameters
    ----------
    models : sequence of mapping
        Model records of :func:`summarize`.
    chosen : int or None
        Index of the chosen model, marked with ``*``.

    Returns
    -------
    list of list of str
        One formatted row per model.
    """
    rows = []
    for i, m in enumerate(models):
        rows.append(
            [
                ("* " if i == chosen else "") + m["structure"],
                ",".join(str(o) for o in m["orders"]),
                _f(m.get("fit_sim_pct")),
                _f(m.get("fit_1step_pct")),
                _f(m.get("aic"), "{:.4g}"),
                "yes" if m.get("whiteness_passed") else "no",
                "yes" if m.get("independence_passed") else "no",
                _f(m.get("bandwidth_hz"), "{:.3g}"),
            ]
        )
    return rows


MODEL_HEADER = ["model", "orders", "fit sim %", "fit 1-step %", "AIC", "white", "independent", "bandwidth Hz"]


def render_section(ctx) -> str:
    """Report section for this experiment, any format (``ctx``: :class:`analysis.report.SectionContext`).

    Parameters
    ----------
    ctx : analysis.report.SectionContext
        The run (its ``results.json`` as written by :func:`analyse`) and the
        format-aware building blocks.

    Returns
    -------
    str
        The section in ``ctx``'s format.
    """
    r = ctx.results or {}
    out = [ctx.heading("Identification", 3)]
    if not r.get("models"):
        return "".join(out) + ctx.paragraph("No models in results.json.")
    out.append(
        ctx.paragraph(
            f"Input {r.get('input')}, output {r.get('output')} ({r.get('preprocessing')}), {r.get('fs_hz', 0):.0f} Hz; "
            f"estimation: {r['estimation'].get('chirps_averaged')} averaged chirps, validation: PRBS. "
            f"Delay {r.get('delay_samples')} samples = {_f(1e3 * (r.get('delay_s') or 0), '{:.0f}')} ms; "
            f"chosen: {r.get('chosen_reason')}."
        )
    )
    out.append(ctx.table(models_table_rows(r["models"], r.get("chosen")), header=MODEL_HEADER))
    if r.get("order_scan"):
        out.append(ctx.heading("ARX order scan", 4))
        out.append(
            ctx.table(
                [
                    [s.get("na"), s.get("nb"), s.get("nk"), _f(s.get("aic"), "{:.4g}"), _f(s.get("val_fit_sim_pct"))]
                    for s in r["order_scan"]
                ],
                header=["na", "nb", "nk", "AIC", "validation fit %"],
            )
        )
    ci = r.get("chosen")
    if ci is not None:
        c = r["models"][ci].get("continuous") or {}
        if "poles_rad_s" in c:
            poles = ", ".join(f"{p[0]:.3g}{p[1]:+.3g}j" for p in c["poles_rad_s"])
            out.append(
                ctx.paragraph(
                    f"Continuous-time equivalent of the chosen model: poles {poles} rad/s, "
                    f"DC gain {c.get('dc_gain', float('nan')):.4g}, delay {c.get('delay_s', 0):.4g} s."
                )
            )
    for note in r.get("notes") or []:
        out.append(ctx.paragraph("Note: " + note))
    for name in ("data.png", "bode.png", "compare.png", "resid.png"):
        out.append(ctx.figure(name))
    return "".join(out)
