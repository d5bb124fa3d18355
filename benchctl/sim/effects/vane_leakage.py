"""Vane leakage: wear leakage g·Δp across each vane tip and the rotor ends, between neighbouring
chambers, added to the clearance leakage of the thesis model; its residual signatures are errors that
grow with the pressure difference across the vanes and with the flow."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from benchctl.sim.effects.base import Bound, Effect, FitParam, kernel_term

P_FX_LEAK = 56
"""Kernel slot: the total leakage conductance across a vane [kg/(s Pa)] — the geometry's clearance
leakage (:attr:`benchctl.sim.geometry.VaneMotorGeometry.clearance_leakage_kg_s_Pa`) plus this effect's."""


@dataclass(frozen=True)
class VaneLeakage(Effect):
    """Flow across vane tips and rotor ends ∝ pressure difference of neighbouring chambers.

    Default: 2e-10 kg/(s Pa), *estimate*: ten times the new motor's clearance leakage, a worn set of
    vanes."""

    conductance_kg_s_Pa: float = 2e-10

    name: ClassVar[str] = "vane_leakage"
    bounds: ClassVar = {
        "conductance_kg_s_Pa": Bound(
            0.0,
            1e-6,
            "kg/(s·Pa)",
            "a leak conducts (not negative); 1e-6 leaks 0.1 kg/s at 1 bar, far above what the supply delivers",
        )
    }
    slots: ClassVar = {"fx_leak": P_FX_LEAK}
    fit: ClassVar = (FitParam("conductance_kg_s_Pa", 0.0, 1e-8, 2e-10, 2e-11),)
    starts: ClassVar = tuple((3e-11 * 2.5**k,) for k in range(5))  # 3e-11 … 1.2e-9 kg/(s Pa)
    null: ClassVar = (0.0,)
    signatures: ClassVar = {"pressure_difference": 1, "flow": 2}

    def write(self, P, pidx=None) -> None:
        """Add the conductance to the clearance leakage already in the slot.

        Parameters
        ----------
        P : numpy.ndarray
            Parameter vector of shape (N_PARAM,), its leakage slot holding the clearance leakage.
        pidx : mapping, optional
            Unused (the effect writes only its own slot).
        """
        P[P_FX_LEAK] = P[P_FX_LEAK] + self.conductance_kg_s_Pa


@kernel_term
def leak_conductance(P):
    """The leakage conductance across each vane [kg/(s Pa)]: the clearance leakage plus the effect's.

    Parameters
    ----------
    P : numpy.ndarray
        The simulator's parameter vector (:func:`benchctl.sim.model.pack`).

    Returns
    -------
    float
        ``P[P_FX_LEAK]``.
    """
    return P[P_FX_LEAK]
