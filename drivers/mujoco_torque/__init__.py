"""A minimal stand-alone network-torque driver: a MuJoCo plant of a registry robot (indy7 by
default, `--robot-model NAME` for any of `screwrail robot list`) behind the driver contract's
network path (docs/driver-contract.md), written from the contract alone.

It is what a real robot's driver is to the stack: it publishes ``state/joint`` (n joints, the
robot's count) and ``state/wrench`` every 1 kHz tick of its own clock, applies the newest
``cmd/torque`` (clipped to the torque limits, invalid commands and commands of another joint
count rejected and counted), holds the arm in safe hold
(g(q) - D dq from the robot's own model) before the first command, after a watchdog trip and
in a protective stop, releases only on an explicit re-enable with fresh commands, and counts
what the contract names in ``stats/{service}``. It has the real-time clock only (a real robot
has no lock-step), no scene and no ground truth.

    python -m drivers.mujoco_torque --connect tcp/127.0.0.1:7447 --robot indy7
    python -m drivers.mujoco_torque --connect tcp/127.0.0.1:7447 --robot arm1 --robot-model panda
    screwrail run mujoco_driver ...          # the same

Modules: `robot` (the robot by registry name: plant, model, home, limits, safe-hold damping),
`safety` (the pure hold/trip/re-enable state machine), `plant` (the MuJoCo arm and its F/T
sensor in the contract's convention), `node` (the Zenoh edge and the 1 kHz loop).
"""
