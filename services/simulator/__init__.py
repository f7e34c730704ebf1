"""Simulator: the MuJoCo plant that stands in for a real Indy7 driver (docs/driver-contract.md).

Pure cores (no clocks, no threads, simulated time only):
- ``core.Simulator``: ``step(tau) -> (JointStateSample, WrenchSample)`` at dt = 1 ms,
  ``ground_truth()`` for the ``sim/`` key only.
- ``scenes``: the eight Table I constraints and the free-motion door (``get_scene(name)``).
- ``fixtures``: drawer / door / valve built with ``mujoco.MjSpec`` for any axis, point, pitch.
- ``mismatch``: what the plant differs by from the nominal model (``IDEAL``, ``DEFAULT``).
- ``ft_sensor``: MuJoCo reading -> our wrench convention; bias, noise, low-pass, delay.
- ``safety``: safe hold (g(q) - D dq) and protective-stop limits; ``watchdog``: command watchdog.
- ``calibration``: measured realised helix pitch and grasp stiffness (ground truth).
"""
