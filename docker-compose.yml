# A Seeker cluster on one workstation: PostgreSQL as the shared job table,
# the seeker (coordinator, gRPC on 50051, viewer and /metrics on 8080) and a
# worker service that scales:
#
#     deploy/make-token.sh                      # once: writes deploy/secrets/seeker-token
#     docker compose up -d                      # database, seeker, one worker
#     docker compose up -d --scale worker=4     # four workers
#     docker compose logs -f seeker             # watch the run
#
# The token is a compose secret read from a file outside the image (its path
# can be changed with SEEKER_TOKEN_FILE); nothing secret is written here.
# Validate this file with `docker-compose -f docker-compose.yml config -q`.
#
# TLS (off here; docs/operations.md says how to make the files): add compose
# secrets for the PEM files beside seeker_token, e.g.
#
#     secrets:
#       seeker_tls_cert: {file: ./deploy/secrets/seeker.pem}
#       seeker_tls_key:  {file: ./deploy/secrets/seeker.key}
#       seeker_tls_ca:   {file: ./deploy/secrets/ca.pem}
#
# then give the seeker `--tls-cert /run/secrets/seeker_tls_cert --tls-key
# /run/secrets/seeker_tls_key` (its certificate must name the host `seeker`,
# and `localhost` for the health check and `seeker status` from the host),
# give the worker `--seeker https://seeker:50051 --tls-ca
# /run/secrets/seeker_tls_ca`, and add `--tls-ca /run/secrets/seeker_tls_ca`
# to the health check with `--addr localhost:50051`. For mutual TLS add
# `--tls-client-ca /run/secrets/seeker_tls_ca` to the seeker and
# `--tls-cert`/`--tls-key` with a client certificate to the worker and the
# health check.

# Both Seeker services run the one image built from deploy/Dockerfile; the
# second build is a cache hit.
x-seeker-image: &seeker-image
  image: seeker:0.1.0
  build:
    context: .
    dockerfile: deploy/Dockerfile

services:
  postgres:
    image: postgres:16
    environment:
      POSTGRES_USER: seeker
      POSTGRES_DB: seeker
      # Trust is acceptable only because the database sits on the internal
      # `backend` network, which has no route out and no host port: only
      # the seeker can reach it.
      POSTGRES_HOST_AUTH_METHOD: trust
    volumes:
      - pgdata:/var/lib/postgresql/data
    networks:
      - backend
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U seeker -d seeker"]
      interval: 5s
      timeout: 3s
      retries: 20
    restart: unless-stopped

  seeker:
    <<: *seeker-image
    command:
      - seeker
      - start
      - --space
      - ${SEEKER_SPACE:-/opt/seeker/examples/fmtv-space.toml}
      - --db
      - postgres://seeker@postgres:5432/seeker
      - --listen
      - 0.0.0.0:50051
      - --http
      - 0.0.0.0:8080
      # Compose runs the evaluation in the worker service, so the seeker
      # only coordinates.
      - --local-workers
      - "0"
      - --token-file
      - /run/secrets/seeker_token
    secrets:
      - seeker_token
    depends_on:
      postgres:
        condition: service_healthy
    networks:
      - backend
      - default
    # Loopback only: the viewer, /metrics and `seeker status` from this
    # machine, nothing from the network.
    ports:
      - "127.0.0.1:50051:50051"
      - "127.0.0.1:8080:8080"
    healthcheck:
      # Standard gRPC health checking (grpc.health.v1, service ""), by the
      # seeker's own binary: the same command Kubernetes and Slurm run.
      # Exit 0 serving, 4 not serving, 5 unreachable.
      test: ["CMD", "seeker", "health", "--addr", "127.0.0.1:50051", "--timeout", "2"]
      interval: 5s
      timeout: 5s
      retries: 12
      start_period: 10s
    # A finished run exits 0 and stays down; a crash is restarted and the
    # job table in PostgreSQL lets it resume.
    restart: on-failure

  worker:
    <<: *seeker-image
    # No container_name and no host port, so `--scale worker=N` can start
    # any number of identical workers.
    command:
      - worker
      - --seeker
      - http://seeker:50051
      - --token-file
      - /run/secrets/seeker_token
      # One evaluation thread per worker by default, so N workers use N
      # cores; set WORKER_THREADS for fewer, larger workers.
      - --threads
      - ${WORKER_THREADS:-1}
    secrets:
      - seeker_token
    depends_on:
      seeker:
        condition: service_healthy
    networks:
      - default
    # Workers drain on SIGTERM: the grace period lets the job in hand finish
    # and report before compose kills the container.
    stop_grace_period: 2m
    # A worker exits 0 when the run is over and stays down with the seeker;
    # a crash is restarted. (`unless-stopped` restarted every worker of a
    # finished run, to retry a seeker that was gone for good.)
    restart: on-failure

secrets:
  seeker_token:
    file: ${SEEKER_TOKEN_FILE:-./deploy/secrets/seeker-token}

networks:
  default: {}
  backend:
    internal: true

volumes:
  pgdata: {}
