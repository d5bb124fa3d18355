"""Encoder and analogue sensors (thesis §3.3.1; ``docs/model.md``, "Sensors").

The HEDS-9140 encoder with the HEDS-5140 codewheel gives 500 lines, 2000 counts
per revolution in quadrature: 0.18° resolution. Analogue channels (pressure
sensors, load cell) get seeded white Gaussian noise; the levels are *estimates*
of a 12-bit EtherCAT terminal's noise floor (ES3064).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SensorParams:
    encoder_counts_per_rev: int = 2000
    """500 lines × 4 (quadrature), HEDS-5140 (thesis §3.3.1)."""
    pressure_noise_pa: float = 300.0
    """1σ noise of the port pressure sensors — estimate."""
    torque_noise_Nm: float = 0.1e-3
    """1σ noise of the load cell after the INA826 amplifier — estimate."""

    @property
    def encoder_resolution_rad(self) -> float:
        return 2.0 * math.pi / self.encoder_counts_per_rev


def quantise_angle(phi_rad, counts_per_rev: int = 2000):
    """Encoder reading: the angle rounded down to a whole count (a quadrature counter).

    Parameters
    ----------
    phi_rad : float or array_like
        Angle of the encoder wheel, in rad.
    counts_per_rev : int, optional
        Counts per revolution (default 2000: 500 lines in quadrature, 0.18°).

    Returns
    -------
    numpy.ndarray
        The reading, in rad: a whole multiple of 2 pi/``counts_per_rev``, of the shape of ``phi_rad``
        (an angle less than 1e-9 of a count below a count is read as that count).
    """
    q = 2.0 * math.pi / counts_per_rev
    return np.floor(np.asarray(phi_rad) / q + 1e-9) * q
