# screwrail stack: one container per service, every service a client of the Zenoh router.
#
#   docker compose up                       # paced lock-step, scenario door_short
#   SCREWRAIL_CLOCK=realtime docker compose up
#   docker compose --profile telemetry up   # + Rerun recording to ./out/stack.rrd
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
  SCREWRAIL_SCENARIO: ${SCREWRAIL_SCENARIO:-door_short}
  SCREWRAIL_SEED: ${SCREWRAIL_SEED:-0}
  SCREWRAIL_TICK_EVERY: ${SCREWRAIL_TICK_EVERY:-20}

x-zenoh-config: &zenoh-config
  # the generated files hold absolute paths (the router's dictionary_file): same path inside
  ${ZENOH_CONFIG_DIR:-./zenoh}:${ZENOH_CONFIG_DIR:-/etc/screwrail/zenoh}:ro

x-service: &service
  image: screwrail:latest
  restart: on-failure
  depends_on:
    - router
  volumes:
    - *zenoh-config

services:
  router:
    build: .
    image: screwrail:latest
    restart: on-failure
    command: ["screwrail", "run", "router"]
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
      SIM_WAIT_FOR: ${SIM_WAIT_FOR:-controller,reshaper,identifier,operator_bridge}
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

  emulated_operator:
    <<: *service
    command: ["screwrail", "run", "emulated_operator"]
    environment:
      <<: *stack-env
      OPERATOR_BRIDGE_HOST: ${OPERATOR_BRIDGE_HOST:-operator_bridge}
      OPERATOR_PORT: ${OPERATOR_PORT:-7450}
    volumes: []  # a TCP client of the bridge only: no Zenoh session, no credentials
    depends_on:
      - operator_bridge

  telemetry:
    <<: *service
    profiles: ["telemetry"]
    command: ["screwrail", "run", "telemetry"]
    environment:
      <<: *stack-env
      ZENOH_CONFIG: ${ZENOH_CONFIG_TELEMETRY:-}
      TELEMETRY_RECORD: ${TELEMETRY_RECORD:-/out/stack.rrd}
    volumes:
      - *zenoh-config
      - ./out:/out
