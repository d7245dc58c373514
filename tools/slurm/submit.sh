#!/usr/bin/env bash
# Runs a `uwhunt paper` grid on a Slurm cluster:
#   1. `uwhunt paper plan --out DIR [flags]` (when flags are given or DIR has no plan yet);
#   2. one job array over the units not complete (`uwhunt paper status --pending`), one CPU
#      per task (tools/slurm/paper.sbatch);
#   3. `uwhunt paper report --out DIR` as a job that starts when every task has succeeded
#      (--dependency=afterok).
# Run it again on the same DIR (no flags) to resubmit exactly the units that are missing or
# bad, say after a task was cancelled or a node failed; complete units are never run twice.
#
# Usage: tools/slurm/submit.sh DIR [paper flags...]
# Environment: UWHUNT (the binary, default uwhunt on PATH; give an absolute path or one valid
# on every node), SBATCH_ARGS (extra sbatch options for every job, e.g. "--partition=long
# --time=04:00:00").
# Prints the job ids: "units: job JOB (indices SPEC)" and "report: job JOB (plan DIGEST)"; keeps
# them in DIR/slurm/jobs.
set -euo pipefail
if [ $# -lt 1 ]; then
  echo "usage: $0 DIR [paper flags...]" >&2
  exit 2
fi
here="$(cd "$(dirname "$0")" && pwd)"
uwhunt="${UWHUNT:-uwhunt}"
if ! uwhunt="$(command -v "$uwhunt")"; then
  echo "submit.sh: no uwhunt binary (set UWHUNT)" >&2
  exit 2
fi
case "$uwhunt" in
  /*) ;;
  *) uwhunt="$PWD/$uwhunt" ;;
esac
mkdir -p "$1"
dir="$(cd "$1" && pwd)"
shift
read -r -a extra <<< "${SBATCH_ARGS:-}"
mkdir -p "$dir/slurm"
jobs="$dir/slurm/jobs"

# Earlier submissions to this DIR: refuse while any of their unit tasks is queued or running
# (resubmitting those would run a unit twice), and cancel their report jobs (a report job
# whose array lost a task would wait forever on a cluster without kill_invalid_depend).
if [ -f "$jobs" ]; then
  while read -r what id; do
    case "$what" in
      units)
        active="$(squeue -h -r -j "$id" -o %K 2>/dev/null | paste -sd, -)" || active=""
        if [ -n "$active" ]; then
          echo "submit.sh: tasks $active of job $id are still queued or running: wait for them, or scancel $id, then run this again" >&2
          exit 2
        fi
        ;;
      report)
        if [ -n "$(squeue -h -j "$id" -o %i 2>/dev/null)" ]; then
          scancel "$id"
          echo "report: cancelled the earlier report job $id"
        fi
        ;;
    esac
  done < "$jobs"
fi

if [ $# -gt 0 ] || [ ! -f "$dir/plan.json" ]; then
  "$uwhunt" paper plan --out "$dir" "$@" >/dev/null
fi
digest="$(sed -n 's/.*"plan_digest": "\([0-9a-f]*\)".*/\1/p' "$dir/plan.json")"
pending="$("$uwhunt" paper status --out "$dir" --pending)"
# Every job runs for this plan only: `paper run` and `paper report` refuse another.
export UWHUNT="$uwhunt" UWHUNT_PLAN_DIGEST="$digest"
: > "$jobs.new"
dependency=()
if [ -n "$pending" ]; then
  # The largest index must be below the cluster's MaxArraySize.
  max_array="$(scontrol show config 2>/dev/null | awk '$1 == "MaxArraySize" {print $3}')" || max_array=""
  last="${pending##*[,-]}"
  if [ -n "$max_array" ] && [ "$last" -ge "$max_array" ]; then
    echo "submit.sh: unit $last is beyond this cluster's MaxArraySize ($max_array)" >&2
    exit 2
  fi
  units="$(sbatch --parsable ${extra[@]+"${extra[@]}"} --array="$pending" \
    --output="$dir/slurm/unit-%A_%a.out" --export=ALL "$here/paper.sbatch" "$dir")"
  units="${units%%;*}"
  echo "units $units" >> "$jobs.new"
  dependency=(--dependency="afterok:$units")
  echo "units: job $units (indices $pending)"
else
  echo "units: every unit is complete"
fi
report="$(sbatch --parsable ${extra[@]+"${extra[@]}"} ${dependency[@]+"${dependency[@]}"} \
  --job-name=uwhunt-report --ntasks=1 --cpus-per-task=1 --export=ALL \
  --output="$dir/slurm/report-%j.out" \
  --wrap="$(printf '%q paper report --out %q' "$uwhunt" "$dir")")"
report="${report%%;*}"
echo "report $report" >> "$jobs.new"
mv "$jobs.new" "$jobs"
echo "report: job $report (plan $digest)"
