#!/usr/bin/env bash
# `make images`: every image docker-compose.yml uses (screwrail:latest), built offline.
#
# 1. the wheelhouse (docker/wheels.sh: pip download for the image's Python and platform);
# 2. the base: $BASE_IMAGE if set; else the Dockerfile's default when present locally or
#    pullable (a bounded probe: REGISTRY_PROBE_S, default 20 s); else the local base built
#    from Debian's packages (docker/base.sh, screwrail-base:bookworm, kept once built);
# 3. docker build, with --network=none on a base that has every system library (the local
#    base; a registry slim image installs libgomp1 from Debian, so that build needs the network).
set -euo pipefail
cd "$(dirname "$0")/.."

IMAGE="${IMAGE:-screwrail:latest}"
LOCAL_BASE="${LOCAL_BASE:-screwrail-base:bookworm}"
DEFAULT_BASE="$(sed -n 's/^ARG BASE_IMAGE=//p' Dockerfile)"
PROBE_S="${REGISTRY_PROBE_S:-20}"

timeout 20 docker info >/dev/null 2>&1 || {
  echo "images: no Docker engine answers (as root: make ci-deps)" >&2; exit 1; }

docker/wheels.sh

have() { docker image inspect "$1" >/dev/null 2>&1; }
base="${BASE_IMAGE:-}"
if [ -z "$base" ]; then
  if have "$DEFAULT_BASE"; then
    base="$DEFAULT_BASE"
  elif have "$LOCAL_BASE"; then
    base="$LOCAL_BASE"
  elif timeout "$PROBE_S" docker pull --quiet "$DEFAULT_BASE" >/dev/null 2>&1; then
    base="$DEFAULT_BASE"
  else
    echo "images: no registry answered within ${PROBE_S} s: building the local base $LOCAL_BASE"
    docker/base.sh "$LOCAL_BASE"
    base="$LOCAL_BASE"
  fi
fi
have "$base" || docker pull "$base"

network=()
if docker run --rm --network=none "$base" sh -c "ldconfig -p | grep -q 'libgomp\.so\.1'"; then
  network=(--network=none)
fi
echo "images: building $IMAGE on $base ${network[*]:-(with network: the base lacks libgomp1)}"
start=$(date +%s)
# the classic builder by default: it uses local-only base images as they are
DOCKER_BUILDKIT="${DOCKER_BUILDKIT:-0}" docker build --quiet "${network[@]}" \
  --build-arg BASE_IMAGE="$base" -t "$IMAGE" . >/dev/null
echo "images: $IMAGE built in $(( $(date +%s) - start )) s ($(docker image inspect \
  --format '{{.Size}}' "$IMAGE" | awk '{printf "%.0f MB", $1 / 1e6}'))"
