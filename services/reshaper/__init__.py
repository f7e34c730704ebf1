"""reshaper: projection of operator commands onto the identified constraint (paper III-C).

The pure core is `Reshaper` (core.py); the node (node.py) only decodes, calls, encodes.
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
