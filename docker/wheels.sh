#!/usr/bin/env bash
# Fill the wheelhouse the image build installs from (offline, `pip install --no-index`):
# binary wheels of the runtime dependencies in pyproject.toml for the image's Python and
# platform (CPython 3.11, glibc x86_64), whatever the host's, plus the build backend.
#   docker/wheels.sh [DIR]            (default docker/wheels; skipped when up to date)
set -euo pipefail
cd "$(dirname "$0")/.."

DIR="${1:-docker/wheels}"
PY="${PYTHON:-python3}"
PYVER="${IMAGE_PYTHON_VERSION:-3.11}"
# bookworm has glibc 2.36: every manylinux tag up to it
PLATFORMS=(manylinux_2_36_x86_64 manylinux_2_35_x86_64 manylinux_2_34_x86_64 manylinux_2_31_x86_64
           manylinux_2_28_x86_64 manylinux_2_27_x86_64 manylinux_2_24_x86_64 manylinux_2_17_x86_64
           manylinux2014_x86_64 manylinux_2_12_x86_64 manylinux2010_x86_64 manylinux_2_5_x86_64
           manylinux1_x86_64)

reqs="$("$PY" - <<'PY'
import tomllib
with open("pyproject.toml", "rb") as f:
    data = tomllib.load(f)
for r in data["build-system"]["requires"] + data["project"]["dependencies"]:
    print(r)
PY
)"
key="$(printf '%s\n%s\n%s\n' "$PYVER" "${PLATFORMS[*]}" "$reqs" | sha256sum | cut -c1-16)"
if [ -f "$DIR/.key" ] && [ "$(cat "$DIR/.key")" = "$key" ] && [ -f "$DIR/requirements.txt" ]; then
  echo "wheels: $DIR up to date ($(ls "$DIR"/*.whl | wc -l) wheels)"
  exit 0
fi
mkdir -p "$DIR"
rm -f "$DIR"/*.whl "$DIR/.key"
plat_args=()
for p in "${PLATFORMS[@]}"; do plat_args+=(--platform "$p"); done
echo "wheels: pip download for CPython $PYVER manylinux x86_64 into $DIR"
# shellcheck disable=SC2086
PIP_FIND_LINKS= "$PY" -m pip download --quiet --only-binary=:all: --dest "$DIR" \
  --python-version "$PYVER" --implementation cp --abi "cp${PYVER/./}" --abi abi3 --abi none \
  "${plat_args[@]}" $reqs
# the image installs exactly these (the build backend is only for building screwrail)
"$PY" - >"$DIR/requirements.txt" <<'PY'
import tomllib
with open("pyproject.toml", "rb") as f:
    print("\n".join(tomllib.load(f)["project"]["dependencies"]))
PY
echo "$key" >"$DIR/.key"
echo "wheels: $(ls "$DIR"/*.whl | wc -l) wheels, $(du -sh "$DIR" | cut -f1)"
