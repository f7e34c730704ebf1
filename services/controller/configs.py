"""The paper's named configurations (section IV) with their default gains (eqs. 24–26).

Free motion (IV-B): N1 task PD, N2 PD + VF, N3 Lie control + projection, N4 N3 + bounded
energy flow. Interaction (IV-C): C1 conventional admittance (Λ = I, τ_fb = 0), C2 C1 + VF,
C3 modified admittance (bounded flow), C4 proposed (C3 + projection + Lie control).
Our reading (docs/architecture.md, "Admittance structure"): every configuration runs the
same nominal robot + NRIC structure; N1–N3 and C1–C2 use Λ = I, N4, C3, C4 the bound c.
"IDENT" is the identification run of IV-A: modified admittance (C3's structure) with eq. 24's gains.

Gains: eq. 25 for the task PD and VF (N1, N2 and, "the same as in the previous experiment",
C1–C3); eq. 26 for the Lie controller (N3, N4, C4); c = (10, 10, 8, 6, 5, 3) Nm.

NRIC gains (the paper gives none; chosen here): per joint, a critically damped inner loop of
bandwidth ω = 50 rad/s on the nominal joint inertia m_ii at HOME (2.39, 3.30, 1.07, 0.31,
0.20, 0.08 kg m², armature included): K_γ = 2ω m_ii ≈ 100 m_ii, K_p = ω/2 = 25 /s (so
K_γK_p = ω² m_ii), K_i = K_p²/4 = 156 /s² (PID zeros at −K_p/2, double; the cubic
m s³ + K_γ s² + K_γK_p s + K_γK_i is stable since K_p > m K_i/K_γ). Discrete margin:
K_γ dt / m_ii = 0.1 ≪ 2. Joint-1 stiffness K_γK_p ≈ 6000 Nm/rad: the 10 Nm bound is reached
at 1.7 mrad of nominal/real error — the bound is tight, as in the paper.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from services.controller.energy_flow import NricGains
from services.controller.records import Array, ControllerError

K_EQ24 = np.array([100.0, 100, 100, 16, 16, 16])
D_EQ24 = np.array([250.0, 250, 250, 40, 40, 40])
K_EQ25 = np.array([250.0, 250, 250, 40, 40, 40])
D_EQ25 = np.array([250.0, 250, 250, 40, 40, 40])
K_VF_EQ25 = np.array([500.0, 500, 500, 120, 120, 120])
D_VF_EQ25 = np.array([100.0, 100, 100, 24, 24, 24])
KP_SE3_EQ26 = np.full(6, 45.0)
KV_SE3_EQ26 = np.full(6, 45.0)
BOUND_C = np.array([10.0, 10.0, 8.0, 6.0, 5.0, 3.0])  # [Nm] section IV

NRIC_BANDWIDTH = 50.0  # [rad/s]
NOMINAL_JOINT_INERTIA = np.array([2.39, 3.30, 1.07, 0.31, 0.20, 0.08])  # [kg m²] diag M(HOME)
NRIC_GAINS = NricGains(
    K_gamma=2.0 * NRIC_BANDWIDTH * NOMINAL_JOINT_INERTIA,
    K_p=np.full(6, NRIC_BANDWIDTH / 2.0),
    K_i=np.full(6, (NRIC_BANDWIDTH / 2.0) ** 2 / 4.0),
)
HOLD_DAMPING = np.array([20.0, 20.0, 10.0, 4.0, 4.0, 2.0])  # [Nm s/rad] safe hold

MODE_NAMES = ("N1", "N2", "N3", "N4", "C1", "C2", "C3", "C4", "IDENT")
HOLD = "hold"


@dataclass(frozen=True)
class ControllerConfig:
    """One named configuration: which laws, which structure, which gains."""

    name: str
    law: str  # "task_pd" (eq. 4) or "lie" (eqs. 17–23)
    virtual_fixture: bool  # add the VF wrench (eq. 25 gains)
    bounded: bool  # bounded bidirectional energy flow (eq. 6) instead of Λ = I
    project: bool  # project the setpoint on its constraint (eq. 15) before the Lie law
    K: Array = field(default_factory=lambda: K_EQ25.copy())  # task PD stiffness (6,)
    D: Array = field(default_factory=lambda: D_EQ25.copy())  # task PD damping (6,)
    K_vf: Array = field(default_factory=lambda: K_VF_EQ25.copy())
    D_vf: Array = field(default_factory=lambda: D_VF_EQ25.copy())
    Kp_se3: Array = field(default_factory=lambda: KP_SE3_EQ26.copy())
    Kv_se3: Array = field(default_factory=lambda: KV_SE3_EQ26.copy())
    bound: Array = field(default_factory=lambda: BOUND_C.copy())  # c [Nm], used when bounded
    nric: NricGains = NRIC_GAINS

    def __post_init__(self) -> None:
        if self.law not in ("task_pd", "lie"):
            raise ControllerError(f"law must be 'task_pd' or 'lie', got {self.law!r}")
        if self.law == "lie" and self.virtual_fixture:
            raise ControllerError(f"{self.name}: the VF is a task-PD baseline (N2, C2)")


CONFIGURATIONS: dict[str, ControllerConfig] = {
    "N1": ControllerConfig("N1", "task_pd", virtual_fixture=False, bounded=False, project=False),
    "N2": ControllerConfig("N2", "task_pd", virtual_fixture=True, bounded=False, project=False),
    "N3": ControllerConfig("N3", "lie", virtual_fixture=False, bounded=False, project=True),
    "N4": ControllerConfig("N4", "lie", virtual_fixture=False, bounded=True, project=True),
    "C1": ControllerConfig("C1", "task_pd", virtual_fixture=False, bounded=False, project=False),
    "C2": ControllerConfig("C2", "task_pd", virtual_fixture=True, bounded=False, project=False),
    "C3": ControllerConfig("C3", "task_pd", virtual_fixture=False, bounded=True, project=False),
    "C4": ControllerConfig("C4", "lie", virtual_fixture=False, bounded=True, project=True),
    "IDENT": ControllerConfig(
        "IDENT", "task_pd", virtual_fixture=False, bounded=True, project=False,
        K=K_EQ24, D=D_EQ24,
    ),
}


def config(name: str, **overrides: object) -> ControllerConfig:
    """The named configuration, with fields replaced by ``overrides`` (e.g. ``bound=...``)."""
    if name not in CONFIGURATIONS:
        raise ControllerError(f"unknown configuration {name!r}; valid: {sorted(CONFIGURATIONS)}")
    return replace(CONFIGURATIONS[name], **overrides)  # type: ignore[arg-type]
