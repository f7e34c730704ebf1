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
    # SCHED_FIFO for a non-root container user (with SCREWRAIL_RT_PRIORITY) needs the
    # rtprio limit raised: SCREWRAIL_RTPRIO_LIMIT=99. An engine that may not raise it (a
    # rootless one, or one whose own hard limit is 0) refuses to start the container with
    # it, so it stays 0 (normal scheduling) unless asked for
    ulimits:
      rtprio: ${SCREWRAIL_RTPRIO_LIMIT:-0}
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
