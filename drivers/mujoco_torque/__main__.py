"""``python -m drivers.mujoco_torque``: the driver node."""

from drivers.mujoco_torque.node import main

raise SystemExit(main())
