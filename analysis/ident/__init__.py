"""benchctl system identification: a pure-numerical library on plain arrays.

MATLAB System Identification Toolbox analogue for SISO (and, for n4sid,
MIMO) discrete-time LTI models, following

* L. Ljung, *System Identification: Theory for the User*, 2nd ed., 1999;
* P. Van Overschee & B. De Moor, *Subspace Identification for Linear
  Systems*, Kluwer, 1996;
* T. Söderström & P. Stoica, *System Identification*, Prentice Hall, 1989.

Quick start::

    from analysis.ident import IOData, arx, oe, n4sid, compare, resid
    data = IOData(y, u, Ts=0.001).detrend().resample(500.0)
    est, val = data.split(0.7)
    m = oe(est, nb=2, nf=3, nk=1)
    compare(m, val)["fit_sim_pct"]; resid(m, val).whiteness_passed

Conventions: orders as MATLAB (ARX ``na, nb, nk``; ARMAX ``na, nb, nc, nk``;
OE ``nb, nf, nk``; BJ ``nb, nc, nd, nf, nk``; n4sid ``nx``).  Simulation,
prediction and PEM residuals use zero initial conditions; ARX least squares
uses only fully measured regressors; n4sid estimates x0 (kept in
``model.x0``) but simulation starts from zero unless given.
"""

from .compare import compare, fit_percent
from benchctl.models.convert import ContinuousModel, bode, c2d, d2c
from .criteria import aic, bic, fpe, loss, order_scan
from .data import IOData, average_periods
from .delay import ImpulseEstimate, delayest, impulse_estimate
from .estimate import ORDER_NAMES, estimate
from .inputs import chirp, mls, multisine, prbs
from benchctl.models.io import load_model, model_from_dict, model_to_dict, save_model
from benchctl.models.lti import IdModel
from .pem import armax, bj, oe, pem
from benchctl.models.polynomial import PolyModel, stabilize

from .arx_ls import arx, arx_regressor
from .resid import ResidResult, resid, resid_test
from .spectral import FreqEstimate, etfe, spa, welch_tf
from benchctl.models.statespace import SSModel
from .subspace import n4sid

__all__ = [
    "IOData",
    "average_periods",
    "IdModel",
    "PolyModel",
    "SSModel",
    "arx",
    "armax",
    "oe",
    "bj",
    "pem",
    "n4sid",
    "estimate",
    "ORDER_NAMES",
    "arx_regressor",
    "stabilize",
    "fit_percent",
    "compare",
    "resid",
    "resid_test",
    "ResidResult",
    "loss",
    "aic",
    "bic",
    "fpe",
    "order_scan",
    "delayest",
    "impulse_estimate",
    "ImpulseEstimate",
    "spa",
    "welch_tf",
    "etfe",
    "FreqEstimate",
    "d2c",
    "c2d",
    "bode",
    "ContinuousModel",
    "prbs",
    "mls",
    "chirp",
    "multisine",
    "save_model",
    "load_model",
    "model_to_dict",
    "model_from_dict",
]
