# One image for every screwrail service (the compose file picks the command).
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    MUJOCO_GL=egl

WORKDIR /app
COPY pyproject.toml README.md ./
COPY screwrail ./screwrail
COPY se3 ./se3
COPY schemas ./schemas
COPY robots ./robots
COPY services ./services
COPY experiments ./experiments
RUN pip install .

RUN useradd --create-home --uid 1000 screwrail
USER screwrail
ENTRYPOINT []
CMD ["screwrail", "--help"]
