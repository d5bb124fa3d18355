"""Can this record be identified at all? Checks on raw input/output columns before any fit.

Identification (Ljung 1999, ch. 13-14: experiment design and preliminary data
processing) needs an input that varies (a constant input carries no
information about the dynamics), an output that varies, enough samples for
the model orders and a validation part, finite values, and one sampling
interval for the whole record. Each check names the signal, the value and,
where it has one, the time of the problem, so that ``benchctl identify``
refuses the record with exit 2 instead of failing inside a least-squares
solver (``LinAlgError``) or allocating a grid for a gap.
"""

from __future__ import annotations

import numpy as np

__all__ = ["RecordProblem", "check_record", "MIN_SAMPLES", "MAX_GAP_STEPS", "MAX_ABS_VALUE", "MAX_UPSAMPLING"]

#: Fewest samples identified: the default model set goes to order 4 with delays up to ~10 samples, and half
#: of the record validates.
MIN_SAMPLES = 50
#: Largest step between two samples, in median steps, that resampling may bridge; a longer gap is two records.
MAX_GAP_STEPS = 10.0
#: Largest magnitude of a value [signal units]: the normal equations square the values, and 1e150 squared is
#: the end of double precision.
MAX_ABS_VALUE = 1e150
#: Largest factor by which ``--resample`` may raise the rate above the record's own.
MAX_UPSAMPLING = 20.0


class RecordProblem(ValueError):
    """The record cannot be identified; ``str()`` says why, in terms of the signals."""


def _first(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


def check_record(t, u, y, *, input_name: str = "u", output_name: str = "y", resample_hz: float | None = None) -> None:
    """Refuse a record that cannot be identified (raises :class:`RecordProblem`).

    Parameters
    ----------
    t, u, y : array_like
        Time [s], input and output, one value per sample (NaN rows already dropped).
    input_name, output_name : str
        Column names, for the messages.
    resample_hz : float, optional
        The rate the record is to be resampled to.

    Examples
    --------
    >>> t = np.arange(100) * 1e-3
    >>> check_record(t, np.sin(40 * t), np.cos(40 * t))
    >>> check_record(t, np.ones(100), np.cos(40 * t), input_name="u_prop")
    Traceback (most recent call last):
    ...
    analysis.ident.checks.RecordProblem: u_prop is constant (1): a constant input excites no dynamics; nothing to identify
    """
    t = np.asarray(t, dtype=float)
    n = t.size
    if n < MIN_SAMPLES:
        raise RecordProblem(f"only {n} samples with finite {input_name} and {output_name}; need at least {MIN_SAMPLES}")
    for name, v in (("t", t), (input_name, u), (output_name, y)):
        v = np.asarray(v, dtype=float)
        bad = ~np.isfinite(v)
        if bad.any():
            k = _first(bad)
            raise RecordProblem(
                f"{name} is {v[k]} at sample {k} (t = {t[k]:.6g} s): identification needs finite values"
            )
        big = np.abs(v) > MAX_ABS_VALUE
        if big.any():
            k = _first(big)
            raise RecordProblem(
                f"{name} is {v[k]:.3g} at sample {k} (t = {t[k]:.6g} s): values beyond "
                f"{MAX_ABS_VALUE:g} overflow when squared; rescale the signal"
            )
    for name, v, what in (
        (input_name, u, "a constant input excites no dynamics"),
        (output_name, y, "a constant output shows no response"),
    ):
        v = np.asarray(v, dtype=float)
        if np.ptp(v) == 0:
            raise RecordProblem(f"{name} is constant ({v[0]:g}): {what}; nothing to identify")
    dt = np.diff(t)
    if not np.all(dt > 0):
        k = _first(dt <= 0) + 1
        raise RecordProblem(f"time does not increase at sample {k} (t = {t[k]:.6g} s after {t[k - 1]:.6g} s)")
    med = float(np.median(dt))
    k = int(np.argmax(dt))
    if dt[k] > MAX_GAP_STEPS * med:
        raise RecordProblem(
            f"a gap of {dt[k]:.6g} s ({dt[k] / med:.3g} sample steps of {med:.3g} s) after "
            f"t = {t[k]:.6g} s: identification needs one sampling interval for the whole record; "
            f"identify the parts before and after the gap separately"
        )
    if resample_hz is not None and resample_hz * med > MAX_UPSAMPLING:
        raise RecordProblem(
            f"--resample {resample_hz:g} Hz is {resample_hz * med:.3g} times the record's "
            f"{1 / med:.4g} Hz; at most {MAX_UPSAMPLING:g} times (resampling adds no information)"
        )
