# The real-time grouping: the controller's 1 kHz stage runs inside the simulator's loop (as a
# robot driver hosts its controller: ros2_control's controller manager, libfranka's control
# callback); only setpoints, estimates and modes cross processes, at the operator's 50 Hz.
#
#   docker compose -f docker-compose.yml -f docker-compose.realtime.yml up --exit-code-from summary
#
# `screwrail up --clock realtime` applies this file (`--split` keeps one process per stage).
services:
  simulator:
    command: ["screwrail", "run", "simulator", "--host", "controller"]
    environment:
      SCREWRAIL_CLOCK: realtime
      SCREWRAIL_MODE: ${SCREWRAIL_MODE:-}
      # one process, one Zenoh session: the grouping's identity may publish what the
      # simulator and the controller may (screwrail/runtime/access_control.py, GROUPINGS)
      ZENOH_CONFIG: ${ZENOH_CONFIG_SIMULATOR_CONTROLLER:-/etc/screwrail/zenoh/simulator_controller/simulator_controller.json5}
      # the hosted controller is up with the simulator: nobody else to wait for on its behalf
      SIM_WAIT_FOR: ${SIM_WAIT_FOR:-reshaper,identifier,operator_bridge,summary}
    volumes:
      - zenoh_simulator_controller:/etc/screwrail/zenoh/simulator_controller:ro
    # SCHED_FIFO for the non-root container user (SCREWRAIL_RT_PRIORITY) needs the rtprio
    # limit raised: add docker-compose.rtprio.yml. It is not here because an engine that may
    # not raise the limit (rootless, or its own hard limit 0) refuses to start the container
  router:
    volumes:  # added to the router's: it holds every identity's volume
      - zenoh_simulator_controller:/etc/screwrail/zenoh/simulator_controller
  reshaper: &realtime
    environment:
      SCREWRAIL_CLOCK: realtime
  identifier: *realtime
  operator_bridge: *realtime
  emulated_operator: *realtime
  telemetry: *realtime
  summary: *realtime
  controller:
    # its stage runs in the simulator's process; `--profile split` starts it anyway
    profiles: ["split"]

volumes:
  zenoh_simulator_controller:
