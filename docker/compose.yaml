# Two API servers sharing one PostgreSQL database, a Dask scheduler and two single-threaded workers;
# floor solves go to the workers, and a server that dies has its floors taken over by the other.
#   docker compose -f docker/compose.yaml up --build
# The API servers listen on 127.0.0.1:8000 and 127.0.0.1:8001 of the host (put a load balancer in
# front of both); the Dask dashboard on 127.0.0.1:8787. Set POSTGRES_PASSWORD for anything but a trial.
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

  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: agv
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:-agv}
      POSTGRES_DB: agv
    volumes:
      - agv-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "agv", "-d", "agv"]
      interval: 5s
      timeout: 3s
      retries: 10

  api-1: &api
    <<: *image
    command: ["agv-planner", "serve", "--host", "0.0.0.0", "--port", "8000", "--db", "postgresql://agv:${POSTGRES_PASSWORD:-agv}@postgres:5432/agv", "--dask-scheduler", "tcp://scheduler:8786"]
    ports:
      - "127.0.0.1:8000:8000"
    depends_on:
      postgres:
        condition: service_healthy
      scheduler:
        condition: service_healthy
      worker-1:
        condition: service_started
      worker-2:
        condition: service_started

  api-2:
    <<: *api
    ports:
      - "127.0.0.1:8001:8000"

volumes:
  agv-data: {}
