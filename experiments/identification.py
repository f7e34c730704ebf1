"""The identifier stage of the lock-step composition (experiments.lockstep).

Two rules:

- `OnlineStage`: the online identifier (Algorithm 1, services.identifier.online) gets
  every `every`-th sample while the operator identifies, and fits once more on all of them
  when the demonstration ends (or the run ends during one); each accepted estimate counts;
- `DemonstrationStage`: the identifier stage's rule (services/identifier/stage.py): every
  `every`-th state is sampled (TCP pose as on TcpState, wrench, the state's stamp); a
  demonstration is the samples whose stamps lie between the ticks whose identify level rose
  and fell; it is fitted once when it ends, and the estimate (through the edges: on the wire,
  the node's message) is the constraint in force from the next tick on.
"""

from __future__ import annotations

import logging
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

import se3
from screwrail.runtime.edges import Edges
from services.identifier.config import IdentifierConfig
from services.identifier.estimate import ConstraintEstimate
from services.identifier.identify import IdentificationError
from services.identifier.online import OnlineIdentifier
from services.identifier.stage import DemoRecorder, Sample, fit

log = logging.getLogger(__name__)

Array = NDArray[np.float64]


class IdentifierStage(Protocol):
    """What the composition needs of an identifier stage (counters: samples taken, fits
    tried, fits accepted)."""

    @property
    def samples(self) -> int: ...

    @property
    def fits(self) -> int: ...

    @property
    def accepted(self) -> int: ...

    @property
    def estimate(self) -> ConstraintEstimate | None: ...

    def step(
        self, k: int, t: float, stamp: float, T: Array, wrench: Array, identifying: bool,
        was_identifying: bool,
    ) -> list[ConstraintEstimate]:
        """State k at time t (stamp: the state's own stamp), after the controller's step;
        returns the accepted estimates of this step."""
        ...

    def end(self, identifying: bool) -> list[ConstraintEstimate]:
        """The run ended (`identifying`: during a demonstration)."""
        ...


class OnlineStage:
    """Algorithm 1 while identifying (see the module docstring)."""

    def __init__(self, every: int, config: IdentifierConfig | None) -> None:
        self.every = every
        self.ident = OnlineIdentifier(config)
        self.samples = 0

    @property
    def fits(self) -> int:
        return self.ident.fits

    @property
    def accepted(self) -> int:
        return self.ident.accepted

    @property
    def estimate(self) -> ConstraintEstimate | None:
        return self.ident.estimate

    def step(
        self, k: int, t: float, stamp: float, T: Array, wrench: Array, identifying: bool,
        was_identifying: bool,
    ) -> list[ConstraintEstimate]:
        out = []
        if identifying and k % self.every == 0:
            self.samples += 1
            out.append(self.ident.push(t, T, wrench))
        if was_identifying and not identifying:
            out.append(self.ident.refit())  # the demonstration ended: one fit on all of it
        return [e for e in out if e is not None]

    def end(self, identifying: bool) -> list[ConstraintEstimate]:
        est = self.ident.refit() if identifying else None
        return [] if est is None else [est]


class DemonstrationStage:
    """The identifier node's keyed batch fit of each demonstration (module docstring)."""

    def __init__(self, every: int, edges: Edges, config: IdentifierConfig | None = None) -> None:
        self.every = every
        self.edges = edges
        self.config = config
        self.recorder = DemoRecorder()
        self.samples = 0
        self.fits = 0
        self.accepted = 0
        self.estimate: ConstraintEstimate | None = None
        self.line: se3.ConstraintLine | None = None

    def step(
        self, k: int, t: float, stamp: float, T: Array, wrench: Array, identifying: bool,
        was_identifying: bool,
    ) -> list[ConstraintEstimate]:
        if k % self.every == 0:
            self.recorder.add(Sample(k, stamp, self.edges.tcp_pose(T), wrench))
            self.samples += 1
        if identifying and not was_identifying:
            self.recorder.start(t)
        if not (was_identifying and not identifying):
            return []
        samples = self.recorder.stop(t)
        self.fits += 1
        try:
            est = fit(samples, samples[-1].stamp if samples else t, self.config)
        except (IdentificationError, ValueError, np.linalg.LinAlgError) as exc:
            log.warning("identification (%d samples) failed: %s", len(samples), exc)
            return []
        self.accepted += 1
        self.estimate, self.line = est, self.edges.constraint(est, t)
        return [est]

    def end(self, identifying: bool) -> list[ConstraintEstimate]:
        """A demonstration still running is not fitted (the node fits at its end only)."""
        return []
