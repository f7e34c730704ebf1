"""Every timing budget of the stack, in one place (docs/runtime.md, "Budgets").

The period comes from the driver: the reference driver (the MuJoCo simulator) and the Indy7
run at 1 kHz; a driver with another period (a UR arm's 500 Hz) passes its own to the stages
it hosts (`ControllerStageConfig.dt`). Lock-step stamps are k · PERIOD_S (stamp <-> step).
"""

from __future__ import annotations

PERIOD_S = 1e-3
"""[s] the reference driver's period: one simulator step, one controller answer."""
TICK_EVERY = 20
"""Driver periods per operator tick: the operator chain (bridge -> reshaper -> setpoint) at
50 Hz, the VR controller's rate."""
IDENTIFIER_SAMPLE_EVERY = 10
"""Driver periods per identifier sample (100 Hz)."""

# ---- the 1 kHz loop --------------------------------------------------------------------
ON_TIME_S = 5e-4
"""[s] a period's torque is on time when it is applied within this of the period's deadline."""
RESYNC_AFTER_S = 0.02
"""[s] a tick this late re-bases the deadline schedule (a stall; the wall-clock plant steps
the periods it skipped)."""
WATCHDOG_PERIODS = 20
"""Periods in a row without a fresh torque that trip the watchdog (safe hold until fresh
torques and a re-enable). The reference on a real arm: libfranka ends its control loop when
the robot misses its commands for about 20 consecutive 1 kHz cycles (its
``communication_constraints_violation`` reflex)."""
MAX_CATCH_UP = 50
"""Wall-clock plant: the most skipped periods stepped after one stall (2.5 x the watchdog's
limit; the arm has long been in safe hold by then); the rest are counted, not stepped."""

# ---- staleness per hop -------------------------------------------------------------------
OPERATOR_STALE_S = 0.2
"""[s] reshaper: an operator command older than this (receiver's clock) holds the setpoint."""
SETPOINT_MAX_AGE_S = 0.2
"""[s] controller, real time: a setpoint older than this (its clock) is stale: hold the
measured pose (counted as ``setpoint_stale_holds``)."""
PEER_SILENT_S = 1.0
"""[s] lock-step driver: no answer to the current state for this long is a fault."""
ESTIMATE_WAIT_S = 10.0
"""[s] lock-step controller: the longest wait at a tick for an identification's estimate."""
