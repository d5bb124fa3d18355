"""Identified linear models: their classes, conversions and files, shared by identification and control.

:mod:`analysis.ident` estimates these models from records; :mod:`benchctl.control.state_feedback`
designs a controller from a saved one. Both import them from here, so the controller side needs
nothing of the analysis side.

Public API
----------
:class:`~benchctl.models.lti.IdModel`
    Base of every identified discrete-time model (simulation, prediction, state-space form).
:class:`~benchctl.models.polynomial.PolyModel`, :class:`~benchctl.models.statespace.SSModel`
    Polynomial (ARX, ARMAX, OE, BJ) and state-space models (Ljung 1999, §4).
:func:`~benchctl.models.convert.d2c`, :func:`~benchctl.models.convert.c2d`, :func:`~benchctl.models.convert.bode`
    Conversions between discrete and continuous time (zero-order hold) and frequency responses.
:func:`~benchctl.models.io.save_model`, :func:`~benchctl.models.io.load_model`
    A model as a JSON file (``model.json`` of a run folder).
"""

from .convert import ContinuousModel, bode, c2d, d2c
from .io import load_model, model_from_dict, model_to_dict, save_model
from .lti import IdModel
from .polynomial import PolyModel, stabilize
from .statespace import SSModel

__all__ = [
    "IdModel",
    "PolyModel",
    "SSModel",
    "ContinuousModel",
    "bode",
    "c2d",
    "d2c",
    "load_model",
    "save_model",
    "model_from_dict",
    "model_to_dict",
    "stabilize",
]
