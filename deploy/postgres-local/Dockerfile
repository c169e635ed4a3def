# PostgreSQL from Debian's own postgresql package, for running
# docker-compose.yml where no image registry can be reached:
# deploy/local-images.sh builds it on its debootstrapped Debian base and
# deploy/compose-local.yml puts it in place of the official postgres image.
# It takes what the compose file gives the official image: POSTGRES_USER,
# POSTGRES_DB, POSTGRES_HOST_AUTH_METHOD=trust, the data folder
# /var/lib/postgresql/data (a volume) and `pg_isready` as its health check.
ARG BASE_IMAGE=debian:bookworm-slim
FROM ${BASE_IMAGE}
# Versions are not pinned: the suite's own updates are the security fixes.
# The package makes and starts a cluster of its own at install; the
# entrypoint makes the one in the volume instead, so that one is dropped.
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends postgresql \
 && rm -rf /var/lib/apt/lists/* \
 && pg_dropcluster --stop "$(ls /etc/postgresql)" main \
 && install -d -o postgres -g postgres -m 700 /var/lib/postgresql/data \
 && install -d -o postgres -g postgres -m 2775 /var/run/postgresql
COPY entrypoint.sh /usr/local/bin/postgres-entrypoint.sh
# The package's system user, whose uid the package chose: the server refuses
# to run as root, and the data volume is owned by it.
# hadolint ignore=DL3066
USER postgres
EXPOSE 5432
# PostgreSQL's fast shutdown: open transactions are rolled back, and the
# data is left consistent.
STOPSIGNAL SIGINT
ENTRYPOINT ["/usr/local/bin/postgres-entrypoint.sh"]
