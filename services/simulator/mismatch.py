"""The plant's deviation from the nominal robot model, stated up front per scenario.

Controllers only ever see ``robots.indy7.pinocchio_model()`` (the nominal model). The plant
the simulator integrates differs by a :class:`ModelMismatch`: joint friction, a payload the
nominal model does not know, link mass/inertia errors, an F/T sensor with bias, noise,
low-pass and delay, and a compliant attachment (grasp) to the fixture. The same mismatch is
used for every controller of a comparison; ``description()`` says what it is.

Realism items (each off by default, so ``DEFAULT`` = the ``gentle`` preset is today's plant
bit for bit): an F/T output slower than the control rate (sample-and-hold, the age carried),
an actuator/communication delay, Stribeck friction with joint-to-joint spread (in the
per-joint values), harmonic-drive joint elasticity (services.simulator.elasticity), and
physics substeps inside the 1 ms control step that integrate a stiff,
lightly damped attachment stably. ``REALISTIC`` is the headline regime of
docs/experiments.md; ``description()`` names each realism item that is on.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from robots.description import Payload
from services.simulator.elasticity import HARMONIC_DRIVE, JointElasticity

Vec6 = tuple[float, float, float, float, float, float]
CONTROL_DT = 0.001  # [s] the control step (services.simulator.plant.DT)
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
    sample_period_steps: int = 1  # output sample-and-hold period [1 kHz steps]; 1 = every step

    @property
    def sample_rate_hz(self) -> float:
        """The output rate [Hz] (1 kHz steps / sample period)."""
        return 1000.0 / self.sample_period_steps

    def __post_init__(self) -> None:
        if self.noise_force_std < 0 or self.noise_torque_std < 0:
            raise ValueError(f"noise std must be >= 0: {self}")
        if self.cutoff_hz is not None and self.cutoff_hz <= 0:
            raise ValueError(f"cutoff_hz must be > 0 or None, got {self.cutoff_hz}")
        if self.delay_steps < 0:
            raise ValueError(f"delay_steps must be >= 0, got {self.delay_steps}")
        if self.sample_period_steps < 1:
            raise ValueError(f"sample_period_steps must be >= 1, got {self.sample_period_steps}")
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
    physics_substeps: int = 1  # MuJoCo steps per 1 ms control step (dt_physics = 1 ms / n)
    actuator_delay_steps: int = 0  # [1 kHz steps] command of step k acts in step k + delay
    joint_stribeck: Vec6 = ZERO6  # static minus Coulomb friction [N m] (0 = no Stribeck)
    stribeck_velocity: float = 0.05  # [rad/s] decay velocity of the Stribeck term
    joint_elasticity: JointElasticity | None = None  # two-mass harmonic-drive joints; None: rigid

    def __post_init__(self) -> None:
        for label, v in (
            ("joint_damping", self.joint_damping),
            ("joint_coulomb", self.joint_coulomb),
            ("joint_stribeck", self.joint_stribeck),
        ):
            if len(v) != 6 or min(v) < 0:
                raise ValueError(f"{label} must be 6 non-negative values, got {v}")
        if len(self.link_scale) != 6 or min(self.link_scale) <= 0:
            raise ValueError(f"link_scale must be 6 positive factors, got {self.link_scale}")
        if self.physics_substeps < 1:
            raise ValueError(f"physics_substeps must be >= 1, got {self.physics_substeps}")
        if self.attachment_solref[0] < 2 * self.physics_dt - 1e-12:
            raise ValueError(
                f"attachment timeconst {self.attachment_solref[0]} s < 2 dt "
                f"({self.physics_dt} s) is unstable in MuJoCo"
            )
        if self.actuator_delay_steps < 0:
            raise ValueError(f"actuator_delay_steps must be >= 0, got {self.actuator_delay_steps}")
        if self.stribeck_velocity <= 0:
            raise ValueError(f"stribeck_velocity must be > 0, got {self.stribeck_velocity}")

    @property
    def physics_dt(self) -> float:
        """MuJoCo's time step [s] (the 1 ms control step over the substeps)."""
        return CONTROL_DT / self.physics_substeps

    @property
    def has_stribeck(self) -> bool:
        return max(self.joint_stribeck) > 0.0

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
            + self._realism()
        )

    def _realism(self) -> str:
        """The realism items that are on (empty for today's plant, whose text is unchanged)."""
        parts = []
        if self.physics_substeps > 1:
            ms = 1e3 * self.physics_dt
            parts.append(f"{self.physics_substeps} physics substeps of {ms:g} ms")
        if self.ft.sample_period_steps > 1:
            parts.append(f"F/T output sampled and held at {self.ft.sample_rate_hz:g} Hz")
        if self.actuator_delay_steps > 0:
            parts.append(f"actuator delay {self.actuator_delay_steps} ms")
        if self.has_stribeck:
            parts.append(f"Stribeck static-minus-Coulomb {list(self.joint_stribeck)} N m, "
                         f"Stribeck velocity {self.stribeck_velocity} rad/s")
        if self.joint_elasticity is not None:
            parts.append(self.joint_elasticity.description())
        return (" Realism: " + "; ".join(parts) + ".") if parts else ""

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

GENTLE = DEFAULT
"""Today's plant under its preset name (the same object: every default run is unchanged)."""

HANDLE_MASS = 0.3  # [kg] the fixture handle (services.simulator.fixtures)
HANDLE_INERTIA = 3e-3  # [kg m^2]
ATTACHMENT_ZETA = 0.05  # damping ratio of a bolted printed tool (structural damping)
ROTATIONAL_LEVER_SQ = 0.01  # [m^2] rotational stiffness = k * (0.1 m)^2 (today's 3e4 / 300)
FRICTION_SPREAD: Vec6 = (1.2, 0.8, 1.1, 0.9, 1.25, 0.75)  # joint-to-joint factors
STRIBECK_RATIO = 1.5  # static / Coulomb friction of the headline's harmonic drives


def bolted_attachment(k: float) -> tuple[tuple[float, float], tuple[float, float]]:
    """(stiffness, damping) of a bolted tool of translational stiffness ``k`` [N/m]: the
    rotational stiffness k * 0.1 m^2 and damping ratio 0.05 on the handle's mass/inertia."""
    kr = k * ROTATIONAL_LEVER_SQ
    c = 2.0 * ATTACHMENT_ZETA * float(np.sqrt(k * HANDLE_MASS))
    cr = 2.0 * ATTACHMENT_ZETA * float(np.sqrt(kr * HANDLE_INERTIA))
    return (k, kr), (c, cr)


MILD_FT = DEFAULT.ft
"""Today's sensor: 1 kHz output, 100 Hz low-pass, 2 ms delay."""

RFT80_FT = FTSensorConfig(
    noise_force_std=0.15,
    noise_torque_std=0.006,
    bias=DEFAULT.ft.bias,
    cutoff_hz=30.0,
    delay_steps=5,
    sample_period_steps=5,
)
"""An RFT80-class unit read through the robot controller: 200 Hz output (held), on-board
30 Hz low-pass, 5 ms transport delay (stated assumptions, docs/experiments.md)."""


def _scaled(v: Vec6, f: float, spread: bool) -> Vec6:
    s = FRICTION_SPREAD if spread else ONE6
    a, b, c, d, e, g = (round(x * f * k, 9) for x, k in zip(v, s, strict=True))
    return (a, b, c, d, e, g)


def realistic(
    *,
    k: float = 1.0e5,
    ft: FTSensorConfig = RFT80_FT,
    friction: float = 3.0,
    elastic: bool = False,
    name: str | None = None,
) -> ModelMismatch:
    """The headline regime's plant (``k``, ``ft``, ``friction`` and ``elastic`` are axes of
    the sensitivity grid; the NRIC bandwidth is the controller's, experiments.settings).
    ``friction`` = 1: today's friction, no Stribeck, no spread; ``elastic``: the stated
    harmonic-drive joints (services.simulator.elasticity.HARMONIC_DRIVE)."""
    from dataclasses import replace

    stiff, damp = bolted_attachment(k)
    heavy = friction != 1.0
    return replace(
        DEFAULT,
        name=name or "realistic",
        joint_damping=_scaled(DEFAULT.joint_damping, friction, heavy),
        joint_coulomb=_scaled(DEFAULT.joint_coulomb, friction, heavy),
        joint_stribeck=_scaled(DEFAULT.joint_coulomb, friction * (STRIBECK_RATIO - 1.0), True)
        if heavy else ZERO6,
        ft=ft,
        attachment_stiffness=stiff,
        attachment_damping=damp,
        attachment_solref=(0.0005, 1.0),
        physics_substeps=4,
        actuator_delay_steps=1,
        joint_elasticity=HARMONIC_DRIVE if elastic else None,
    )


REALISTIC = realistic()
"""The headline regime of docs/experiments.md: the plant most like an Indy7 with an
RFT80-class sensor and a bolted printed tool. Opt-in (the experiments default to GENTLE)."""

REALISTIC_ELASTIC = realistic(elastic=True, name="realistic_elastic")
"""The headline regime with harmonic-drive joint elasticity (the grid's elasticity axis)."""

MISMATCHES: dict[str, ModelMismatch] = {
    "ideal": IDEAL, "default": DEFAULT, "gentle": GENTLE, "realistic": REALISTIC,
    "realistic_elastic": REALISTIC_ELASTIC,
}


def as_array(v: Vec6) -> np.ndarray:
    """A Vec6 tuple as a float array (6,)."""
    return np.asarray(v, dtype=float)
