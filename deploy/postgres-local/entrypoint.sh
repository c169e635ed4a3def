#!/bin/sh
# The entrypoint of deploy/postgres-local/Dockerfile: on the first start
# makes the cluster in the data folder (owner POSTGRES_USER, database
# POSTGRES_DB, trust authentication), then runs the server in the
# foreground on every address, as the official image does.
set -eu
# The one server version the package installed (the last, should there be
# more).
for bin in /usr/lib/postgresql/*/bin; do :; done
data=${PGDATA:-/var/lib/postgresql/data}
user=${POSTGRES_USER:-postgres}
db=${POSTGRES_DB:-$user}
sockets=/var/run/postgresql
if [ ! -s "$data/PG_VERSION" ]; then
  # This image exists to run the compose file's trial cluster, whose
  # database has no route out and no host port; it makes no passwords.
  if [ "${POSTGRES_HOST_AUTH_METHOD:-}" != trust ]; then
    echo "postgres-entrypoint: only POSTGRES_HOST_AUTH_METHOD=trust is served by this image" >&2
    exit 1
  fi
  "$bin/initdb" -D "$data" -U "$user" --auth=trust -E UTF8 >/dev/null
  echo "host all all all trust" >>"$data/pg_hba.conf"
  if [ "$db" != postgres ]; then
    # Started on its socket only, so nothing connects before the database
    # is there.
    "$bin/pg_ctl" -D "$data" -w -s \
      -o "-c listen_addresses='' -c unix_socket_directories=$sockets" start
    "$bin/createdb" -h "$sockets" -U "$user" "$db"
    "$bin/pg_ctl" -D "$data" -w -s -m fast stop
  fi
  echo "postgres-entrypoint: made the cluster in $data (user $user, database $db)" >&2
fi
exec "$bin/postgres" -D "$data" -c listen_addresses='*' -c "unix_socket_directories=$sockets"
