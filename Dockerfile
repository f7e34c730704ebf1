# One image for every screwrail service (the compose file picks the command).
#
#   make images     fills docker/wheels (pip download for this image's Python and platform),
#                   builds the local base when no image registry answers, then this file
#                   with --network=none (docs/deploy.md)
#
# BASE_IMAGE: a Debian bookworm image with Python 3.11 (python3 -m venv must work). The
# default is pulled from a registry; docker/base.sh builds screwrail-base:bookworm from
# Debian's packages instead.
ARG BASE_IMAGE=python:3.11.11-slim-bookworm

# ---- the run-time system: every system library the wheels load -------------------------
FROM ${BASE_IMAGE} AS system
# libgomp1: Pinocchio's wheel links OpenMP. The local base has it; a slim image gets it from
# Debian (that build step needs the network, the local base's does not).
RUN if ! ldconfig -p | grep -q 'libgomp\.so\.1'; then \
      apt-get update && apt-get install -y --no-install-recommends libgomp1 \
      && rm -rf /var/lib/apt/lists/*; \
    fi
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    MUJOCO_GL=egl \
    MPLCONFIGDIR=/tmp/matplotlib \
    VIRTUAL_ENV=/opt/screwrail \
    PATH=/opt/screwrail/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin

# ---- deps: a virtual environment from the wheelhouse only (no index, no network) ---------
FROM system AS deps
COPY docker/wheels /wheels
RUN python3 -m venv /opt/screwrail \
    && pip install --no-index --find-links /wheels -r /wheels/requirements.txt

# ---- build: screwrail's own wheel (the build backend from the wheelhouse too) ------------
FROM deps AS build
WORKDIR /src
COPY pyproject.toml README.md ./
COPY screwrail ./screwrail
COPY se3 ./se3
COPY schemas ./schemas
COPY robots ./robots
COPY services ./services
COPY drivers ./drivers
COPY experiments ./experiments
RUN pip wheel --no-index --find-links /wheels --no-deps --wheel-dir /dist .

# ---- the image: the environment without the wheelhouse and the sources; a source change
# rebuilds only the last small layers ------------------------------------------------------
FROM system
COPY --from=deps /opt/screwrail /opt/screwrail
COPY --from=build /dist /dist
RUN pip install --no-index --no-deps /dist/*.whl \
    && python3 -c "import pinocchio, mujoco, rerun, zenoh, screwrail.runtime.cli" \
    && useradd --create-home --uid 1000 screwrail
USER screwrail
WORKDIR /home/screwrail
ENTRYPOINT []
CMD ["screwrail", "--help"]
