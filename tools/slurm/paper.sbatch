#!/usr/bin/env bash
# One unit of a `uwhunt paper` plan per array task, one CPU each: the array index is the unit's
# index in DIR/plan.json (`uwhunt paper run` reads it from SLURM_ARRAY_TASK_ID). A unit already
# complete exits at once; a task killed half-way leaves nothing under the unit's final name.
# tools/slurm/submit.sh submits it; by hand:
#
#   n=$(uwhunt paper plan --out DIR [the paper flags])
#   sbatch --array=0-$((n - 1)) tools/slurm/paper.sbatch DIR
#
# Time limits, cancellation and preemption (issue 27): Slurm sends SIGUSR1 to this script
# 120 s before the time limit (--signal=B:USR1@120); the script passes it on as SIGTERM. A
# training unit then finishes the episode it is in, writes a checkpoint
# (units/.resume-NAME.DIGEST/) and exits 75, and the script requeues the task: its next attempt
# goes on from the checkpoint, and the unit's files are the same bytes as an uninterrupted run's.
# A task that Slurm itself stops (scancel, `scontrol requeue`, a preemption: SIGTERM to every
# process of the job) checkpoints the same way but is not requeued by the script: Slurm requeues
# it when that was asked for (--requeue lets it), and a cancelled unit's checkpoint waits for
# its resubmission (tools/slurm/submit.sh DIR), which goes on from it.
#
# UWHUNT names the binary (default: uwhunt on PATH). Slurm options given to sbatch override
# the ones below (e.g. --time, --partition, --mem).
#SBATCH --job-name=uwhunt-paper
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --signal=B:USR1@120
#SBATCH --requeue
#SBATCH --open-mode=append
set -euo pipefail
dir="${1:?usage: sbatch --array=0-N tools/slurm/paper.sbatch DIR}"
if [ -z "${SLURM_ARRAY_TASK_ID:-}" ]; then
  echo "paper.sbatch: not an array task (submit with sbatch --array=...)" >&2
  exit 2
fi
echo "paper.sbatch: task ${SLURM_ARRAY_JOB_ID:-?}_${SLURM_ARRAY_TASK_ID} attempt $((${SLURM_RESTART_COUNT:-0} + 1)) on $(hostname)"
"${UWHUNT:-uwhunt}" paper run --out "$dir" &
pid=$!
# Passed on, not acted on: uwhunt stops at its next episode's end. A trap interrupts `wait`
# (status 128 + the signal); waiting again gets uwhunt's own status.
traps=0
limit=0
trap 'traps=$((traps + 1)); limit=1; kill -TERM "$pid" 2>/dev/null || true' USR1
trap 'traps=$((traps + 1)); kill -TERM "$pid" 2>/dev/null || true' TERM
while :; do
  seen=$traps
  status=0
  wait "$pid" || status=$?
  [ "$traps" -ne "$seen" ] || break
done
if [ "$status" -eq 75 ] && [ "$limit" -eq 1 ]; then
  echo "paper.sbatch: stopped at a checkpoint before the time limit; requeueing ${SLURM_JOB_ID}"
  scontrol requeue "${SLURM_JOB_ID}"
elif [ "$status" -eq 75 ]; then
  echo "paper.sbatch: stopped at a checkpoint (Slurm stopped the task)"
fi
exit "$status"
