"""A measured mechanics record put on a uniform time grid: jitter, missing samples, gaps.

The shooting fit replays a record at one sample interval (:mod:`.shaft_fit`), and the IDIM-LS estimate
differentiates the angle at it (:mod:`.idim`). A logger's record is rarely that clean: its time stamps
jitter about the cycle, a sample is dropped now and then, a cell is empty, the logging pauses. This
module assigns every sample to its slot on the grid ``t0 + n·Δt`` (``Δt`` fitted to the time stamps by
least squares, so a logger clock a little off its nominal rate is followed), then

* bridges a run of at most :data:`FILL_MAX_SAMPLES` missing samples by interpolation — the drive torque
  linearly, the angle linearly and then rounded to a whole number of encoder counts from the sample
  before the gap (a quantised reading stays on its lattice);
* cuts the record at a longer gap into segments, each replayed from its own start (no sample invented);
* drops segments shorter than :data:`SEGMENT_MIN_S`, too short for a window of the fit.

A sample whose angle or drive torque is not finite counts as missing. Everything done is counted in
:class:`GridReport`, which the calibration's notes print.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

__all__ = ["FILL_MAX_SAMPLES", "SEGMENT_MIN_S", "JITTER_MAX_FRACTION", "GridReport", "uniform_segments"]

FILL_MAX_SAMPLES = 3
"""Longest run of missing samples bridged by interpolation. A dropped sample or two of a 1 kHz logger
hides at most a few milliseconds of motion, less than the ~15 ms drive pulses and the stick–slip
transitions the fit resolves; over a longer gap an interpolated angle would be an invented trajectory."""
SEGMENT_MIN_S = 0.5
"""Shortest segment kept [s]: twice the mechanics fit's 250 ms window (:class:`.mechanics_problem.MechanicsProblem`)."""
EXACT_FRACTION = 1e-6
"""Time stamps within this fraction of an interval of their slots are on the grid already (rounding of the
logger's or the CSV's decimal digits): such a segment keeps its samples exactly as recorded."""
JITTER_MAX_FRACTION = 0.25
"""Largest deviation of a time stamp from its grid slot, as a fraction of the interval. Beyond it a sample
cannot be assigned to one slot without doubt (a half-interval deviation is halfway to the next slot)."""


@dataclass
class GridReport:
    """What :func:`uniform_segments` did to one trial."""

    interval_s: float = 0.0
    """The fitted sample interval [s]."""
    jitter_rms_s: float = 0.0
    """RMS deviation of the time stamps from their grid slots [s]."""
    jitter_max_s: float = 0.0
    """Largest deviation of a time stamp from its slot [s]."""
    not_finite: int = 0
    """Samples dropped because the angle or the drive torque was not finite."""
    filled: int = 0
    """Samples interpolated into short gaps."""
    filled_gaps: int = 0
    """Short gaps bridged."""
    cuts: int = 0
    """Longer gaps the record was cut at."""
    dropped: int = 0
    """Samples in segments shorter than :data:`SEGMENT_MIN_S`, left out."""
    problem: str = ""
    """Why the trial cannot be put on a grid (empty when it can)."""

    def notes(self, trial) -> list[str]:
        """Sentences for the calibration's notes, one per thing done (none for a clean record).

        Parameters
        ----------
        trial : int or str
            The trial the report is of, named in each sentence.

        Returns
        -------
        list of str
            The notes, empty when the trial was already uniform, complete and finite.
        """
        out = []
        if self.not_finite:
            out.append(
                f"trial {trial}: {self.not_finite} sample(s) with a non-finite angle or drive torque taken as missing"
            )
        if self.filled:
            out.append(
                f"trial {trial}: {self.filled} missing sample(s) in {self.filled_gaps} gap(s) of at most "
                f"{FILL_MAX_SAMPLES} interpolated (torque linear, angle rounded to its encoder count)"
            )
        if self.cuts:
            out.append(
                f"trial {trial}: cut into segments at {self.cuts} longer gap(s); each is replayed from its own start"
            )
        if self.dropped:
            out.append(f"trial {trial}: {self.dropped} sample(s) in segments shorter than {SEGMENT_MIN_S:g} s left out")
        if self.interval_s and self.jitter_max_s > 0.02 * self.interval_s:
            out.append(
                f"trial {trial}: time stamps jitter about the {self.interval_s * 1e3:.4g} ms grid by "
                f"{self.jitter_rms_s * 1e6:.3g} µs RMS (at most {self.jitter_max_s * 1e6:.3g} µs); the fit "
                "takes them on the grid"
            )
        return out


def uniform_segments(
    g: pd.DataFrame,
    need: list[str],
    q_rad: float,
    quantised: bool,
    fill_max: int = FILL_MAX_SAMPLES,
    segment_min_s: float = SEGMENT_MIN_S,
) -> tuple[list[pd.DataFrame], GridReport]:
    """One trial of a record as segments on a uniform time grid.

    Parameters
    ----------
    g : pandas.DataFrame
        The trial's samples, sorted by ``t`` [s]; every column but ``trial`` numeric.
    need : list of str
        The signals a sample must have finite to count (``["phi", "torque_drive"]``).
    q_rad : float
        The angle's quantum [rad] (:func:`.data.encoder_quantum`).
    quantised : bool
        Whether the angle is quantised (an interpolated angle is then rounded to a whole number of quanta).
    fill_max : int, optional
        Longest run of missing samples interpolated (default :data:`FILL_MAX_SAMPLES`).
    segment_min_s : float, optional
        Shortest segment kept, in s (default :data:`SEGMENT_MIN_S`).

    Returns
    -------
    segments : list of pandas.DataFrame
        Gap-free segments with ``t`` on the grid ``t0 + n·Δt``, in time order (empty when ``problem``).
    report : GridReport
        What was done, and a ``problem`` when time stamps do not sit on any uniform grid.

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> t = np.delete(np.arange(2000) * 1e-3, np.r_[500, 501, 1200:1210])
    >>> g = pd.DataFrame({"t": t, "phi": np.floor(t * 100) * 0.01, "torque_drive": np.sin(t)})
    >>> segs, rep = uniform_segments(g, ["phi", "torque_drive"], 0.01, True)
    >>> [len(s) for s in segs], rep.filled, rep.cuts
    ([1200, 790], 2, 1)
    """
    rep = GridReport()
    ok = np.ones(len(g), bool)
    for c in need:
        ok &= np.isfinite(g[c].to_numpy(float))
    rep.not_finite = int(np.count_nonzero(~ok))
    g = g.loc[ok].reset_index(drop=True)
    t = g["t"].to_numpy(float)
    if len(t) < 2:
        return [], rep
    dt = np.diff(t)
    med = float(np.median(dt))
    k = np.rint(dt / med).astype(np.int64)
    if np.any(k == 0):
        i = int(np.argmax(k == 0))
        rep.problem = (
            f"samples {dt[i] * 1e3:.3g} ms apart at t = {t[i]:.4f} s, under half the median interval "
            f"{med * 1e3:.3g} ms (t not uniform)"
        )
        return [], rep
    n = np.concatenate([[0], np.cumsum(k)])
    A = np.column_stack([np.ones_like(t), n.astype(float)])
    (t0, step), *_ = np.linalg.lstsq(A, t, rcond=None)
    dev = t - (t0 + step * n)
    rep.interval_s = float(step)
    rep.jitter_rms_s = float(np.sqrt(np.mean(dev**2)))
    rep.jitter_max_s = float(np.max(np.abs(dev)))
    if rep.jitter_max_s > JITTER_MAX_FRACTION * step:
        i = int(np.argmax(np.abs(dev)))
        rep.problem = (
            f"time stamps do not sit on a uniform grid: t = {t[i]:.4f} s is {abs(dev[i]) * 1e3:.3g} ms off "
            f"its slot of the {step * 1e3:.4g} ms grid (more than {JITTER_MAX_FRACTION:.0%} of it)"
        )
        return [], rep
    cut_at = np.nonzero(k > fill_max + 1)[0]
    rep.cuts = len(cut_at)
    bounds = np.concatenate([[0], cut_at + 1, [len(t)]])
    cols = [c for c in g.columns if c not in ("t", "trial")]
    segments = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        na, nb = int(n[a]), int(n[b - 1])
        if (nb - na + 1) * step < segment_min_s:
            rep.dropped += int(b - a)
            continue
        grid = np.arange(na, nb + 1)
        have = n[a:b]
        if len(grid) == len(have) and rep.jitter_max_s <= EXACT_FRACTION * step:
            segments.append(g.iloc[a:b].reset_index(drop=True))  # already on its grid: the samples as recorded
            continue
        rep.filled += int(len(grid) - len(have))
        rep.filled_gaps += int(np.count_nonzero(k[a : b - 1] > 1))
        out = {"t": t0 + step * grid}
        for c in cols:
            v = g[c].to_numpy(float)[a:b]
            out[c] = np.interp(grid, have, v) if len(grid) != len(have) else v.copy()
        if quantised and len(grid) != len(have) and "phi" in out:
            # whole counts between the readings either side of the gap, spaced by their own difference (a
            # logged reading carries the CSV's rounding: the counts of the gap sit on the same lattice)
            v = g["phi"].to_numpy(float)[a:b]
            i = np.clip(np.searchsorted(have, grid, side="right") - 1, 0, len(have) - 2)
            prev, nxt = v[i], v[i + 1]
            m_all = np.round((nxt - prev) / q_rad)
            frac = (grid - have[i]) / (have[i + 1] - have[i])
            m = np.round(frac * m_all)
            step_q = np.divide(nxt - prev, m_all, out=np.zeros_like(prev), where=m_all != 0)
            out["phi"] = np.where(np.isin(grid, have), out["phi"], prev + m * step_q)
        seg = pd.DataFrame(out)
        if "trial" in g.columns:
            seg.insert(0, "trial", g["trial"].iloc[a])
        segments.append(seg[[c for c in g.columns if c in seg.columns]])
    return segments, rep
