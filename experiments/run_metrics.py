"""Per-run metrics with one name each across the free-motion and interaction experiments.

Declared in docs/experiments.md before the sensitivity grid was run:

- ``force_peak_N``, ``force_rms_N``: peak and RMS of the measured contact-force norm |f|;
- ``protective_stops``: the simulator's protective stops (100 N / 30 N m);
- ``bound_active_steps``: steps in which some |τ_a,i| > c_i (the bound of eq. 6 acted);
- ``max_tau_a_over_c``: max over steps and joints of |τ_a,i| / c_i, with the c of section IV
  also for the unbounded configurations (how far they are from the bound);
- ``oscillation``: RMS [N] of |f| after a second-order Butterworth high-pass at 5 Hz,
  zero-phase, over the whole run (the operator moves below 2 Hz); a run oscillates when it
  is above ``OSCILLATION_THRESHOLD_N``;
- ``lie_error_clipped_steps``: steps in which the Lie law's error clip acted (the error
  |λ_des − λ_cur| of eq. 21 scaled down to its maximum; not in the paper, so it is counted
  and flagged in the controller's status on every step it acts). 0 for the task-PD laws.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.signal import butter, sosfiltfilt

from experiments.lockstep import Trajectory
from services.metrics import wrench_stats
from services.simulator.plant import DT

OSCILLATION_HIGHPASS_HZ = 5.0  # [Hz]
OSCILLATION_THRESHOLD_N = 2.0  # [N] RMS of the high-passed |f|


def oscillation(wrench: NDArray[np.float64], dt: float = DT) -> float:
    """RMS [N] of the force norm of ``wrench`` (n, 6) after the 5 Hz high-pass (0 if short)."""
    f = np.linalg.norm(np.asarray(wrench, dtype=float)[:, :3], axis=1)
    if len(f) < 64:
        return 0.0
    sos = butter(2, OSCILLATION_HIGHPASS_HZ, btype="highpass", fs=1.0 / dt, output="sos")
    return float(np.sqrt(np.mean(sosfiltfilt(sos, f) ** 2)))


@dataclass(frozen=True)
class RunMetrics:
    force_peak_N: float
    force_rms_N: float
    protective_stops: int
    bound_active_steps: int
    max_tau_a_over_c: float
    oscillation: float
    lie_error_clipped_steps: int = 0

    @property
    def oscillates(self) -> bool:
        return self.oscillation > OSCILLATION_THRESHOLD_N


def run_metrics(tr: Trajectory) -> RunMetrics:
    """The declared metrics of one run."""
    s = wrench_stats(tr.wrench)
    return RunMetrics(
        force_peak_N=s.force_peak_N,
        force_rms_N=s.force_rms_N,
        protective_stops=tr.counters.protective_stops,
        bound_active_steps=tr.counters.energy_flow_clipped_steps,
        max_tau_a_over_c=tr.max_tau_a_over_c,
        oscillation=oscillation(tr.wrench),
        lie_error_clipped_steps=tr.counters.lie_error_clipped_steps,
    )
