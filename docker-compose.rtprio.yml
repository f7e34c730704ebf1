# SCHED_FIFO inside the containers of the real-time grouping: the rtprio limit the non-root
# container user needs to take the priority SCREWRAIL_RT_PRIORITY asks for.
#
#   SCREWRAIL_RT_PRIORITY=50 docker compose -f docker-compose.yml \
#       -f docker-compose.realtime.yml -f docker-compose.rtprio.yml up --exit-code-from summary
#
# The engine must be allowed to raise the limit (a rootful engine whose own hard limit is at
# least 99, or CAP_SYS_RESOURCE); otherwise it refuses to start the containers ("error setting
# rlimit type 14"), which is why this is a file of its own.
services:
  simulator:
    ulimits:
      rtprio: 99
  router:
    ulimits:
      rtprio: 99
  controller:
    ulimits:
      rtprio: 99
