"""controller: the motion laws and the admittance structure of paper section III (pure core).

Entry points: :func:`make_controller` / :class:`Controller` (one ``step`` per 1 kHz sample),
the named configurations in :mod:`services.controller.configs`, records in
:mod:`services.controller.records`.
"""

from services.controller.configs import CONFIGURATIONS, HOLD, ControllerConfig, config
from services.controller.controller import Controller, make_controller
from services.controller.law import ControlLaw
from services.controller.records import (
    ControllerError,
    ControllerOutput,
    ControllerStatus,
    ControlSetpoint,
    RobotSample,
)

__all__ = [
    "CONFIGURATIONS",
    "HOLD",
    "ControlLaw",
    "ControlSetpoint",
    "Controller",
    "ControllerConfig",
    "ControllerError",
    "ControllerOutput",
    "ControllerStatus",
    "RobotSample",
    "config",
    "make_controller",
]
