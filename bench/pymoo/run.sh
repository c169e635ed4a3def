#!/usr/bin/env bash
# Runs pymoo's NSGA-II on an enumerated problem table (the same one the
# front-recovery benchmark searches) and writes every evaluation it spends,
# in order, for the benchmark to judge. Makes its own virtual environment
# under the workspace's target/ on first use and installs pymoo from PyPI.
#
#   bench/pymoo/run.sh TABLE.csv BUDGET POPULATION OUT.csv SEED...
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
venv="$root/target/pymoo-venv"
if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c 'import pymoo' 2>/dev/null; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet --disable-pip-version-check 'pymoo==0.6.*'
fi
exec "$venv/bin/python" "$here/nsga2.py" "$@"
