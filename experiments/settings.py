"""The set-up of every experiment, fixed before any result was seen (stated in report.md).

- plant: `services.simulator.mismatch.DEFAULT` for every run and every controller; free
  motion and interaction run once more in the headline regime (experiments.sensitivity.
  HEADLINE, docs/experiments.md), whose tables lead report.md;
- identification (Table I): the `careful` emulated operator (services.operator_bridge.
  emulated_operator.CAREFUL), presses identify at start and end, reacts to the 30 N / 15 Nm
  haptic warning (stops after 0.25 s, waits 3 s, resumes);
- teleoperation (free motion, interaction): the `careless` operator (CARELESS: a straight
  chord instead of the arc, a 6 degree axis error, lagging and 30 % short rotation, tremor,
  drift, one pause); its stream is recorded under N1 / C4 and replayed into the others.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from services.controller.configs import NOMINAL_JOINT_INERTIA
from services.controller.energy_flow import NricGains
from services.operator_bridge.emulated_operator import CAREFUL, CARELESS, OperatorProfile
from services.simulator.mismatch import DEFAULT, ModelMismatch
from services.simulator.scenes import scene_names

TABLE1_SCENES: tuple[str, ...] = scene_names()[:8]
INTERACTION_SCENES: tuple[str, ...] = ("prismatic", "revolute_r30", "helical_r7p7_h3")
FREE_MOTION_SCENE = "door_free"
DOOR_IDENTIFICATION_SCENE = "revolute_r30"  # Table I row whose door the free-motion test uses
IDENTIFICATION_CONTROLLER = "IDENT"  # modified admittance, eq. 24 gains
FREE_MOTION_CONTROLLERS = ("N1", "N2", "N3", "N4")
INTERACTION_CONTROLLERS = ("C4", "C1", "C2", "C3", "N3")
"""C4 first: its commands are replayed into the others; N3 attached is C4 without the bound
(the paper's claim that N3 cannot be used for interaction is measured, not assumed)."""
INTERACTION_REPORTED = ("C1", "C2", "C3", "C4", "N3")  # the order of every table


HEADLINE_NRIC_BANDWIDTH = 100.0  # [rad/s] the headline regime's (docs/experiments.md)
"""NRIC inner-loop bandwidth of the headline regime: 16 Hz, below the 20-30 Hz first
resonance of harmonic-drive arms of this size, 6 degrees of phase at the 1 ms actuator
delay. The configurations' own 50 rad/s stays the default of every experiment."""


def nric_gains(omega: float) -> NricGains:
    """The NRIC gains of services/controller/configs.py for bandwidth ``omega`` [rad/s]: a
    critically damped inner loop per joint on the nominal joint inertia at HOME,
    K_γ = 2ω m_ii, K_p = ω/2, K_i = K_p²/4 (``nric_gains(50)`` = the configurations')."""
    if not omega > 0:
        raise ValueError(f"NRIC bandwidth must be > 0 rad/s, got {omega}")
    return NricGains(
        K_gamma=2.0 * omega * NOMINAL_JOINT_INERTIA,
        K_p=np.full(6, omega / 2.0),
        K_i=np.full(6, (omega / 2.0) ** 2 / 4.0),
    )


@dataclass(frozen=True)
class Settings:
    """Knobs of a suite run. `scale` < 1 shortens every task (travel and duration) for tests."""

    seed: int = 0
    mismatch: ModelMismatch = DEFAULT
    scale: float = 1.0
    identification_profile: OperatorProfile = CAREFUL
    teleoperation_profile: OperatorProfile = CARELESS
    max_duration: float = 60.0  # [s] simulated, cap of any run
    re_enable_after: float = 2.0  # [s] after a protective stop the operator re-enables
    table1_scenes: tuple[str, ...] = TABLE1_SCENES
    interaction_scenes: tuple[str, ...] = INTERACTION_SCENES
    jobs: int = 1
    rrd: bool = True
    csv: bool = True
    notes: tuple[str, ...] = field(default=())
    nric_bandwidth: float | None = None  # [rad/s]; None: the configurations' 50 rad/s
    headline: bool = True  # also run free motion and interaction in the headline regime

    def __post_init__(self) -> None:
        if not 0.05 <= self.scale <= 1.0:
            raise ValueError(f"scale must be in [0.05, 1], got {self.scale}")
