"""Constraint identification (paper III-B, Algorithm 1): a line in se(3) from one demonstration.

Pure core: numpy in, numpy out; no I/O, clocks or threads (the Zenoh node comes later).
    identify(poses, wrenches=None, config=None, T0=None) -> ConstraintEstimate   (batch)
    OnlineIdentifier(config).push(t, T_base_tcp, wrench) -> ConstraintEstimate | None
"""

from services.identifier.config import IdentifierConfig
from services.identifier.estimate import (
    ConstraintEstimate,
    ConstraintKind,
    ScrewParameters,
    TypeEvidence,
    Uncertainty,
)
from services.identifier.identify import IdentificationError, identify
from services.identifier.online import Candidate, OnlineIdentifier

__all__ = [
    "Candidate",
    "ConstraintEstimate",
    "ConstraintKind",
    "IdentificationError",
    "IdentifierConfig",
    "OnlineIdentifier",
    "ScrewParameters",
    "TypeEvidence",
    "Uncertainty",
    "identify",
]
