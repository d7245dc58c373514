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
# Prints the job ids: "units: job JOB (indices SPEC)" and "report: job JOB".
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
mkdir -p "$1"
dir="$(cd "$1" && pwd)"
shift
read -r -a extra <<< "${SBATCH_ARGS:-}"
if [ $# -gt 0 ] || [ ! -f "$dir/plan.json" ]; then
  "$uwhunt" paper plan --out "$dir" "$@" >/dev/null
fi
pending="$("$uwhunt" paper status --out "$dir" --pending)"
mkdir -p "$dir/slurm"
dependency=()
if [ -n "$pending" ]; then
  # The largest index must be below the cluster's MaxArraySize.
  max_array="$(scontrol show config | awk '$1 == "MaxArraySize" {print $3}')"
  last="${pending##*[,-]}"
  if [ -n "$max_array" ] && [ "$last" -ge "$max_array" ]; then
    echo "submit.sh: unit $last is beyond this cluster's MaxArraySize ($max_array)" >&2
    exit 2
  fi
  units="$(sbatch --parsable "${extra[@]}" --array="$pending" \
    --output="$dir/slurm/unit-%a.out" --export=ALL,UWHUNT="$uwhunt" \
    "$here/paper.sbatch" "$dir")"
  units="${units%%;*}"
  dependency=(--dependency="afterok:$units")
  echo "units: job $units (indices $pending)"
else
  echo "units: every unit is complete"
fi
report="$(sbatch --parsable "${extra[@]}" "${dependency[@]}" --job-name=uwhunt-report \
  --ntasks=1 --cpus-per-task=1 --output="$dir/slurm/report.out" \
  --wrap="$(printf '%q paper report --out %q' "$uwhunt" "$dir")")"
echo "report: job ${report%%;*}"
