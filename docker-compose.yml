# screwrail stack: one container per service, every service a client of the Zenoh router.
#
#   make images                                        # build the image (offline: docs/deploy.md)
#   docker compose up --exit-code-from summary         # the whole door task, ends, reports
#   docker compose --profile telemetry up --exit-code-from summary   # + ./out/stack.rrd
#   SCREWRAIL_CLOCK=realtime docker compose up
#
# The default scenario, door_task, is the whole task driven by the emulated operator alone:
# demonstrate the door with identify pressed, identify it, then teleoperate it constrained
# (C4). At its end (14 s simulated) every service exits 0; the summary service prints
# progress while it runs, then the summary, and writes ./out/summary.json; its exit code is
# the verdict (revolute, axis within 1 deg, point within 5 mm, no protective stop).
#
# `screwrail up` reads THIS file (services, commands, environment, profiles) and runs the same
# topology as local processes, pointing the ${...} endpoints at loopback (docs/runtime.md).
# Only the operator bridge's TCP port is published, and only on the host's loopback.
#
# Access control / TLS (docs/security.md): every service that connects to the router loads
# its own Zenoh config file, ZENOH_CONFIG=${ZENOH_CONFIG_<SERVICE>} (empty: none), from the
# directory ${ZENOH_CONFIG_DIR} mounted read-only at the same path in every container:
#   python -m screwrail.runtime.access_control /etc/screwrail/zenoh
#   ZENOH_CONFIG_DIR=/etc/screwrail/zenoh \
#   ZENOH_CONFIG_ROUTER=/etc/screwrail/zenoh/router.json5 \
#   ZENOH_CONFIG_CONTROLLER=/etc/screwrail/zenoh/controller.json5 ... docker compose up

x-stack-env: &stack-env
  ZENOH_CONNECT: ${ZENOH_CONNECT:-tcp/router:7447}
  ROBOT_ID: ${ROBOT_ID:-indy7}
  SCREWRAIL_CLOCK: ${SCREWRAIL_CLOCK:-lockstep}
  SCREWRAIL_SCENARIO: ${SCREWRAIL_SCENARIO:-door_task}
  SCREWRAIL_SEED: ${SCREWRAIL_SEED:-0}
  SCREWRAIL_TICK_EVERY: ${SCREWRAIL_TICK_EVERY:-20}

x-zenoh-config: &zenoh-config
  # the generated files hold absolute paths (the router's dictionary_file): same path inside
  ${ZENOH_CONFIG_DIR:-./zenoh}:${ZENOH_CONFIG_DIR:-/etc/screwrail/zenoh}:ro

x-healthy-router: &healthy-router
  router:
    condition: service_healthy

# a service that writes ./out: its container starts as root only to make /out writable by
# the service user whoever owns the folder on the host (mode a+rwx, owner unchanged, so
# `make clean` works for the host user), then runs the command as uid 1000; `screwrail up`
# runs only the command
x-out-writer: &out-writer
  user: "0:0"
  entrypoint: ["sh", "-c", "chmod a+rwx /out && exec setpriv --reuid=1000 --regid=1000
    --init-groups \"$$@\"", "out-writer"]

x-service: &service
  image: screwrail:latest
  init: true  # signals reach the service (not PID 1), so a stop takes no grace period
  restart: on-failure
  depends_on: *healthy-router
  volumes:
    - *zenoh-config

services:
  router:
    build:
      context: .
      args:
        BASE_IMAGE: ${BASE_IMAGE:-python:3.11.11-slim-bookworm}
    image: screwrail:latest
    init: true
    restart: on-failure
    command: ["screwrail", "run", "router"]
    healthcheck:  # listening on 7447 (0x1D17); no connection made
      test: ["CMD", "grep", "-q", ":1D17 00000000:0000 0A", "/proc/net/tcp"]
      interval: 2s
      timeout: 3s
      retries: 60
    environment:
      # inside the compose network the router must listen on the container's interface;
      # `screwrail up` sets loopback. Not published to the host.
      ZENOH_LISTEN: ${ZENOH_LISTEN:-tcp/0.0.0.0:7447}
      ZENOH_CONFIG: ${ZENOH_CONFIG_ROUTER:-}
      # the motion path (router, simulator, controller) at SCHED_FIFO when set
      # (`screwrail up --rt-priority N`; in Docker also needs the SYS_NICE capability below)
      SCREWRAIL_RT_PRIORITY: ${SCREWRAIL_RT_PRIORITY:-}
    cap_add: [SYS_NICE]
    volumes:
      - *zenoh-config

  simulator:
    <<: *service
    command: ["screwrail", "run", "simulator"]
    environment:
      <<: *stack-env
      ZENOH_CONFIG: ${ZENOH_CONFIG_SIMULATOR:-}
      SCREWRAIL_RT_PRIORITY: ${SCREWRAIL_RT_PRIORITY:-}
      # the first step waits until these are up, so no service misses the start
      SIM_WAIT_FOR: ${SIM_WAIT_FOR:-controller,reshaper,identifier,operator_bridge,summary}
      # empty: the scenario's end (door_task: 14 s simulated); 0: run until stopped
      SIM_MAX_STEPS: ${SIM_MAX_STEPS:-}
    cap_add: [SYS_NICE]

  controller:
    <<: *service
    command: ["screwrail", "run", "controller"]
    environment:
      <<: *stack-env
      ZENOH_CONFIG: ${ZENOH_CONFIG_CONTROLLER:-}
      SCREWRAIL_MODE: ${SCREWRAIL_MODE:-}
      SCREWRAIL_RT_PRIORITY: ${SCREWRAIL_RT_PRIORITY:-}
    cap_add: [SYS_NICE]

  reshaper:
    <<: *service
    command: ["screwrail", "run", "reshaper"]
    environment:
      <<: *stack-env
      ZENOH_CONFIG: ${ZENOH_CONFIG_RESHAPER:-}

  identifier:
    <<: *service
    command: ["screwrail", "run", "identifier"]
    environment:
      <<: *stack-env
      ZENOH_CONFIG: ${ZENOH_CONFIG_IDENTIFIER:-}
      # the simulated gripper's stated grasp stiffness [N/m, N m/rad] (mismatch.DEFAULT);
      # set it empty for a rigid grasp, or to your gripper's for a real robot
      IDENTIFIER_GRASP_STIFFNESS: ${IDENTIFIER_GRASP_STIFFNESS-30000 300}
      IDENTIFIER_PUBLISH_ESTIMATE: ${IDENTIFIER_PUBLISH_ESTIMATE:-}

  operator_bridge:
    <<: *service
    command: ["screwrail", "run", "operator_bridge"]
    environment:
      <<: *stack-env
      ZENOH_CONFIG: ${ZENOH_CONFIG_OPERATOR_BRIDGE:-}
      SCREWRAIL_MODE: ${SCREWRAIL_MODE:-}
      OPERATOR_HOST: ${OPERATOR_HOST:-0.0.0.0}
      OPERATOR_PORT: ${OPERATOR_PORT:-7450}
    ports:
      - "127.0.0.1:7450:7450"
    healthcheck:  # listening on 7450 (0x1D1A); a connection would take the device's place
      test: ["CMD", "grep", "-q", ":1D1A 00000000:0000 0A", "/proc/net/tcp"]
      interval: 2s
      timeout: 3s
      retries: 90

  emulated_operator:
    <<: *service
    command: ["screwrail", "run", "emulated_operator"]
    environment:
      <<: *stack-env
      OPERATOR_BRIDGE_HOST: ${OPERATOR_BRIDGE_HOST:-operator_bridge}
      OPERATOR_PORT: ${OPERATOR_PORT:-7450}
    volumes: []  # a TCP client of the bridge only: no Zenoh session, no credentials
    depends_on:
      operator_bridge:
        condition: service_healthy

  telemetry:
    <<: [*out-writer, *service]
    profiles: ["telemetry"]
    # an unwritable recording path is an error at start-up (exit 2), not a restart loop
    restart: "no"
    command: ["screwrail", "run", "telemetry"]
    environment:
      <<: *stack-env
      ZENOH_CONFIG: ${ZENOH_CONFIG_TELEMETRY:-}
      TELEMETRY_RECORD: ${TELEMETRY_RECORD:-/out/stack.rrd}
      # a live viewer to stream to as well, e.g. the viewer service's
      # rerun+http://viewer:9876/proxy (docs/telemetry.md); empty: the recording only
      TELEMETRY_VIEWER: ${TELEMETRY_VIEWER:-}
    volumes:
      - *zenoh-config
      - ${SCREWRAIL_OUT:-./out}:/out

  summary:
    <<: [*out-writer, *service]
    # its exit code is the verdict (`--exit-code-from summary`): never restarted
    restart: "no"
    command: ["screwrail", "run", "summary"]
    environment:
      <<: *stack-env
      ZENOH_CONFIG: ${ZENOH_CONFIG_SUMMARY:-}
      SUMMARY_OUT: ${SUMMARY_OUT:-/out}
    volumes:
      - *zenoh-config
      - ${SCREWRAIL_OUT:-./out}:/out

  viewer:
    image: screwrail:latest
    init: true
    profiles: ["viewer"]
    restart: "no"
    # Rerun's web viewer for the live stream (docs/telemetry.md). Its page (9090) and data
    # port (9876) bind every interface inside the container and are published on the host's
    # loopback only. Run with the telemetry profile and
    #   TELEMETRY_VIEWER=rerun+http://viewer:9876/proxy
    # then open http://127.0.0.1:9090/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A9876%2Fproxy
    command: ["screwrail", "run", "viewer", "--bind", "0.0.0.0"]
    ports:
      - "127.0.0.1:${VIEWER_PORT:-9090}:9090"
      - "127.0.0.1:${VIEWER_GRPC_PORT:-9876}:9876"
