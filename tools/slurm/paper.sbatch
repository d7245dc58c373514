#!/usr/bin/env bash
# One unit of a `uwhunt paper` plan per array task, one CPU each: the array index is the unit's
# index in DIR/plan.json (`uwhunt paper run` reads it from SLURM_ARRAY_TASK_ID). A unit already
# complete exits at once; a task killed half-way leaves nothing under the unit's final name.
# tools/slurm/submit.sh submits it; by hand:
#
#   n=$(uwhunt paper plan --out DIR [the paper flags])
#   sbatch --array=0-$((n - 1)) tools/slurm/paper.sbatch DIR
#
# Time limits and preemption (issue 27): Slurm sends SIGTERM to this script 120 s before the
# time limit (--signal=B:TERM@120), and the script passes it on. A training unit then finishes
# the episode it is in, writes a checkpoint (units/.resume-NAME.DIGEST/) and exits 75; the
# script requeues the task, and its next attempt goes on from the checkpoint: the unit's files
# are the same bytes as an uninterrupted run's. A task requeued or preempted by Slurm itself
# (`scontrol requeue`, a preemption with PreemptMode=REQUEUE: SIGTERM to every process of the
# job) checkpoints the same way, and Slurm requeues it (--requeue).
#
# UWHUNT names the binary (default: uwhunt on PATH). Slurm options given to sbatch override
# the ones below (e.g. --time, --partition, --mem).
#SBATCH --job-name=uwhunt-paper
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --signal=B:TERM@120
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
# (status 128 + 15); waiting again gets uwhunt's own status.
traps=0
trap 'traps=$((traps + 1)); kill -TERM "$pid" 2>/dev/null || true' TERM
while :; do
  seen=$traps
  status=0
  wait "$pid" || status=$?
  [ "$traps" -ne "$seen" ] || break
done
if [ "$status" -eq 75 ]; then
  echo "paper.sbatch: stopped at a checkpoint; requeueing ${SLURM_JOB_ID}"
  # Slurm may already be requeueing it (scontrol requeue, preemption): then this is refused.
  scontrol requeue "${SLURM_JOB_ID}" 2>&1 || true
fi
exit "$status"
