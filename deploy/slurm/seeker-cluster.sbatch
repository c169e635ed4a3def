#!/usr/bin/env bash
# A whole Seeker run inside one Slurm allocation: the seeker (coordinator)
# on the allocation's first node, and workers on every node with srun.
#
#     sbatch deploy/slurm/seeker-cluster.sbatch SPACE.toml
#
# One worker per node by default, using all of the node's CPUs. For one
# worker per N cores instead, ask for that shape at submission:
#
#     sbatch --ntasks-per-node=4 --cpus-per-task=8 deploy/slurm/seeker-cluster.sbatch SPACE.toml
#
# Settings (environment variables, all optional):
#   SEEKER_SPACE       the design space, if not given as the first argument
#   SEEKER_DB          --db URL (sqlite://PATH or postgres://USER@HOST:PORT/DB);
#                      unset, the seeker keeps a SQLite file beside the space
#   SEEKER_TOKEN_FILE  a token file on a shared filesystem; unset, a random
#                      token is made for this job alone and passed to its
#                      tasks in the environment (SEEKER_TOKEN)
#   SEEKER_PORT        gRPC port on the first node (default derived from the
#                      job id so two jobs sharing a node do not collide)
#   SEEKER_HTTP_PORT   viewer and /metrics port, on the first node's loopback
#   SEEKER_BIN, WORKER_BIN  the binaries (default: seeker and worker on PATH)
#   SEEKER_TLS_CERT, SEEKER_TLS_KEY, SEEKER_TLS_CA  serve TLS: the seeker's
#                      PEM certificate (naming the first node's host name)
#                      and key, and the CA that signed it, which the workers
#                      and the health check trust; all three or none
#   SEEKER_TLS_CLIENT_CA, SEEKER_TLS_CLIENT_CERT, SEEKER_TLS_CLIENT_KEY
#                      mutual TLS on top: the CA the seeker requires client
#                      certificates to be signed by, and the certificate and
#                      key the workers and the health check present
#   SEEKER_START_S     seconds the seeker may take to answer its health
#                      check before the job gives up (default 120)
#   SEEKER_DRAIN_S     seconds the workers get to drain when the time limit
#                      nears; keep it at most the --signal lead time below
#
# Draining: --signal=B:TERM@300 makes Slurm send SIGTERM to this script 300 s
# before the time limit (`scancel --batch --signal=TERM JOBID` does so at
# once; a plain `scancel JOBID` signals every step at the same moment, the
# seeker's too, so it does not drain). The script then sends SIGTERM to the
# workers, which finish and report the jobs they hold, waits for them, and
# only then stops the seeker, so no result is lost. A run that is not
# finished resumes from its job table when submitted again with the same
# SEEKER_DB (or space, for the default SQLite file).
#
#SBATCH --job-name=seeker
#SBATCH --nodes=2
#SBATCH --ntasks-per-node=1
#SBATCH --exclusive
#SBATCH --time=04:00:00
#SBATCH --signal=B:TERM@300
#SBATCH --output=seeker-%j.out
set -euo pipefail

space="${1:-${SEEKER_SPACE:-}}"
if [[ -z "$space" ]]; then
  echo "error: give the design space as the first argument or in SEEKER_SPACE" >&2
  exit 2
fi
if [[ -z "${SLURM_JOB_ID:-}" ]]; then
  echo "error: run this script with sbatch, inside a Slurm allocation" >&2
  exit 2
fi
seeker_bin="${SEEKER_BIN:-seeker}"
worker_bin="${WORKER_BIN:-worker}"
drain_s="${SEEKER_DRAIN_S:-270}"
port="${SEEKER_PORT:-$((20000 + (SLURM_JOB_ID % 10000) * 2))}"
http_port="${SEEKER_HTTP_PORT:-$((port + 1))}"

# The first node of the allocation hosts the seeker. (Not `| head -n 1`:
# under pipefail, scontrol killed by SIGPIPE on a long node list would end
# the script.)
nodes="$(scontrol show hostnames "$SLURM_JOB_NODELIST")"
head_node="${nodes%%$'\n'*}"
scheme=http
seeker_tls_args=()
client_tls_args=()
if [[ -n "${SEEKER_TLS_CERT:-}${SEEKER_TLS_KEY:-}${SEEKER_TLS_CA:-}" ]]; then
  if [[ -z "${SEEKER_TLS_CERT:-}" || -z "${SEEKER_TLS_KEY:-}" || -z "${SEEKER_TLS_CA:-}" ]]; then
    echo "error: TLS needs all of SEEKER_TLS_CERT, SEEKER_TLS_KEY and SEEKER_TLS_CA" >&2
    exit 2
  fi
  scheme=https
  seeker_tls_args=(--tls-cert "$SEEKER_TLS_CERT" --tls-key "$SEEKER_TLS_KEY")
  client_tls_args=(--tls-ca "$SEEKER_TLS_CA")
fi
if [[ -n "${SEEKER_TLS_CLIENT_CA:-}${SEEKER_TLS_CLIENT_CERT:-}${SEEKER_TLS_CLIENT_KEY:-}" ]]; then
  if [[ "$scheme" != https || -z "${SEEKER_TLS_CLIENT_CA:-}" || -z "${SEEKER_TLS_CLIENT_CERT:-}" || -z "${SEEKER_TLS_CLIENT_KEY:-}" ]]; then
    echo "error: mutual TLS needs SEEKER_TLS_CLIENT_CA, SEEKER_TLS_CLIENT_CERT and SEEKER_TLS_CLIENT_KEY beside the SEEKER_TLS_ settings" >&2
    exit 2
  fi
  seeker_tls_args+=(--tls-client-ca "$SEEKER_TLS_CLIENT_CA")
  client_tls_args+=(--tls-cert "$SEEKER_TLS_CLIENT_CERT" --tls-key "$SEEKER_TLS_CLIENT_KEY")
fi
seeker_url="${scheme}://${head_node}:${port}"
start_s="${SEEKER_START_S:-120}"

# The token: a shared file if one was named, else a fresh one for this job.
# srun passes the environment on to every task, and only this user (and
# root) can read a process's environment.
token_args=()
if [[ -n "${SEEKER_TOKEN_FILE:-}" ]]; then
  token_args=(--token-file "$SEEKER_TOKEN_FILE")
elif [[ -z "${SEEKER_TOKEN:-}" ]]; then
  SEEKER_TOKEN="$(od -An -tx1 -N32 /dev/urandom | tr -d ' \n')"
  export SEEKER_TOKEN
fi
db_args=()
if [[ -n "${SEEKER_DB:-}" ]]; then
  db_args=(--db "$SEEKER_DB")
fi

# Threads per worker: the CPUs each task was given, or the whole node.
threads="${SLURM_CPUS_PER_TASK:-${SLURM_CPUS_ON_NODE:-1}}"

echo "seeker: ${seeker_url} (viewer: ssh -L ${http_port}:127.0.0.1:${http_port} ${head_node})"
echo "workers: ${SLURM_NTASKS} tasks of ${threads} threads on ${SLURM_JOB_NUM_NODES} nodes"

seeker_pid=""
workers_pid=""
# Slurm numbers a job's steps from 0 in the order they are made: the
# seeker's srun makes step 0 (and answers its health check) before the
# workers' srun is started, which makes step 1.
seeker_step=0
workers_step=1
# Stops one srun step ($1 the pid of its srun, $2 its step number) and waits
# for it at most $3 seconds, then kills it. The step's tasks get SIGTERM
# through Slurm (scancel), not through srun: srun answers a SIGTERM of its
# own by killing its tasks with SIGKILL ("forcing job termination"), which
# would lose the jobs a draining worker holds. srun then ends when its tasks
# have. A step Slurm does not know yet has no task to drain, so srun itself
# is stopped instead. An empty pid is a step that never started.
stop_step() {
  local pid="$1" step="$2" limit_s="$3" waited_s=0
  [[ -n "$pid" ]] || return 0
  kill -0 "$pid" 2>/dev/null || return 0
  if ! scancel --quiet --signal=TERM "${SLURM_JOB_ID}.${step}" 2>/dev/null; then
    kill -TERM "$pid" 2>/dev/null || return 0
  fi
  while kill -0 "$pid" 2>/dev/null && ((waited_s < limit_s)); do
    sleep 1
    waited_s=$((waited_s + 1))
  done
  if kill -0 "$pid" 2>/dev/null; then
    echo "step ${pid} did not stop within ${limit_s} s; killing it" >&2
    kill -KILL "$pid" 2>/dev/null || true
  fi
  wait "$pid" 2>/dev/null || true
}

# The time limit nears (or the job was cancelled): workers first, then the
# seeker, so every result a worker finishes is received and recorded. The
# trap is set before any step starts, so a signal at any moment drains.
# shellcheck disable=SC2317 # reached through the trap, which shellcheck does not follow
drain() {
  trap - TERM INT
  echo "draining: stopping the workers, then the seeker"
  stop_step "$workers_pid" "$workers_step" "$drain_s"
  stop_step "$seeker_pid" "$seeker_step" 20
  exit 0
}
trap drain TERM INT

# The seeker shares the first node's CPUs with that node's worker
# (--overlap); it only coordinates. The viewer stays on the node's loopback.
srun --overlap --nodes=1 --ntasks=1 --cpus-per-task=1 --nodelist="$head_node" \
  "$seeker_bin" start --space "$space" ${db_args[@]+"${db_args[@]}"} \
  --listen "0.0.0.0:${port}" --http "127.0.0.1:${http_port}" \
  --local-workers 0 ${token_args[@]+"${token_args[@]}"} \
  ${seeker_tls_args[@]+"${seeker_tls_args[@]}"} &
seeker_pid=$!

# The workers start once the seeker answers its health check, the same
# `seeker health` that compose and Kubernetes run: a seeker that cannot
# start (a bad space, a database it cannot reach) then ends the job at once
# instead of leaving every node's worker retrying against nobody.
waited_s=0
until "$seeker_bin" health --addr "${seeker_url}" --timeout 2 \
  ${client_tls_args[@]+"${client_tls_args[@]}"} >/dev/null; do
  if ! kill -0 "$seeker_pid" 2>/dev/null; then
    status=0
    wait "$seeker_pid" || status=$?
    echo "error: the seeker ended (status ${status}) before it served" >&2
    exit $((status == 0 ? 1 : status))
  fi
  if ((waited_s >= start_s)); then
    echo "error: the seeker did not answer its health check within ${start_s} s" >&2
    stop_step "$seeker_pid" "$seeker_step" 20
    exit 1
  fi
  sleep 1
  waited_s=$((waited_s + 1))
done

# srun is given the CPUs per task explicitly, because Slurm 22.05 and later
# no longer pass sbatch's --cpus-per-task on to srun.
srun --ntasks="$SLURM_NTASKS" --cpus-per-task="$threads" --kill-on-bad-exit=0 \
  "$worker_bin" --seeker "$seeker_url" --threads "$threads" ${token_args[@]+"${token_args[@]}"} \
  ${client_tls_args[@]+"${client_tls_args[@]}"} &
workers_pid=$!

# Wait for either step to end by itself. A finished seeker (the run is
# done) releases the workers; workers that all ended leave the seeker
# nothing to do, so it is stopped as well.
status=0
wait -n || status=$?
if ! kill -0 "$seeker_pid" 2>/dev/null; then
  echo "the seeker ended (status ${status}); stopping the workers"
  stop_step "$workers_pid" "$workers_step" "$drain_s"
else
  echo "the workers ended (status ${status}); stopping the seeker" >&2
  stop_step "$seeker_pid" "$seeker_step" 20
fi
exit "$status"
