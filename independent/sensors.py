"""Sensors of the independent generator: incremental encoder and torque sensors with noise.

- Encoder: an incremental encoder of ``cpr`` counts per revolution on the wheel behind the
  coupling reads ``floor(θ / q)`` counts, ``q = 2π / cpr``; the logger records ``counts · q``.
- Torque sensors (the drive's torque transducer, the Prony brake's load cell): white Gaussian
  noise of standard deviation ``sigma_Nm`` plus, optionally, a first-order (AR(1)) coloured part of
  standard deviation ``colored_rel · sigma_Nm`` and correlation time ``tau_s`` (drift of a strain
  gauge bridge amplifier), both at the logger's sample instants.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import lfilter

#: encoder counts per revolution (a common 500-line quadrature encoder: 2000 counts)
CPR = 2000
#: white noise of the torque sensor at scale 1 [N m] (0.1 mN m: a 1 % class transducer of ±10 mN m)
TORQUE_SIGMA_NM = 1e-4
#: coloured part relative to the white σ, and its correlation time [s] (*chosen*: a small bridge drift)
COLORED_REL = 0.3
COLORED_TAU_S = 0.05


def encoder(theta: np.ndarray, cpr: int = CPR) -> np.ndarray:
    """Logged angle [rad] of an encoder on a wheel at angle ``theta``: ``floor(θ/q)·q``."""
    if cpr < 1:
        raise ValueError(f"counts per revolution must be >= 1, got {cpr}")
    q = 2.0 * math.pi / cpr
    return np.floor(np.asarray(theta, float) / q) * q


def torque_noise(
    n: int,
    rate_hz: float,
    sigma_Nm: float,
    rng: np.random.Generator,
    colored_rel: float = COLORED_REL,
    tau_s: float = COLORED_TAU_S,
) -> np.ndarray:
    """Sensor noise at ``n`` samples taken at ``rate_hz``: white σ plus an AR(1) part of σ·colored_rel."""
    white = rng.normal(0.0, sigma_Nm, n)
    if colored_rel <= 0 or n == 0:
        return white
    a = math.exp(-1.0 / (rate_hz * tau_s))
    s = colored_rel * sigma_Nm
    e = rng.normal(0.0, s * math.sqrt(1.0 - a * a), n)
    e[0] = rng.normal(0.0, s)  # the stationary start
    return white + lfilter([1.0], [1.0, -a], e)
