#!/usr/bin/env bash
# Set up what CI's tests need beyond pip: a running Docker engine (Debian's docker.io, started
# in the background when none answers), the Compose v2 plugin (built from the Go module proxy
# when missing), debootstrap (for `make images` without an image registry) and Chromium (the
# browser test of the live view).
# Needs root only when something is missing; with everything in place it changes nothing.
set -euo pipefail

COMPOSE_VERSION="${COMPOSE_VERSION:-v5.6.0}"
DOCKERD_LOG="${DOCKERD_LOG:-/var/log/dockerd.log}"
PLUGIN_DIR="${DOCKER_CONFIG:-$HOME/.docker}/cli-plugins"

say() { echo "ci-deps: $*"; }
need_root() {
  if [ "$(id -u)" -ne 0 ]; then
    say "$1 is missing and installing it needs root (run \`make ci-deps\` as root)" >&2
    exit 1
  fi
}
engine_up() { timeout 10 docker info >/dev/null 2>&1; }
apt_install() {
  need_root "$*"
  if [ -z "${APT_UPDATED:-}" ]; then
    apt-get update -qq
    APT_UPDATED=1
  fi
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@" >/dev/null
}

# 1. the engine
if ! engine_up; then
  command -v dockerd >/dev/null 2>&1 || apt_install docker.io
  command -v docker >/dev/null 2>&1 || apt_install docker.io
  need_root "a running dockerd"
  say "starting dockerd (log: $DOCKERD_LOG)"
  nohup dockerd >"$DOCKERD_LOG" 2>&1 &
  for _ in $(seq 1 60); do
    engine_up && break
    sleep 1
  done
  engine_up || { say "dockerd did not answer within 60 s; last lines of $DOCKERD_LOG:" >&2;
                 tail -n 20 "$DOCKERD_LOG" >&2; exit 1; }
fi
say "engine $(docker version --format '{{.Server.Version}}')"

# 2. the Compose v2 plugin
if ! docker compose version >/dev/null 2>&1; then
  command -v go >/dev/null 2>&1 || { say "the compose plugin is missing and no Go toolchain \
is on PATH to build it; install docker-compose-plugin instead" >&2; exit 1; }
  say "building docker compose $COMPOSE_VERSION from the Go module proxy"
  scratch="$(mktemp -d)"
  trap 'rm -rf "$scratch"' EXIT
  (
    cd "$scratch"
    go mod init compose-build >/dev/null 2>&1
    go get "github.com/docker/compose/v5/cmd@$COMPOSE_VERSION" >/dev/null 2>&1
    mkdir -p "$PLUGIN_DIR"
    CGO_ENABLED=0 go build -trimpath -o "$PLUGIN_DIR/docker-compose" \
      -ldflags "-s -w -X github.com/docker/compose/v5/internal.Version=$COMPOSE_VERSION" \
      github.com/docker/compose/v5/cmd
  )
fi
say "$(docker compose version)"

# 3. debootstrap, for a local base image when no registry answers
command -v debootstrap >/dev/null 2>&1 || apt_install debootstrap

# 4. Chromium, for the live-view test in a real browser (tests/telemetry/test_live_view.py)
[ -x "${SCREWRAIL_CHROMIUM:-/usr/bin/chromium}" ] || apt_install chromium
say "ready"
