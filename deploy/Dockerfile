# One runtime image holding both Seeker binaries (`seeker`, the coordinator,
# and `worker`) and the example design space. Container health checks run
# `seeker health` (standard grpc.health.v1), so the image needs no separate
# probe and no Go toolchain. Build from the repository root:
#
#     docker build -f deploy/Dockerfile -t seeker:0.1.0 .
#
# No token is baked in: the seeker and the workers read it at run time from
# --token-file (a compose secret or a Kubernetes Secret mounted as a file) or
# from the SEEKER_TOKEN environment variable.
#
# The base images are build arguments, so a machine without a registry can
# build on images of its own; the `runtime-prebuilt` target takes binaries
# cargo already built instead of compiling them (deploy/local-images.sh uses
# both). There is no `# syntax=` line: the engine's built-in frontend
# (BuildKit, the default from Docker 23 on) has every feature used here, and
# the line would make every build pull a frontend image.
ARG RUST_IMAGE=rust:1.95-bookworm
ARG RUNTIME_IMAGE=debian:bookworm-slim

# ---- Rust build stage: compiles the workspace's two binaries. ----
FROM ${RUST_IMAGE} AS build
# protoc for the gRPC code generation and the OpenSSL headers in case a
# dependency links the system TLS library; both stay in this stage only.
# Versions are not pinned: bookworm's own updates are the security fixes.
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends protobuf-compiler pkg-config libssl-dev \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
# The cache mounts keep the registry and the target folder between builds, so
# a rebuild after a source change recompiles only the changed crates. The
# binaries are copied out of the cached target folder inside the same step,
# because a cache mount is not part of the image layer.
RUN --mount=type=cache,target=/usr/local/cargo/registry \
    --mount=type=cache,target=/src/target \
    cargo build --release --locked -p seeker -p worker \
 && mkdir -p /out \
 && cp target/release/seeker target/release/worker /out/

# ---- Runtime base: a slim Debian with the user, the ports and the command. ----
FROM ${RUNTIME_IMAGE} AS runtime-base
# ca-certificates for TLS connections to an external PostgreSQL, libssl3 for
# a binary linked against the system OpenSSL, tini as PID 1 so SIGTERM
# reaches the process and workers drain instead of being killed. A base that
# has them already (one made with debootstrap --include) is left as it is,
# so that building on it needs no network.
# hadolint ignore=DL3008
RUN if [ "$(dpkg-query -W -f='${db:Status-Status} ' ca-certificates libssl3 tini 2>/dev/null)" \
        != "installed installed installed " ]; then \
      apt-get update \
      && apt-get install -y --no-install-recommends ca-certificates libssl3 tini \
      && rm -rf /var/lib/apt/lists/*; \
    fi
# A fixed numeric uid lets Kubernetes check runAsNonRoot and lets a host
# make a token file readable to the container user.
ARG SEEKER_UID=10001
RUN groupadd --system --gid "${SEEKER_UID}" seeker \
 && useradd --system --uid "${SEEKER_UID}" --gid seeker --home-dir /var/lib/seeker --create-home --shell /usr/sbin/nologin seeker
# /var/lib/seeker is the one writable place, for a SQLite job table
# (--db sqlite:///var/lib/seeker/seeker.db) when no PostgreSQL is used.
WORKDIR /var/lib/seeker
# Numeric, so that Kubernetes can verify runAsNonRoot from the image.
USER ${SEEKER_UID}:${SEEKER_UID}
# gRPC (workers, status, `seeker health`) and HTTP (the viewer, /metrics).
# For TLS, mount the certificate and key and add --tls-cert/--tls-key to
# the command (see deploy/README.md).
EXPOSE 50051 8080
ENTRYPOINT ["/usr/bin/tini", "--"]
# The default command listens on every interface, so it needs a token:
# `docker run -e SEEKER_TOKEN=...` (or a --token-file on a mounted secret, as
# docker-compose.yml does). Without one, `seeker start` refuses to serve a
# non-loopback address and says how to give one.
CMD ["seeker", "start", "--space", "/opt/seeker/examples/fmtv-space.toml", "--db", "sqlite:///var/lib/seeker/seeker.db", "--listen", "0.0.0.0:50051", "--http", "0.0.0.0:8080"]

# ---- The runtime from binaries built outside Docker. ----
# Its build context is a folder holding prebuilt/seeker, prebuilt/worker
# (Debian bookworm binaries: cargo build on bookworm) and examples/, as
# deploy/local-images.sh lays it out; the repository root is not one.
FROM runtime-base AS runtime-prebuilt
COPY prebuilt/seeker prebuilt/worker /usr/local/bin/
COPY examples/ /opt/seeker/examples/

# ---- The runtime, the default target: the binaries of the build stage. ----
FROM runtime-base AS runtime
COPY --from=build /out/seeker /out/worker /usr/local/bin/
COPY examples/ /opt/seeker/examples/
