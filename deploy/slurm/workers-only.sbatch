#!/usr/bin/env bash
# Workers only, for a seeker that runs elsewhere (a login or service node,
# a Kubernetes Service, another allocation). Submit as many of these jobs as
# the queue allows; each joins the same run.
#
#     SEEKER_TOKEN_FILE=~/.seeker/token sbatch deploy/slurm/workers-only.sbatch http://HOST:PORT
#
# One worker per node by default; for one per N cores submit with
# --ntasks-per-node=K --cpus-per-task=N.
#
# Settings (environment variables):
#   SEEKER_URL         the seeker's gRPC address, if not the first argument
#   SEEKER_TOKEN_FILE  the token the seeker was started with (on a shared
#                      filesystem), or SEEKER_TOKEN holding the token itself
#   WORKER_BIN         the worker binary (default: worker on PATH)
#   SEEKER_TLS_CA      for an https:// seeker, the PEM CA that signed its
#                      certificate (on a shared filesystem)
#   SEEKER_TLS_CLIENT_CERT, SEEKER_TLS_CLIENT_KEY  for a seeker under mutual
#                      TLS, the PEM certificate and key the workers present
#   SEEKER_DRAIN_S     seconds the workers get to drain at the end
#
# Draining: 300 s before the time limit Slurm sends SIGTERM to this script
# (--signal=B:TERM@300; `scancel --batch --signal=TERM JOBID` does so at
# once), which passes it on to the workers; they finish and report the jobs
# they hold and exit. Any lease a worker could not finish expires at the
# seeker and is handed to another worker.
#
#SBATCH --job-name=seeker-workers
#SBATCH --nodes=2
#SBATCH --ntasks-per-node=1
#SBATCH --exclusive
#SBATCH --time=04:00:00
#SBATCH --signal=B:TERM@300
#SBATCH --output=seeker-workers-%j.out
set -euo pipefail

seeker_url="${1:-${SEEKER_URL:-}}"
if [[ -z "$seeker_url" ]]; then
  echo "error: give the seeker's address (http://HOST:PORT) as the first argument or in SEEKER_URL" >&2
  exit 2
fi
if [[ -z "${SLURM_JOB_ID:-}" ]]; then
  echo "error: run this script with sbatch, inside a Slurm allocation" >&2
  exit 2
fi
token_args=()
if [[ -n "${SEEKER_TOKEN_FILE:-}" ]]; then
  if [[ ! -r "$SEEKER_TOKEN_FILE" ]]; then
    echo "error: cannot read the token file ${SEEKER_TOKEN_FILE}" >&2
    exit 2
  fi
  token_args=(--token-file "$SEEKER_TOKEN_FILE")
elif [[ -z "${SEEKER_TOKEN:-}" ]]; then
  echo "error: set SEEKER_TOKEN_FILE (or SEEKER_TOKEN) to the seeker's token" >&2
  exit 2
fi
tls_args=()
if [[ -n "${SEEKER_TLS_CA:-}" ]]; then
  tls_args=(--tls-ca "$SEEKER_TLS_CA")
fi
if [[ -n "${SEEKER_TLS_CLIENT_CERT:-}${SEEKER_TLS_CLIENT_KEY:-}" ]]; then
  if [[ -z "${SEEKER_TLS_CA:-}" || -z "${SEEKER_TLS_CLIENT_CERT:-}" || -z "${SEEKER_TLS_CLIENT_KEY:-}" ]]; then
    echo "error: a client certificate needs SEEKER_TLS_CLIENT_CERT, SEEKER_TLS_CLIENT_KEY and SEEKER_TLS_CA" >&2
    exit 2
  fi
  tls_args+=(--tls-cert "$SEEKER_TLS_CLIENT_CERT" --tls-key "$SEEKER_TLS_CLIENT_KEY")
fi
worker_bin="${WORKER_BIN:-worker}"
drain_s="${SEEKER_DRAIN_S:-270}"
threads="${SLURM_CPUS_PER_TASK:-${SLURM_CPUS_ON_NODE:-1}}"

workers_pid=""
# The workers' srun makes this job's first step, number 0.
workers_step=0
# Every worker task gets SIGTERM through Slurm (scancel), not through srun:
# srun answers a SIGTERM of its own by killing its tasks with SIGKILL
# ("forcing job termination"), which would lose the jobs they hold. The
# workers drain and exit, and srun with them; a step Slurm does not know yet
# has no task to drain, so srun itself is stopped instead. The trap is set
# before the step starts, so a signal at any moment drains.
# shellcheck disable=SC2317 # reached through the trap, which shellcheck does not follow
drain() {
  trap - TERM INT
  echo "draining: stopping the workers"
  [[ -n "$workers_pid" ]] || exit 0
  if ! scancel --quiet --signal=TERM "${SLURM_JOB_ID}.${workers_step}" 2>/dev/null; then
    kill -TERM "$workers_pid" 2>/dev/null || true
  fi
  local waited_s=0
  while kill -0 "$workers_pid" 2>/dev/null && ((waited_s < drain_s)); do
    sleep 1
    waited_s=$((waited_s + 1))
  done
  if kill -0 "$workers_pid" 2>/dev/null; then
    echo "the workers did not stop within ${drain_s} s; killing them" >&2
    kill -KILL "$workers_pid" 2>/dev/null || true
  fi
  wait "$workers_pid" 2>/dev/null || true
  exit 0
}
trap drain TERM INT

echo "workers: ${SLURM_NTASKS} tasks of ${threads} threads on ${SLURM_JOB_NUM_NODES} nodes, seeker ${seeker_url}"
# srun is given the CPUs per task explicitly, because Slurm 22.05 and later
# no longer pass sbatch's --cpus-per-task on to srun.
srun --ntasks="$SLURM_NTASKS" --cpus-per-task="$threads" --kill-on-bad-exit=0 \
  "$worker_bin" --seeker "$seeker_url" --threads "$threads" ${token_args[@]+"${token_args[@]}"} \
  ${tls_args[@]+"${tls_args[@]}"} &
workers_pid=$!

status=0
wait "$workers_pid" || status=$?
exit "$status"
