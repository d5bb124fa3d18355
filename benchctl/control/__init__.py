"""Controllers. Each controller is one module holding its protocol config and its implementation.

``ControllerConfig`` is the discriminated union (on ``kind``) that protocols use;
``make_controller`` builds the vectorised implementation for the simulator.

========  ===============================  =========================================
kind      module                           thesis
========  ===============================  =========================================
pid       :mod:`benchctl.control.pid`      §5.2.1 PID
state_feedback :mod:`benchctl.control.state_feedback`  §5.2.2 state feedback + observer
brake     :mod:`benchctl.control.brake`    §5.2.3 brake control (+ brake-pulse re-approach)
========  ===============================  =========================================
"""

from __future__ import annotations

from typing import Annotated, Union

from pydantic import Field

from benchctl.control.brake import BrakeConfig, BrakeController
from benchctl.control.pid import PidConfig, PidController
from benchctl.control.state_feedback import StateFeedbackConfig, StateFeedbackController

ControllerConfig = Annotated[Union[PidConfig, StateFeedbackConfig, BrakeConfig], Field(discriminator="kind")]

_CONFIGS = {"pid": PidConfig, "state_feedback": StateFeedbackConfig, "brake": BrakeConfig}
_IMPLS = {PidConfig: PidController, StateFeedbackConfig: StateFeedbackController, BrakeConfig: BrakeController}


def make_controller(cfg, n: int):
    """Vectorised controller for ``n`` simultaneous trials from a validated config (or its dict).

    Parameters
    ----------
    cfg : PidConfig, StateFeedbackConfig, BrakeConfig or dict
        A validated controller section, or its dict (validated here; ``kind`` defaults to ``pid``).
    n : int
        Number of trials driven at once.

    Returns
    -------
    PidController, StateFeedbackController or BrakeController
        The controller, at the default loop period (1 ms).

    Raises
    ------
    ValueError
        If the kind is unknown.
    pydantic.ValidationError
        If a dict does not validate.
    """
    if isinstance(cfg, dict):
        kind = cfg.get("kind", "pid")
        if kind not in _CONFIGS:
            raise ValueError(f"unknown controller kind {kind!r}")
        cfg = _CONFIGS[kind].model_validate(cfg)
    impl = _IMPLS.get(type(cfg))
    if impl is None:
        raise ValueError(f"unknown controller kind {getattr(cfg, 'kind', cfg)!r}")
    return impl(cfg, n)
