"""JSON persistence of identified models (for controller design).

Schema (``format: "benchctl-idmodel"``, ``version: 1``)::

    {"format", "version", "kind": "poly" | "ss", "structure", "orders", "Ts",
     "A","B","C","D","F"           # poly: polynomials in q^-1 (B with nk zeros)
     "A","B","C","D","K","x0"      # ss: matrices as nested lists
     "cov", "noise_variance", "param_names", "params", "std", "report"}

Floats are written with Python's shortest round-trip repr, so a loaded model
reproduces the saved one's simulation bit for bit.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Union

import numpy as np

from .lti import IdModel
from .polynomial import PolyModel
from benchctl.models.statespace import SSModel

__all__ = ["save_model", "load_model", "model_to_dict", "model_from_dict"]

FORMAT, VERSION = "benchctl-idmodel", 1


def _clean(obj):
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return _clean(obj.item())
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def model_to_dict(model: IdModel) -> dict:
    """Serialisable dictionary of ``model`` (see module docstring).

    Parameters
    ----------
    model : IdModel
        A :class:`~benchctl.models.polynomial.PolyModel` or :class:`~benchctl.models.statespace.SSModel`.

    Returns
    -------
    dict
        The document: arrays as nested lists, numpy scalars as Python numbers, non-finite plain floats
        as ``None`` (non-finite values inside arrays and numpy scalars are kept).

    Raises
    ------
    TypeError
        If ``model`` is of another kind.
    """
    d = {
        "format": FORMAT,
        "version": VERSION,
        "structure": model.structure,
        "orders": list(model.orders),
        "Ts": model.Ts,
        "cov": None if model.cov is None else model.cov,
        "noise_variance": model.noise_variance,
        "param_names": model.param_names(),
        "params": model.params,
        "std": model.std,
        "report": model.report,
    }
    if isinstance(model, PolyModel):
        d.update(kind="poly", A=model.A, B=model.B, C=model.C, D=model.D, F=model.F)
    elif isinstance(model, SSModel):
        d.update(
            kind="ss", A=model.A, B=model.B, C=model.C, D=model.D, K=model.K, x0=model.x0, feedthrough=model.feedthrough
        )
    else:
        raise TypeError(f"cannot serialise {type(model).__name__}")
    return _clean(d)


def model_from_dict(d: dict) -> IdModel:
    """Inverse of :func:`model_to_dict`.

    Parameters
    ----------
    d : dict
        A document as written by :func:`model_to_dict` (or read back from JSON).

    Returns
    -------
    IdModel
        A :class:`~benchctl.models.polynomial.PolyModel` (``kind`` ``"poly"``) or a
        :class:`~benchctl.models.statespace.SSModel` (``kind`` ``"ss"``).

    Raises
    ------
    ValueError
        If ``format`` is not ``"benchctl-idmodel"``, ``version`` is newer than this module's, ``kind`` is
        unknown, or the model constructor refuses the contents.
    KeyError
        If a required key (``kind``, ``structure``, ``orders``, ``Ts``, the matrices) is missing.
    """
    if d.get("format") != FORMAT:
        raise ValueError("not a benchctl identified-model document")
    if int(d.get("version", 0)) > VERSION:
        raise ValueError(f"model format version {d['version']} is newer than {VERSION}")
    nv = d.get("noise_variance")
    nv = np.asarray(nv) if isinstance(nv, list) else nv
    cov = None if d.get("cov") is None else np.asarray(d["cov"], dtype=float)
    if d["kind"] == "poly":
        return PolyModel(
            d["structure"],
            d["orders"],
            d["Ts"],
            A=d["A"],
            B=d["B"],
            C=d["C"],
            D=d["D"],
            F=d["F"],
            cov=cov,
            noise_variance=nv,
            report=d.get("report"),
        )
    if d["kind"] == "ss":
        return SSModel(
            d["A"],
            d["B"],
            d["C"],
            d["D"],
            d["K"],
            Ts=d["Ts"],
            x0=d.get("x0"),
            cov=cov,
            noise_variance=nv,
            report=d.get("report"),
            feedthrough=d.get("feedthrough", False),
            structure=d["structure"],
        )
    raise ValueError(f"unknown model kind {d['kind']!r}")


def save_model(path: Union[str, Path], model: IdModel) -> Path:
    """Write ``model`` as JSON to ``path``; returns the path.

    Parameters
    ----------
    path : str or pathlib.Path
        File to write (replaced if it exists).
    model : IdModel
        A :class:`~benchctl.models.polynomial.PolyModel` or :class:`~benchctl.models.statespace.SSModel`.

    Returns
    -------
    pathlib.Path
        ``path`` as a ``Path``.

    Raises
    ------
    TypeError
        If ``model`` is of another kind.

    Notes
    -----
    A non-finite number (a NaN or infinity in ``cov``, a numpy scalar) is written as ``null`` (JSON has
    no NaN) and read back as NaN.

    Examples
    --------
    >>> import tempfile, os
    >>> m = PolyModel("oe", (1, 1, 1), 0.002, B=[0, 0.5], F=[1, -0.9])
    >>> p = save_model(os.path.join(tempfile.mkdtemp(), "m.json"), m)
    >>> load_model(p).simulate([1.0, 0.0]).tolist()
    [0.0, 0.5]
    """
    p = Path(path)
    p.write_text(json.dumps(model_to_dict(model), indent=1, allow_nan=False))
    return p


def load_model(path: Union[str, Path]) -> IdModel:
    """Read a model written by :func:`save_model` (``.to_ss()``/``.to_tf()``
    give python-control objects).

    Parameters
    ----------
    path : str or pathlib.Path
        JSON file written by :func:`save_model`.

    Returns
    -------
    IdModel
        The model (:func:`model_from_dict`).

    Raises
    ------
    ValueError
        If the file is not valid JSON (``json.JSONDecodeError``) or not a model document
        (:func:`model_from_dict`).
    """
    return model_from_dict(json.loads(Path(path).read_text()))
