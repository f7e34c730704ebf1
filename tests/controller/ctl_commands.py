"""Operator command generators for the closed-loop tests (seeded, sample-and-hold)."""

from __future__ import annotations

import numpy as np

import se3

Array = np.ndarray


class JumpingCommands:
    """Off-path poses T0 exp(ξ), ξ uniform in ±dp [m] / ±dr [rad], each held for a random
    150–700 ms, then jumping to the next (random, off-path, jumping)."""

    def __init__(self, T0: Array, seed: int, dp: float, dr: float) -> None:
        self.T0, self.dp, self.dr = T0, dp, dr
        self.rng = np.random.default_rng(seed)
        self.until, self.T = -1, T0

    def __call__(self, k: int, t: float) -> Array:
        if k >= self.until:
            xi = np.concatenate(
                [self.rng.uniform(-self.dp, self.dp, 3), self.rng.uniform(-self.dr, self.dr, 3)]
            )
            self.T = self.T0 @ se3.exp(xi)
            self.until = k + int(self.rng.integers(150, 700))
        return self.T


class WorkspaceCommands:
    """Random absolute poses over a workspace box (x 0.30–0.70, y ±0.30, z 0.15–0.55 m),
    orientation within 0.8 rad of the start's, jumping every 200–1000 ms."""

    def __init__(self, T_start: Array, seed: int) -> None:
        self.T_start = T_start
        self.rng = np.random.default_rng(seed)
        self.until, self.T = -1, T_start

    def __call__(self, k: int, t: float) -> Array:
        if k >= self.until:
            rot = np.concatenate([np.zeros(3), self.rng.uniform(-0.8, 0.8, 3)])
            T = self.T_start @ se3.exp(rot)
            T[:3, 3] = self.rng.uniform([0.30, -0.30, 0.15], [0.70, 0.30, 0.55])
            self.T = T
            self.until = k + int(self.rng.integers(200, 1000))
        return self.T
