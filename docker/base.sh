#!/usr/bin/env bash
# Build a local Python 3.11 base image from Debian's packages (debootstrap + docker import),
# for engines that cannot pull the Dockerfile's default base from an image registry.
#   docker/base.sh [IMAGE]          (default screwrail-base:bookworm; kept when it exists)
# DEBIAN_MIRROR overrides the mirror (default: the first Debian mirror apt is configured with).
# Needs root (debootstrap) and the debootstrap package (`make ci-deps` installs it).
set -euo pipefail

IMAGE="${1:-screwrail-base:bookworm}"
SUITE="${DEBIAN_SUITE:-bookworm}"
# python3 (3.11 in bookworm) + venv/pip; libgomp1 for Pinocchio's wheel (OpenMP)
PACKAGES="python3,python3-venv,python3-pip,ca-certificates,libgomp1"

if docker image inspect "$IMAGE" >/dev/null 2>&1; then
  echo "base: $IMAGE exists (docker rmi $IMAGE to rebuild)"
  exit 0
fi
[ "$(id -u)" -eq 0 ] || { echo "base: debootstrap needs root (or pull a registry base)" >&2; exit 1; }
command -v debootstrap >/dev/null 2>&1 || { echo "base: debootstrap missing (make ci-deps)" >&2; exit 1; }

mirror="${DEBIAN_MIRROR:-}"
if [ -z "$mirror" ]; then
  # deb822 "URIs:" lines or one-line "deb URL suite" entries; the first one ending in /debian
  mirror="$( { cat /etc/apt/sources.list /etc/apt/sources.list.d/*.list \
               /etc/apt/sources.list.d/*.sources 2>/dev/null || true; } | sed -nE 's#^(URIs:|deb( \[[^]]*\])?)[[:space:]]+([^[:space:]]+/debian)/?([[:space:]].*)?$#\3#p' \
             | sed -n 1p)"
fi
[ -n "$mirror" ] || { echo "base: no Debian mirror found in /etc/apt/sources.list*; set DEBIAN_MIRROR" >&2; exit 1; }

root="$(mktemp -d)"
cleanup() {
  # a failed debootstrap can leave proc/sys mounted in the target: never delete through them
  awk -v r="$root/" 'index($2, r) == 1 {print $2}' /proc/mounts | sort -r | xargs -r umount -l
  rm -rf --one-file-system "$root" "$root.log"
}
trap cleanup EXIT
echo "base: debootstrap $SUITE from $mirror (a few minutes)"
debootstrap --variant=minbase --include="$PACKAGES" "$SUITE" "$root" "$mirror" >"$root.log" 2>&1 \
  || { tail -n 20 "$root.log" >&2; exit 1; }
rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/var/lib/apt/lists/*
tar -C "$root" -c . | docker import \
  --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
  --change 'ENV LANG=C.UTF-8' \
  --change 'CMD ["python3"]' - "$IMAGE" >/dev/null
echo "base: $IMAGE ($(docker run --rm --network=none "$IMAGE" python3 --version))"
