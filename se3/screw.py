"""Screws from lines in se(3) and back (paper eqs. 3, 10-12).

A constraint's direction l = (eta, xi) in T0's body frame is a (scaled) screw twist.
Pitch is the standard h = xi.eta / |xi|^2 [m/rad] (Lynch & Park). The paper's eq. 12
divides once more by |eta|, which is not dimensionally a pitch; we do not use it.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

PRISMATIC_ROTATION_TOLERANCE = 1e-9  # |xi| / |l| below this -> pure translation


class ScrewKind(StrEnum):
    PRISMATIC = "prismatic"
    ROTATIONAL = "rotational"  # revolute or helical; the identifier decides which


@dataclass(frozen=True)
class Screw:
    """A screw axis in some frame (see the owner's docstring for which)."""

    kind: ScrewKind
    axis: Array  # (3,) unit direction S
    point: Array | None  # (3,) point q on the axis nearest the frame origin [m]; None if prismatic
    pitch: float | None  # h [m/rad]; None if prismatic

    @property
    def radius(self) -> float | None:
        """Distance of the frame origin to the axis, r = |q| [m]."""
        return None if self.point is None else float(np.linalg.norm(self.point))

    @property
    def lead(self) -> float | None:
        """Advance per revolution, 2 pi h [m/rev]."""
        return None if self.pitch is None else 2 * np.pi * self.pitch


def twist_from_screw(S: ArrayLike, q: ArrayLike | None = None, h: float = 0.0) -> Array:
    """Unit screw twist (v, w) (eq. 3): prismatic (S, 0) if q is None, else (-S x q + h S, S)."""
    axis = np.asarray(S, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    if q is None:
        return np.concatenate([axis, np.zeros(3)])
    point = np.asarray(q, dtype=np.float64)
    return np.concatenate([-np.cross(axis, point) + h * axis, axis])


def screw_from_line(
    line: ArrayLike, rotation_tolerance: float = PRISMATIC_ROTATION_TOLERANCE
) -> Screw:
    """Screw parameters of a line direction l = (eta, xi) (eqs. 10-11, standard pitch).

    Prismatic when |xi| <= rotation_tolerance * |l|: S = eta/|eta|. Otherwise S = xi/|xi|,
    q = xi x eta / |xi|^2 (eq. 10), h = xi.eta / |xi|^2 (not eq. 12, see module docstring).
    """
    line = np.asarray(line, dtype=np.float64)
    eta, xi = line[:3], line[3:]
    norm_xi = float(np.linalg.norm(xi))
    if norm_xi <= rotation_tolerance * float(np.linalg.norm(line)):
        return Screw(ScrewKind.PRISMATIC, eta / np.linalg.norm(eta), None, None)
    q = np.cross(xi, eta) / norm_xi**2
    h = float(xi @ eta) / norm_xi**2
    return Screw(ScrewKind.ROTATIONAL, xi / norm_xi, q, h)


def screw_to_base(screw: Screw, T_base_frame: ArrayLike) -> Screw:
    """Express a screw given in `frame` (e.g. T0's body frame) in the base frame."""
    T = np.asarray(T_base_frame, dtype=np.float64)
    R, p = T[:3, :3], T[:3, 3]
    axis = R @ screw.axis
    if screw.point is None:
        return Screw(screw.kind, axis, None, None)
    point = p + R @ screw.point
    # Keep the point nearest the base origin's projection convention: nearest to T0's origin.
    return Screw(screw.kind, axis, point, screw.pitch)


def screw_to_frame(screw: Screw, T_base_frame: ArrayLike) -> Screw:
    """Inverse of `screw_to_base`: express a base-frame screw in `frame`."""
    T = np.asarray(T_base_frame, dtype=np.float64)
    R, p = T[:3, :3], T[:3, 3]
    axis = R.T @ screw.axis
    if screw.point is None:
        return Screw(screw.kind, axis, None, None)
    point = R.T @ (screw.point - p)
    point = point - (point @ axis) * axis  # the axis point nearest the frame origin
    return Screw(screw.kind, axis, point, screw.pitch)
