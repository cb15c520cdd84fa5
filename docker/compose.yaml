# The API with a Dask scheduler and two single-threaded workers; floor solves go to the workers.
#   docker compose -f docker/compose.yaml up --build
# The API listens on 127.0.0.1:8000 of the host; the Dask dashboard on 127.0.0.1:8787.
name: agv-planner

x-image: &image
  image: agv-planner:latest
  build:
    context: ..
    dockerfile: docker/Dockerfile

services:
  scheduler:
    <<: *image
    command: ["dask", "scheduler", "--host", "0.0.0.0", "--port", "8786", "--dashboard-address", ":8787"]
    ports:
      - "127.0.0.1:8787:8787"
    healthcheck:
      test: ["CMD", "python", "-c", "import socket; socket.create_connection(('127.0.0.1', 8786), 2)"]
      interval: 10s
      timeout: 3s
      retries: 5

  worker-1:
    <<: *image
    command: ["dask", "worker", "tcp://scheduler:8786", "--nworkers", "1", "--nthreads", "1", "--name", "worker-1"]
    depends_on:
      scheduler:
        condition: service_healthy
    healthcheck:
      disable: true

  worker-2:
    <<: *image
    command: ["dask", "worker", "tcp://scheduler:8786", "--nworkers", "1", "--nthreads", "1", "--name", "worker-2"]
    depends_on:
      scheduler:
        condition: service_healthy
    healthcheck:
      disable: true

  api:
    <<: *image
    command: ["agv-planner", "serve", "--host", "0.0.0.0", "--port", "8000", "--db", "/data/agv-planner.sqlite3", "--dask-scheduler", "tcp://scheduler:8786"]
    ports:
      - "127.0.0.1:8000:8000"
    volumes:
      - agv-data:/data
    depends_on:
      scheduler:
        condition: service_healthy
      worker-1:
        condition: service_started
      worker-2:
        condition: service_started

volumes:
  agv-data: {}
