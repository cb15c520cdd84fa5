# The AGV planner image: the API (default command) and, with another command, a Dask scheduler or worker.
# Build from the repository root:  docker build -f docker/Dockerfile -t agv-planner .
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

WORKDIR /app
COPY pyproject.toml README.md ./
COPY planner_core ./planner_core
COPY service ./service
COPY scenarios ./scenarios
COPY openapi ./openapi
# Editable install keeps /app/scenarios next to the code: the OpenAPI examples are read from it.
RUN pip install -e ".[service]"

RUN useradd --create-home --uid 10001 --shell /usr/sbin/nologin agv \
    && mkdir -p /data \
    && chown agv:agv /data
USER agv

ENV AGV_PLANNER_HOST=0.0.0.0 \
    AGV_PLANNER_PORT=8000 \
    AGV_PLANNER_DB=/data/agv-planner.sqlite3
VOLUME ["/data"]
EXPOSE 8000

HEALTHCHECK --interval=15s --timeout=3s --start-period=30s --retries=3 \
    CMD ["python", "-c", "import sys, urllib.request; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=2).status == 200 else 1)"]

CMD ["agv-planner", "serve", "--host", "0.0.0.0", "--port", "8000", "--db", "/data/agv-planner.sqlite3"]
