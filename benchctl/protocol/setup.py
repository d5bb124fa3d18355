"""The set-up declared with a measured record (``benchctl import FILE.csv --setup SETUP.yaml``).

A record measured on a rig carries no set-up of its own, yet the model that
calibration fits depends on it: the Prony brake's and the NPS load's friction
are part of the shaft's equation of motion (thesis §3.2.1, eq. 3.15), the
supply pressure and the tubes part of the pneumatics (§3.2.2–3.2.3). So the set-up
travels with the data: a YAML file with a ``bench:`` section as in a protocol,
read and validated by the protocol loader (every problem as ``file:line:col``),
and ``--set bench.KEY=VALUE`` overrides.

A measured set-up differs from a protocol's ``bench`` in three ways, each
because the record may come from another machine than the thesis bench:

* ``prony_brake`` must be declared: its levels, or ``null`` for a shaft without
  the brake (a protocol's default is the thesis brake; assumed silently for a
  record, it is the wrong model whenever the brake was not on that shaft);
* torque levels reach :data:`MEASURED_TORQUE_MAX_MNM` (a gearbox that reflects a
  load, a larger motor), not only the thesis bench's 2000 mN·m;
* ``supply_bar`` may be left out (a mechanics-only record has no air); full-bench
  calibration then refuses the record and says so. ``effects`` must be empty: a
  measured record has whatever effects nature gave it, none that were switched on.

Examples
--------
>>> s = load_setup(None, ["bench.prony_brake=null"])
>>> s.config.prony_brake is None, s.source
(True, '--set bench.prony_brake=null')
>>> s.config.to_setup().prony_static_Nm
0.0
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Annotated, Optional, Sequence

from pydantic import Field, field_validator

from benchctl.plan import BenchSetup
from benchctl.protocol.common import (
    P_ATM_PA,
    SUPPLY_MAX_BAR,
    BenchConfig,
    Hint,
    NpsLoadConfig,
    PronyBrakeConfig,
    StrictModel,
)
from benchctl.protocol.errors import Problem, ProtocolError

__all__ = ["MeasuredBenchConfig", "MeasuredSetup", "load_setup", "MEASURED_TORQUE_MAX_MNM"]

MEASURED_TORQUE_MAX_MNM = 1.0e7
"""Largest friction or spring torque a measured set-up may declare [mN m] (10 kN m): ten thousand times
the thesis brake's 7.32 mN m and beyond, for records of other shafts (a gearbox reflecting the NPS load,
a bigger motor). Beyond it a number is a unit mistake, not a machine."""

_MTORQUE = Hint(unit="mN·m", range=f"friction torque must be between 0 and {MEASURED_TORQUE_MAX_MNM:g} mN·m")


class MeasuredPronyBrake(PronyBrakeConfig):
    """``bench.prony_brake`` of a measured set-up: the brake's levels (thesis §3.3.1), any scale."""

    static_mNm: Annotated[float, _MTORQUE] = Field(
        ..., ge=0, le=MEASURED_TORQUE_MAX_MNM, description="break-away (static) friction torque of the brake [mN m]"
    )
    kinetic_mNm: Annotated[float, _MTORQUE] = Field(
        ...,
        ge=0,
        le=MEASURED_TORQUE_MAX_MNM,
        description="sliding (kinetic) friction torque of the brake, at most static_mNm [mN m]",
    )
    trial_scatter_rel: float = Field(
        0.0,
        ge=0,
        le=0.5,
        description="relative 1 sigma of the brake friction from one trial to the next "
        "(0: one level for the whole record)",
    )


class MeasuredNpsLoad(NpsLoadConfig):
    """``bench.nps_load`` of a measured set-up: spring pre-load and worm friction at the motor, any scale."""

    spring_preload_mNm: Annotated[float, _MTORQUE] = Field(
        ..., ge=0, le=MEASURED_TORQUE_MAX_MNM, description="torsion-spring pre-load torque at the motor [mN m]"
    )
    static_mNm: Annotated[float, _MTORQUE] = Field(
        ..., ge=0, le=MEASURED_TORQUE_MAX_MNM, description="break-away friction torque of the load at the motor [mN m]"
    )
    kinetic_mNm: Annotated[float, _MTORQUE] = Field(
        ...,
        ge=0,
        le=MEASURED_TORQUE_MAX_MNM,
        description="sliding friction torque of the load at the motor, at most static_mNm [mN m]",
    )


class MeasuredBenchConfig(BenchConfig):
    """Section ``bench`` of a set-up declared with a measured record (see the module docstring)."""

    # a measured set-up widens two of the protocol's fields: the supply may be unknown, the brake absent
    supply_bar: Annotated[
        Optional[float], Hint(unit="bar gauge", range=f"the supply must be between 0 and {SUPPLY_MAX_BAR:g} bar gauge")
    ] = Field(  # type: ignore[assignment]
        None,
        gt=0,
        le=SUPPLY_MAX_BAR,
        description="regulated supply pressure, GAUGE [bar]; may be left out for a record without air",
    )
    prony_brake: Optional[MeasuredPronyBrake] = Field(  # type: ignore[assignment]
        ..., description="the Prony brake on the shaft: {static_mNm, kinetic_mNm}, or null for no brake (required)"
    )
    nps_load: Optional[MeasuredNpsLoad] = Field(
        None, description="NPS load (spring pre-load and friction) at the motor; absent or null: none attached"
    )

    @field_validator("prony_brake", "nps_load", mode="before")
    @classmethod
    def _none_spelled_out(cls, v):
        # "none" (any case) and YAML's `no`/`false` say what null says: nothing attached
        if v is False or (isinstance(v, str) and v.strip().lower() in ("none", "no")):
            return None
        return v

    @field_validator("effects")
    @classmethod
    def _no_effects(cls, v: dict) -> dict:
        if v:
            raise ValueError(
                "a measured set-up declares no simulator effects (the record has whatever effects the "
                "machine has; calibration finds them): remove bench.effects"
            )
        return v

    def to_setup(self) -> BenchSetup:
        """The set-up in SI units (no brake: zero brake friction; no supply declared: atmospheric)."""
        nps = None
        if self.nps_load is not None:
            nps = {
                "spring_preload_Nm": self.nps_load.spring_preload_mNm / 1e3,
                "static_Nm": self.nps_load.static_mNm / 1e3,
                "kinetic_Nm": self.nps_load.kinetic_mNm / 1e3,
            }
        pb = self.prony_brake
        return BenchSetup(
            p_supply_pa=(self.supply_bar or 0.0) * 1e5 + P_ATM_PA,
            tube_a_m=self.tubes.inlet_a_m,
            tube_b_m=self.tubes.inlet_b_m,
            tube_exhaust_m=self.tubes.exhaust_m,
            tube_inner_diameter_m=self.tubes.inner_diameter_mm / 1e3,
            prony_static_Nm=pb.static_mNm / 1e3 if pb else 0.0,
            prony_kinetic_Nm=pb.kinetic_mNm / 1e3 if pb else 0.0,
            nps_load=nps,
            effects={},
            prony_scatter_rel=pb.trial_scatter_rel if pb else 0.0,
        )


class SetupDocument(StrictModel):
    """A set-up file: one ``bench:`` section."""

    bench: MeasuredBenchConfig = Field(..., description="the physical set-up the record was measured on")


@dataclass(frozen=True)
class MeasuredSetup:
    """A validated measured set-up: the model, its JSON form and where it came from."""

    config: MeasuredBenchConfig
    data: dict
    source: str


def load_setup(path: str | os.PathLike | None, overrides: Sequence[str] = ()) -> MeasuredSetup:
    """Read and validate a measured set-up: ``path`` (a YAML file with a ``bench:`` section, or None) and
    ``--set bench.KEY=VALUE`` overrides, with the protocol loader's located messages.

    Parameters
    ----------
    path : str, os.PathLike or None
        The set-up YAML file: a ``bench:`` section, or a whole protocol (its ``bench:`` is taken, the rest
        ignored). None: no file, the set-up is built from the defaults and ``overrides``.
    overrides : sequence of str, optional
        ``bench.KEY=VALUE`` strings applied on top of the file, in order. Default: none.

    Returns
    -------
    MeasuredSetup
        The validated ``bench`` section, its JSON form, and the source (the file and the overrides, comma-separated).

    Raises
    ------
    ProtocolError
        Every problem as ``file:line:col: message`` (``--set`` for an override's).
    """
    from benchctl.protocol.loader import _Loader

    overrides = list(overrides)
    for o in overrides:
        key = o.partition("=")[0].strip()
        if not key.startswith("bench."):
            raise ProtocolError(
                [
                    Problem(
                        "--set",
                        1,
                        1,
                        f"--set {o}: a measured set-up has only a bench: section (keys start with 'bench.')",
                    )
                ]
            )

    class _SetupLoader(_Loader):
        def _read(self):
            if path is None:
                return {"bench": {}}
            return super()._read()

        def _choose_model(self, data):
            return SetupDocument

        def load(self):
            data = self._read()
            if data is None:
                raise self._fail()
            if isinstance(data, dict) and "experiment" in data and "bench" in data:
                data = {"bench": data["bench"]}  # a protocol file: its bench section is the set-up
            self._apply_overrides(data)
            model = self._validate(SetupDocument, data)
            if self.problems or model is None:
                raise self._fail()
            return model

    file = os.fspath(path) if path is not None else "--set"
    model = _SetupLoader(file, overrides).load()
    parts = ([os.fspath(path)] if path is not None else []) + [f"--set {o}" for o in overrides]
    return MeasuredSetup(model.bench, model.bench.model_dump(mode="json"), ", ".join(parts))
