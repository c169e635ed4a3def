#!/usr/bin/env bash
# Writes a fresh random Seeker token to deploy/secrets/seeker-token (or the
# path given as $1) for docker compose's `seeker_token` secret, unless one
# is already there. A folder it makes is private to you; the file itself is
# world-readable so the image's non-root user (uid 10001) can read the bind
# mount that compose makes of it.
set -euo pipefail
token_file="${1:-$(dirname "$0")/secrets/seeker-token}"
if [[ -s "$token_file" ]]; then
  echo "keeping the existing token in $token_file"
  exit 0
fi
# A folder made here is private; an existing one is left as it is.
token_dir="$(dirname "$token_file")"
if [[ ! -d "$token_dir" ]]; then
  mkdir -p "$(dirname "$token_dir")"
  mkdir -m 700 "$token_dir"
fi
# 32 random bytes as 64 hex digits: no characters that need quoting.
od -An -tx1 -N32 /dev/urandom | tr -d ' \n' >"$token_file"
chmod 644 "$token_file"
echo "wrote a new token to $token_file"
