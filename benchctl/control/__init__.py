"""Controllers. Each controller is one module holding its protocol config and its implementation.

``ControllerConfig`` is the discriminated union (on ``kind``) that protocols use;
``make_controller`` builds the vectorised implementation for the simulator.
"""
from __future__ import annotations

from typing import Annotated, Union

from pydantic import Field

from benchctl.control.pid import PidConfig, PidController

ControllerConfig = Annotated[Union[PidConfig], Field(discriminator="kind")]


def make_controller(cfg, n: int):
    """Vectorised controller for ``n`` simultaneous trials from a validated config."""
    if isinstance(cfg, dict):
        kind = cfg.get("kind", "pid")
        cfg = {"pid": PidConfig}[kind].model_validate(cfg)
    if isinstance(cfg, PidConfig):
        return PidController(cfg, n)
    raise ValueError(f"unknown controller kind {getattr(cfg, 'kind', cfg)!r}")
