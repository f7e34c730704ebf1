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
# Access control is ON by default (docs/security.md): the router's container first runs the
# one-shot init step `screwrail acl --init`, which writes one identity per service (user,
# random password; the router's rules from the key table) into one named volume per identity
# on first start (kept afterwards; owned by the service user, folders 0700, files 0600), then
# runs the router as the service user; each other service mounts only its own volume,
# read-only, and starts once the router is healthy. (Not a container of its own: a container
# that exits would end `docker compose up --exit-code-from summary` at once.) The router
# refuses a session without credentials; only the controller may publish
# cmd/torque. `screwrail up` generates the same files per run into a private temporary
# folder. To turn it off (one explicit variable; the stack then logs a warning):
#   SCREWRAIL_ACCESS_CONTROL=off docker compose up
# Your own files instead (TLS, another robot id): ZENOH_CONFIG_<SERVICE>=<path in the volume>.

x-stack-env: &stack-env
  ZENOH_CONNECT: ${ZENOH_CONNECT:-tcp/router:7447}
  ROBOT_ID: ${ROBOT_ID:-indy7}
  SCREWRAIL_CLOCK: ${SCREWRAIL_CLOCK:-lockstep}
  SCREWRAIL_SCENARIO: ${SCREWRAIL_SCENARIO:-door_task}
  SCREWRAIL_SEED: ${SCREWRAIL_SEED:-0}
  SCREWRAIL_TICK_EVERY: ${SCREWRAIL_TICK_EVERY:-20}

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

# the router's container: as root, the init step writes the identities into their volumes
# (`screwrail acl --init`, kept once written), then the router runs as uid 1000; `screwrail
# up` runs only the command (it writes the same files itself, per run)
x-zenoh-init: &zenoh-init
  user: "0:0"
  entrypoint: ["sh", "-c", "screwrail acl --init /etc/screwrail/zenoh --owner 1000:1000 &&
    exec setpriv --reuid=1000 --regid=1000 --init-groups \"$$@\"", "zenoh-init"]

x-service: &service
  image: screwrail:latest
  init: true  # signals reach the service (not PID 1), so a stop takes no grace period
  restart: on-failure
  depends_on: *healthy-router

services:
  router:
    <<: *zenoh-init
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
      ZENOH_CONFIG: ${ZENOH_CONFIG_ROUTER:-/etc/screwrail/zenoh/router/router.json5}
      # on (default) or off: the one switch (off: open files, and the init step warns)
      SCREWRAIL_ACCESS_CONTROL: ${SCREWRAIL_ACCESS_CONTROL:-on}
      # the motion path (router, simulator, controller) at SCHED_FIFO when set
      # (`screwrail up --rt-priority N`; in Docker also needs the SYS_NICE capability below)
      SCREWRAIL_RT_PRIORITY: ${SCREWRAIL_RT_PRIORITY:-}
    cap_add: [SYS_NICE]
    volumes:  # every identity: the init step writes them (the router's dictionary has all)
      - zenoh_router:/etc/screwrail/zenoh/router
      - zenoh_simulator:/etc/screwrail/zenoh/simulator
      - zenoh_controller:/etc/screwrail/zenoh/controller
      - zenoh_reshaper:/etc/screwrail/zenoh/reshaper
      - zenoh_identifier:/etc/screwrail/zenoh/identifier
      - zenoh_operator_bridge:/etc/screwrail/zenoh/operator_bridge
      - zenoh_telemetry:/etc/screwrail/zenoh/telemetry
      - zenoh_summary:/etc/screwrail/zenoh/summary
      - zenoh_supervisor:/etc/screwrail/zenoh/supervisor

  simulator:
    <<: *service
    command: ["screwrail", "run", "simulator"]
    environment:
      <<: *stack-env
      ZENOH_CONFIG: ${ZENOH_CONFIG_SIMULATOR:-/etc/screwrail/zenoh/simulator/simulator.json5}
      SCREWRAIL_RT_PRIORITY: ${SCREWRAIL_RT_PRIORITY:-}
      # the first step waits until these are up, so no service misses the start
      SIM_WAIT_FOR: ${SIM_WAIT_FOR:-controller,reshaper,identifier,operator_bridge,summary}
      # empty: the scenario's end (door_task: 14 s simulated); 0: run until stopped
      SIM_MAX_STEPS: ${SIM_MAX_STEPS:-}
    cap_add: [SYS_NICE]
    volumes:
      - zenoh_simulator:/etc/screwrail/zenoh/simulator:ro

  controller:
    <<: *service
    command: ["screwrail", "run", "controller"]
    environment:
      <<: *stack-env
      ZENOH_CONFIG: ${ZENOH_CONFIG_CONTROLLER:-/etc/screwrail/zenoh/controller/controller.json5}
      SCREWRAIL_MODE: ${SCREWRAIL_MODE:-}
      SCREWRAIL_RT_PRIORITY: ${SCREWRAIL_RT_PRIORITY:-}
    cap_add: [SYS_NICE]
    volumes:
      - zenoh_controller:/etc/screwrail/zenoh/controller:ro

  reshaper:
    <<: *service
    command: ["screwrail", "run", "reshaper"]
    environment:
      <<: *stack-env
      ZENOH_CONFIG: ${ZENOH_CONFIG_RESHAPER:-/etc/screwrail/zenoh/reshaper/reshaper.json5}
    volumes:
      - zenoh_reshaper:/etc/screwrail/zenoh/reshaper:ro

  identifier:
    <<: *service
    command: ["screwrail", "run", "identifier"]
    environment:
      <<: *stack-env
      ZENOH_CONFIG: ${ZENOH_CONFIG_IDENTIFIER:-/etc/screwrail/zenoh/identifier/identifier.json5}
      # the simulated gripper's stated grasp stiffness [N/m, N m/rad] (mismatch.DEFAULT);
      # set it empty for a rigid grasp, or to your gripper's for a real robot
      IDENTIFIER_GRASP_STIFFNESS: ${IDENTIFIER_GRASP_STIFFNESS-30000 300}
      IDENTIFIER_PUBLISH_ESTIMATE: ${IDENTIFIER_PUBLISH_ESTIMATE:-}
    volumes:
      - zenoh_identifier:/etc/screwrail/zenoh/identifier:ro

  operator_bridge:
    <<: *service
    command: ["screwrail", "run", "operator_bridge"]
    environment:
      <<: *stack-env
      ZENOH_CONFIG: ${ZENOH_CONFIG_OPERATOR_BRIDGE:-/etc/screwrail/zenoh/operator_bridge/operator_bridge.json5}
      SCREWRAIL_MODE: ${SCREWRAIL_MODE:-}
      OPERATOR_HOST: ${OPERATOR_HOST:-0.0.0.0}
      OPERATOR_PORT: ${OPERATOR_PORT:-7450}
    ports:
      - "127.0.0.1:7450:7450"
    volumes:
      - zenoh_operator_bridge:/etc/screwrail/zenoh/operator_bridge:ro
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
    # a TCP client of the bridge only: no Zenoh session, no credentials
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
      ZENOH_CONFIG: ${ZENOH_CONFIG_TELEMETRY:-/etc/screwrail/zenoh/telemetry/telemetry.json5}
      TELEMETRY_RECORD: ${TELEMETRY_RECORD:-/out/stack.rrd}
      # a live viewer to stream to as well, e.g. the viewer service's
      # rerun+http://viewer:9876/proxy (docs/telemetry.md); empty: the recording only
      TELEMETRY_VIEWER: ${TELEMETRY_VIEWER:-}
    volumes:
      - zenoh_telemetry:/etc/screwrail/zenoh/telemetry:ro
      - ${SCREWRAIL_OUT:-./out}:/out

  summary:
    <<: [*out-writer, *service]
    # its exit code is the verdict (`--exit-code-from summary`): never restarted
    restart: "no"
    command: ["screwrail", "run", "summary"]
    environment:
      <<: *stack-env
      ZENOH_CONFIG: ${ZENOH_CONFIG_SUMMARY:-/etc/screwrail/zenoh/summary/summary.json5}
      SUMMARY_OUT: ${SUMMARY_OUT:-/out}
    volumes:
      - zenoh_summary:/etc/screwrail/zenoh/summary:ro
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

# one volume per identity: each service mounts only its own, the router all of them (its init
# step writes them); zenoh_supervisor holds the credentials of `screwrail enable`
volumes:
  zenoh_router:
  zenoh_simulator:
  zenoh_controller:
  zenoh_reshaper:
  zenoh_identifier:
  zenoh_operator_bridge:
  zenoh_telemetry:
  zenoh_summary:
  zenoh_supervisor:
