"""The plant's deviation from the nominal robot model, stated up front per scenario.

Controllers only ever see ``robots.indy7.pinocchio_model()`` (the nominal model). The plant
the simulator integrates differs by a :class:`ModelMismatch`: joint friction, a payload the
nominal model does not know, link mass/inertia errors, an F/T sensor with bias, noise,
low-pass and delay, and a compliant attachment (grasp) to the fixture. The same mismatch is
used for every controller of a comparison; ``description()`` says what it is.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from robots.description import Payload

Vec6 = tuple[float, float, float, float, float, float]
ZERO6: Vec6 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
ONE6: Vec6 = (1.0, 1.0, 1.0, 1.0, 1.0, 1.0)


@dataclass(frozen=True)
class FTSensorConfig:
    """A wrist F/T sensor as its driver delivers it (after taring and tool-weight removal).

    ``bias``: residual offset (f [N], n [Nm]) left after taring; ``noise_*_std``: white noise
    per axis; ``cutoff_hz``: first-order low-pass (None = off); ``delay_steps``: transport
    delay in 1 kHz steps.
    """

    noise_force_std: float = 0.0  # [N]
    noise_torque_std: float = 0.0  # [Nm]
    bias: Vec6 = ZERO6
    cutoff_hz: float | None = None  # [Hz]
    delay_steps: int = 0

    def __post_init__(self) -> None:
        if self.noise_force_std < 0 or self.noise_torque_std < 0:
            raise ValueError(f"noise std must be >= 0: {self}")
        if self.cutoff_hz is not None and self.cutoff_hz <= 0:
            raise ValueError(f"cutoff_hz must be > 0 or None, got {self.cutoff_hz}")
        if self.delay_steps < 0:
            raise ValueError(f"delay_steps must be >= 0, got {self.delay_steps}")
        if len(self.bias) != 6:
            raise ValueError(f"bias must have 6 entries (f, n), got {self.bias}")


@dataclass(frozen=True)
class ModelMismatch:
    """Plant = nominal model + these differences (none of them visible to controllers)."""

    name: str
    joint_damping: Vec6 = ZERO6  # viscous friction [N m s/rad]
    joint_coulomb: Vec6 = ZERO6  # Coulomb friction [N m] (MuJoCo frictionloss)
    payload: Payload | None = None  # carried by the plant's tool, unknown to the nominal model
    link_scale: Vec6 = ONE6  # plant mass & inertia of link1..6 / nominal
    ft: FTSensorConfig = field(default_factory=FTSensorConfig)
    attachment_solref: tuple[float, float] = (0.002, 1.0)  # weld (timeconst [s], damping ratio)
    attachment_stiffness: tuple[float, float] | None = None  # grasp [N/m, N m/rad]; None: rigid
    attachment_damping: tuple[float, float] = (60.0, 0.6)  # grasp [N s/m, N m s/rad]

    def __post_init__(self) -> None:
        for label, v in (
            ("joint_damping", self.joint_damping),
            ("joint_coulomb", self.joint_coulomb),
        ):
            if len(v) != 6 or min(v) < 0:
                raise ValueError(f"{label} must be 6 non-negative values, got {v}")
        if len(self.link_scale) != 6 or min(self.link_scale) <= 0:
            raise ValueError(f"link_scale must be 6 positive factors, got {self.link_scale}")
        if self.attachment_solref[0] < 0.002:
            raise ValueError(
                f"attachment timeconst {self.attachment_solref[0]} s < 2 dt is unstable in MuJoCo"
            )

    def description(self) -> str:
        """One paragraph stating the mismatch, for logs and experiment reports."""
        pl = "none"
        if self.payload is not None:
            com = tuple(round(c, 3) for c in self.payload.com_tool)
            pl = f"{self.payload.mass:.2f} kg at {com} m"
        ft = self.ft
        return (
            f"mismatch '{self.name}': joint viscous friction {list(self.joint_damping)} N m s/rad, "
            f"Coulomb {list(self.joint_coulomb)} N m; unknown payload {pl} (tool frame); "
            f"link mass/inertia scale {list(self.link_scale)}; F/T bias {list(ft.bias)}, "
            f"noise {ft.noise_force_std} N / {ft.noise_torque_std} N m (1 sigma), low-pass "
            f"{ft.cutoff_hz} Hz, delay {ft.delay_steps} ms; grasp stiffness "
            f"{self.attachment_stiffness or 'rigid'} (N/m, N m/rad), damping "
            f"{self.attachment_damping}, weld solref {self.attachment_solref}."
        )

    def with_ft(self, ft: FTSensorConfig) -> ModelMismatch:
        """The same mismatch with another F/T sensor model."""
        from dataclasses import replace

        return replace(self, ft=ft)


IDEAL = ModelMismatch(name="ideal")
"""Plant = nominal model, perfect sensor, stiff attachment (tests, sanity checks)."""

DEFAULT = ModelMismatch(
    name="default",
    joint_damping=(1.0, 1.0, 0.6, 0.3, 0.3, 0.2),
    joint_coulomb=(2.0, 2.0, 1.2, 0.5, 0.5, 0.3),
    payload=Payload(mass=0.3, com_tool=(0.0, 0.01, 0.10)),
    link_scale=(1.05, 0.95, 1.08, 0.92, 1.05, 0.95),
    ft=FTSensorConfig(
        noise_force_std=0.15,
        noise_torque_std=0.006,
        bias=(0.3, -0.2, 0.4, 0.01, -0.01, 0.005),
        cutoff_hz=100.0,
        delay_steps=2,
    ),
    attachment_stiffness=(3.0e4, 300.0),
    attachment_damping=(60.0, 0.6),
)
"""What a real Indy7-class arm with a wrist F/T sensor differs by; used by the experiments.

Friction ~1-2 % of the torque limits (harmonic drives), an unmodelled 0.3 kg gripper
payload, +-5-8 % link inertia errors, a 100 Hz-filtered sensor with 2 ms delay, a grasp of
finite stiffness (30 kN/m, 300 N m/rad: 1 mm at the 30 N warning threshold).
Chosen before any result, not tuned to produce one.
"""

MISMATCHES: dict[str, ModelMismatch] = {m.name: m for m in (IDEAL, DEFAULT)}


def as_array(v: Vec6) -> np.ndarray:
    """A Vec6 tuple as a float array (6,)."""
    return np.asarray(v, dtype=float)
