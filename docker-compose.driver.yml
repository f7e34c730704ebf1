# The driver swap: the stack on a driver that is not the simulator service.
#
#   make images
#   docker compose -f docker-compose.yml -f docker-compose.driver.yml up
#
# The `simulator` service keeps its name, its identity (the simulator's credentials volume:
# only it may publish state/joint, state/wrench, events/safety) and its place in the
# topology, but runs the stand-alone MuJoCo torque driver (drivers/mujoco_torque, written
# from docs/driver-contract.md alone) instead of services/simulator. For a real robot, put
# your driver's image and command here (docs/deploy.md says what the image must provide).
#
# Grouping: split. The controller stays its own service and talks to the driver over the
# network path of the contract (cmd/torque answering state/joint). The driver has its own
# real-time 1 kHz clock (a robot has no lock-step), so every service runs the real-time
# clock. There is no door and no scenario end: the stack runs until stopped (Ctrl-C), and
# the summary reports what happened without the door task's verdict.

x-realtime: &realtime
  SCREWRAIL_CLOCK: realtime

services:
  simulator:
    command: ["screwrail", "run", "mujoco_driver"]
    environment:
      <<: *realtime
      # ticks before the watchdog's safe hold; empty: the contract's 20
      SIM_WATCHDOG_STEPS: ${SIM_WATCHDOG_STEPS:-}
  controller:
    environment: *realtime
  reshaper:
    environment: *realtime
  identifier:
    environment: *realtime
  operator_bridge:
    environment: *realtime
  emulated_operator:
    environment: *realtime
  telemetry:
    environment: *realtime
  summary:
    environment: *realtime
