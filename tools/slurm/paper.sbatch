#!/usr/bin/env bash
# One unit of a `uwhunt paper` plan per array task, one CPU each: the array index is the unit's
# index in DIR/plan.json (`uwhunt paper run` reads it from SLURM_ARRAY_TASK_ID). A unit already
# complete exits at once; a task killed half-way leaves nothing under the unit's final name.
# tools/slurm/submit.sh submits it; by hand:
#
#   n=$(uwhunt paper plan --out DIR [the paper flags])
#   sbatch --array=0-$((n - 1)) tools/slurm/paper.sbatch DIR
#
# UWHUNT names the binary (default: uwhunt on PATH). Slurm options given to sbatch override
# the ones below (e.g. --time, --partition, --mem).
#SBATCH --job-name=uwhunt-paper
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
set -euo pipefail
dir="${1:?usage: sbatch --array=0-N tools/slurm/paper.sbatch DIR}"
if [ -z "${SLURM_ARRAY_TASK_ID:-}" ]; then
  echo "paper.sbatch: not an array task (submit with sbatch --array=...)" >&2
  exit 2
fi
exec "${UWHUNT:-uwhunt}" paper run --out "$dir"
