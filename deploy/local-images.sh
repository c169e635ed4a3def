#!/usr/bin/env bash
# Builds the images docker-compose.yml runs, on a machine that can reach the
# Debian archive but no image registry, from binaries cargo already built:
#
#   seeker-local-base:HASH      a Debian bookworm root file system made with
#                               debootstrap (tini and ca-certificates
#                               included) and turned into an image with
#                               `docker import`
#   seeker-local:HASH           deploy/Dockerfile's `runtime-prebuilt` target
#                               on that base: BIN_DIR/seeker, BIN_DIR/worker
#                               and examples/
#   seeker-local-postgres:HASH  deploy/postgres-local/Dockerfile: Debian's
#                               postgresql package on the same base
#
# Usage (as root, with a Docker engine answering):
#
#     deploy/local-images.sh BIN_DIR [ENV_FILE]
#
# BIN_DIR holds `seeker` and `worker` (e.g. target/release). The image names
# are written as SEEKER_IMAGE=... and SEEKER_POSTGRES_IMAGE=... lines to
# ENV_FILE (or standard output), the variables deploy/compose-local.yml
# reads. Each tag is a hash of what its image is made from, so a step whose
# image already exists is skipped and a changed input makes a new image (the
# older images of the same name are then removed). The
# debootstrapped file system is also kept as a tarball in the cache folder,
# so a fresh Docker data root costs an import rather than a download.
#
# Environment: SEEKER_LOCAL_CACHE (default /var/cache/seeker-ci), the folder
# kept between runs; DEBIAN_MIRROR (default http://deb.debian.org/debian);
# DOCKER, the docker client (default docker), whose `build` must use BuildKit
# (Docker 23 and later do; Debian's docker.io 20.10 does with
# DOCKER_BUILDKIT=1, which this script sets).
set -euo pipefail
# debootstrap is in /usr/sbin, which a non-login root shell may not search.
PATH=$PATH:/usr/sbin:/sbin

if [ $# -lt 1 ] || [ $# -gt 2 ]; then
  echo "usage: $0 BIN_DIR [ENV_FILE]" >&2
  exit 2
fi
bin_dir=$1
env_file=${2:-}
repo=$(cd "$(dirname "$0")/.." && pwd)
cache=${SEEKER_LOCAL_CACHE:-/var/cache/seeker-ci}
mirror=${DEBIAN_MIRROR:-http://deb.debian.org/debian}
docker=${DOCKER:-docker}
export DOCKER_BUILDKIT=1

for bin in seeker worker; do
  if [ ! -x "$bin_dir/$bin" ]; then
    echo "$bin_dir/$bin is missing: build it first (cargo build -p seeker -p worker)" >&2
    exit 1
  fi
done
if ! "$docker" info >/dev/null 2>&1; then
  echo "no Docker engine answers $docker (DOCKER_HOST=${DOCKER_HOST:-unset})" >&2
  exit 1
fi

# The first 16 hex digits of the SHA-256 of standard input.
short_hash() { sha256sum | cut -c1-16; }

image_exists() { "$docker" image inspect "$1" >/dev/null 2>&1; }

step_started=0
step() {
  step_started=$SECONDS
  echo "local-images: $*" >&2
}
step_done() { echo "local-images: done in $((SECONDS - step_started)) s" >&2; }

# ---- The base: debootstrap, then docker import. ----
# The packages the runtime stage would otherwise install with apt-get, so
# that building on this base needs no network.
suite=bookworm
include=tini,ca-certificates
base_hash=$(printf 'debootstrap --variant=minbase --include=%s %s %s\n' \
  "$include" "$suite" "$mirror" | short_hash)
base_image=seeker-local-base:$base_hash
base_tar=$cache/base/$suite-$base_hash.tar
if image_exists "$base_image"; then
  echo "local-images: $base_image is there" >&2
else
  if [ ! -s "$base_tar" ]; then
    if ! command -v debootstrap >/dev/null; then
      echo "debootstrap is missing: apt-get install -y debootstrap" >&2
      exit 1
    fi
    step "debootstrap $suite from $mirror into $base_tar"
    mkdir -p "$cache/base"
    root=$(mktemp -d "$cache/base/root.XXXXXX")
    # The partial root is removed however this step ends.
    trap 'rm -rf "$root"' EXIT
    debootstrap --variant=minbase --include="$include" "$suite" "$root" "$mirror" \
      >"$cache/base/debootstrap.log" 2>&1 || {
      echo "debootstrap failed; its log is $cache/base/debootstrap.log" >&2
      exit 1
    }
    # Package lists and downloaded archives are of no use in an image, and
    # are fetched again by any build that installs more.
    rm -rf "$root"/var/lib/apt/lists/* "$root"/var/cache/apt/archives/*.deb
    tar -C "$root" --numeric-owner -cf "$base_tar.tmp" .
    mv "$base_tar.tmp" "$base_tar"
    rm -rf "$root"
    trap - EXIT
    step_done
  fi
  step "docker import $base_tar as $base_image"
  "$docker" import "$base_tar" "$base_image" >/dev/null
  step_done
fi

# ---- The Seeker image: the prebuilt binaries on that base. ----
# The build context holds only what the runtime-prebuilt stage copies.
# Symbols are stripped from the copies: a debug build's are most of its
# size, and a backtrace still names the functions.
context=$(mktemp -d)
trap 'rm -rf "$context"' EXIT
mkdir -p "$context/prebuilt"
for bin in seeker worker; do
  strip -o "$context/prebuilt/$bin" "$bin_dir/$bin"
done
cp -a "$repo/examples" "$context/examples"
seeker_hash=$( (
  echo "$base_image"
  sha256sum "$repo/deploy/Dockerfile" | cut -d' ' -f1
  cd "$context" && find . -type f -print0 | sort -z | xargs -0 sha256sum
) | short_hash)
seeker_image=seeker-local:$seeker_hash
if image_exists "$seeker_image"; then
  echo "local-images: $seeker_image is there" >&2
else
  step "building $seeker_image from $bin_dir"
  "$docker" build --quiet --network none -f "$repo/deploy/Dockerfile" \
    --target runtime-prebuilt --build-arg "RUNTIME_IMAGE=$base_image" \
    -t "$seeker_image" "$context" >/dev/null
  step_done
fi

# ---- PostgreSQL: Debian's package on the same base. ----
pg_dir=$repo/deploy/postgres-local
postgres_hash=$( (
  echo "$base_image"
  cd "$pg_dir" && find . -type f -print0 | sort -z | xargs -0 sha256sum
) | short_hash)
postgres_image=seeker-local-postgres:$postgres_hash
if image_exists "$postgres_image"; then
  echo "local-images: $postgres_image is there" >&2
else
  step "building $postgres_image (apt-get install postgresql)"
  # The host's network: the build fetches Debian packages, and an engine
  # started with --iptables=false gives its bridge no route out.
  "$docker" build --quiet --network host --build-arg "BASE_IMAGE=$base_image" \
    -t "$postgres_image" "$pg_dir" >/dev/null
  step_done
fi

# Each change of the binaries makes a new image; the older ones of each
# name are removed so the cache does not grow run after run. One still used
# by a container is kept (docker refuses to remove it).
prune_other_tags() {
  "$docker" images --format '{{.Repository}}:{{.Tag}}' "${1%%:*}" \
    | grep -vxF "$1" \
    | xargs -r "$docker" rmi >/dev/null 2>&1 || true
}
prune_other_tags "$seeker_image"
prune_other_tags "$postgres_image"
prune_other_tags "$base_image"

lines="SEEKER_IMAGE=$seeker_image
SEEKER_POSTGRES_IMAGE=$postgres_image"
if [ -n "$env_file" ]; then
  printf '%s\n' "$lines" >"$env_file"
else
  printf '%s\n' "$lines"
fi
