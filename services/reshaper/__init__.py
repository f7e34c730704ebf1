"""reshaper: projection of operator commands onto the identified constraint (paper III-C).

The pure core is `Reshaper` (core.py); every rule around it (acceptance of commands and
estimates, the hold rule, the lock-step wait for an estimate) is the stage's (stage.py); the
node (node.py) only subscribes, calls the stage and publishes.
"""

from services.reshaper.config import ReshaperConfig
from services.reshaper.core import (
    Mode,
    OperatorInput,
    ReshapedSetpoint,
    Reshaper,
    ReshaperError,
)
from services.reshaper.handover import Handover, start_handover

__all__ = [
    "Handover",
    "Mode",
    "OperatorInput",
    "ReshapedSetpoint",
    "Reshaper",
    "ReshaperConfig",
    "ReshaperError",
    "start_handover",
]
