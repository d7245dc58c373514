#!/usr/bin/env bash
# CI's test of the cluster path (issue 12), on a single-node Slurm started here
# (tools/slurm/local-cluster.sh; run as root):
#   1. a small grid submitted with tools/slurm/submit.sh gives the same report.json (and
#      report.md and figures) as the one-process `uwhunt paper` of the same flags;
#   2. one array task cancelled while it runs (scancel) leaves nothing under its unit's final
#      name, `paper report` names that unit (exit 2), submit.sh resubmits exactly that index,
#      and the report is then the same bytes again;
#   3. (issue 24) a sweep planned by `uwhunt sweep plan` runs through submit.sh unchanged and
#      its report is the same bytes as the one-process `uwhunt sweep`;
#   4. (issue 27) a training task requeued while it trains (`scontrol requeue`: SIGTERM, then
#      back to the queue) stops at a checkpoint, its next attempt goes on from it, and the report
#      is the same bytes as the one-process paper's;
#   5. (issue 27) paper.sbatch's time-limit path without waiting for a limit: SIGUSR1 (what
#      --signal=B:USR1@120 sends) stops the unit at a checkpoint and the script requeues its
#      task (a stub scontrol records the call); run again, the unit goes on to the same bytes.
# Every wait is a bounded poll.
#
# Usage: tools/slurm/test-cluster.sh path/to/uwhunt
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
bin="$(cd "$(dirname "$1")" && pwd)/$(basename "$1")"
work="$(mktemp -d /tmp/uwhunt-slurm.XXXXXX)"
cleanup() {
  scancel --user=root >/dev/null 2>&1 || true
  "$here/local-cluster.sh" stop || true
  rm -rf "$work"
}
trap cleanup EXIT
# Long enough (a few seconds per training unit) that a task can be caught running.
flags=(--episodes 300 --levels 0,10 --seeds 2 --eval-episodes 20)

"$here/local-cluster.sh" start

start=$SECONDS
"$bin" paper "${flags[@]}" --jobs 2 --out "$work/one" >/dev/null 2>"$work/one.err"
echo "test-cluster: one-process paper in $((SECONDS - start)) s"

# Waits (at most $2 s) until job $1 has left the queue.
wait_gone() {
  local deadline=$((SECONDS + $2))
  while [ -n "$(squeue -h -j "$1" -o %i 2>/dev/null)" ]; do
    if [ "$SECONDS" -ge "$deadline" ]; then
      echo "test-cluster: job $1 still queued after $2 s" >&2
      squeue >&2
      exit 1
    fi
    sleep 0.5
  done
}
# The state of job $1 (the controller keeps finished jobs for MinJobAge, 300 s by default).
job_state() {
  scontrol show job "$1" -o 2>/dev/null | sed -n 's/.*JobState=\([A-Z_]*\).*/\1/p'
}

# Prints "K NAME TMP" of the first running task of job $2 caught training: its unit's partial
# directory in grid $1 holds the training recording's temporary file TMP (bounded: 120 s).
training_task() {
  local deadline=$((SECONDS + 120)) k name tmp
  while [ "$SECONDS" -lt "$deadline" ]; do
    for k in $(squeue -h -r -j "$2" -t RUNNING -o %K 2>/dev/null); do
      name="$(python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))["units"][int(sys.argv[2])]["name"])' \
        "$1/plan.json" "$k")"
      tmp="$(find "$1/units" -mindepth 2 -maxdepth 2 -path "*/.partial-$name.*/.$name.train.mcap.*.tmp" -print -quit)"
      if [ -n "$tmp" ] && [ ! -e "$1/units/$name" ]; then
        echo "$k $name $(basename "$tmp")"
        return
      fi
    done
    sleep 0.02
  done
  echo "test-cluster: no task of job $2 was caught training" >&2
  exit 1
}

start=$SECONDS
out="$(UWHUNT="$bin" "$here/submit.sh" "$work/grid" "${flags[@]}")"
echo "$out"
units_job="$(sed -n 's/^units: job \([0-9]*\).*/\1/p' <<< "$out")"
report_job="$(sed -n 's/^report: job \([0-9]*\).*/\1/p' <<< "$out")"
[ -n "$units_job" ] && [ -n "$report_job" ]

# Cancel the first training task caught half-written.
read -r victim name half <<< "$(training_task "$work/grid" "$units_job")"
[ -n "$victim" ] || exit 1
scancel "${units_job}_${victim}"
echo "test-cluster: cancelled task ${units_job}_${victim} (unit $victim, $name) while it ran, with $(basename "$half") half-written"
wait_gone "$units_job" 600
# The report job's afterok can no longer be met (kill_invalid_depend cancels it).
scancel "$report_job" >/dev/null 2>&1 || true
wait_gone "$report_job" 60
if [ -e "$work/grid/report.json" ]; then
  echo "test-cluster: a report was written although a unit was cancelled" >&2
  exit 1
fi
if [ -e "$work/grid/units/$name" ]; then
  echo "test-cluster: the cancelled unit left $work/grid/units/$name" >&2
  exit 1
fi
# scancel sends SIGTERM: the task stops cleanly (its partial directory removed); the SIGKILL
# after KillWait would leave one, which its next attempt removes.
left="$(find "$work/grid/units" -maxdepth 1 -name ".partial-$name.*" | wc -l)"
if [ "$left" -gt 1 ]; then
  echo "test-cluster: the cancelled task left $left partial directories" >&2
  exit 1
fi
echo "test-cluster: nothing under units/$name ($left partial directories left)"

set +e
"$bin" paper report --out "$work/grid" >/dev/null 2>"$work/report.err"
code=$?
set -e
cat "$work/report.err"
if [ "$code" -ne 2 ] || ! grep -q "^unit $victim ($name): missing" "$work/report.err"; then
  echo "test-cluster: paper report gave exit $code and did not name unit $victim as missing" >&2
  exit 1
fi
if [ "$(grep -c '^unit ' "$work/report.err")" -ne 1 ]; then
  echo "test-cluster: paper report named other units than $victim" >&2
  exit 1
fi
echo "test-cluster: paper report names the cancelled unit $victim and exits 2"

out="$(UWHUNT="$bin" "$here/submit.sh" "$work/grid")"
echo "$out"
grep -qx "units: job [0-9]* (indices $victim)" <<< "$out" || {
  echo "test-cluster: the resubmission is not exactly index $victim" >&2
  exit 1
}
report_job="$(sed -n 's/^report: job \([0-9]*\).*/\1/p' <<< "$out")"
wait_gone "$report_job" 600
state="$(job_state "$report_job")"
if [ "$state" != COMPLETED ]; then
  echo "test-cluster: the report job ended $state" >&2
  cat "$work/grid/slurm/report-$report_job.out" >&2 || true
  exit 1
fi
echo "test-cluster: cluster path (with one resubmission) in $((SECONDS - start)) s"
for f in report.json report.md fig3-reward-none.svg fig3-kappa-acoustic.svg; do
  cmp "$work/one/$f" "$work/grid/$f"
done
echo "test-cluster: report.json, report.md and the figures from the Slurm array equal the one-process paper's"
if [ -n "$(find "$work/grid/units" -maxdepth 1 -name '.partial-*' -print -quit)" ]; then
  echo "test-cluster: partial directories are left after the resubmission" >&2
  exit 1
fi
echo "test-cluster: no partial directory is left after the resubmission"

# A sweep (issue 24): planned by `uwhunt sweep plan`, its units run by submit.sh as a paper
# grid's are, and its report the same bytes as the one-process sweep's.
exp="$here/../../experiments/delay-dose.toml"
sflags=(--seeds 2000..=2001 --episodes 30 --eval-episodes 10)
start=$SECONDS
"$bin" sweep "$exp" "${sflags[@]}" --jobs 2 --out "$work/sweep-one" >/dev/null 2>"$work/sweep-one.err"
"$bin" sweep plan "$exp" "${sflags[@]}" --out "$work/sweep" >/dev/null 2>"$work/sweep-plan.err"
out="$(UWHUNT="$bin" "$here/submit.sh" "$work/sweep")"
echo "$out"
report_job="$(sed -n 's/^report: job \([0-9]*\).*/\1/p' <<< "$out")"
wait_gone "$report_job" 600
state="$(job_state "$report_job")"
if [ "$state" != COMPLETED ]; then
  echo "test-cluster: the sweep's report job ended $state" >&2
  cat "$work/sweep/slurm/report-$report_job.out" >&2 || true
  exit 1
fi
for f in report.json report.md dose-delay_slots-capture_rate.svg dose-delay_slots-collision_rate.svg; do
  cmp "$work/sweep-one/$f" "$work/sweep/$f"
done
echo "test-cluster: a sweep through submit.sh in $((SECONDS - start)) s (with its one-process run): report.json, report.md and the dose-response figures equal the one-process sweep's"

# 4. (issue 27) Requeued mid-training: the same grid again, one training task requeued while
# its training recording is being written.
start=$SECONDS
out="$(UWHUNT="$bin" "$here/submit.sh" "$work/requeue" "${flags[@]}")"
echo "$out"
units_job="$(sed -n 's/^units: job \([0-9]*\).*/\1/p' <<< "$out")"
report_job="$(sed -n 's/^report: job \([0-9]*\).*/\1/p' <<< "$out")"
read -r victim name half <<< "$(training_task "$work/requeue" "$units_job")"
[ -n "$victim" ] || exit 1
scontrol requeue "${units_job}_${victim}"
log="$work/requeue/slurm/unit-${units_job}_${victim}.out"
deadline=$((SECONDS + 60))
until grep -q "stopped at a checkpoint (Slurm stopped the task)" "$log" 2>/dev/null; do
  if [ "$SECONDS" -ge "$deadline" ]; then
    echo "test-cluster: the requeued task did not stop at a checkpoint" >&2
    cat "$log" >&2 || true
    exit 1
  fi
  sleep 0.2
done
# Slurm holds a requeued job back for about two minutes (its BeginTime); release it now.
scontrol update JobId="${units_job}_${victim}" StartTime=now
echo "test-cluster: requeued task ${units_job}_${victim} ($name) while it trained; it stopped at a checkpoint"
wait_gone "$units_job" 600
wait_gone "$report_job" 600
state="$(job_state "$report_job")"
if [ "$state" != COMPLETED ]; then
  echo "test-cluster: the report job after the requeue ended $state" >&2
  cat "$log" "$work/requeue/slurm/report-$report_job.out" >&2 || true
  exit 1
fi
if ! grep -q "going on from .*/units/.resume-$name\..*\.ckpt" "$log"; then
  echo "test-cluster: the requeued task's second attempt did not go on from its checkpoint" >&2
  cat "$log" >&2
  exit 1
fi
grep "attempt\|stopped\|going on" "$log"
for f in report.json report.md fig3-reward-none.svg fig3-kappa-acoustic.svg; do
  cmp "$work/one/$f" "$work/requeue/$f"
done
cmp -s <(cd "$work/one/units/$name" && cat ./*.uwm ./*.train.mcap result.msgpack) \
  <(cd "$work/requeue/units/$name" && cat ./*.uwm ./*.train.mcap result.msgpack) || {
  echo "test-cluster: the requeued unit's files differ from the one-process run's" >&2
  exit 1
}
echo "test-cluster: requeued mid-training, went on from its checkpoint, in $((SECONDS - start)) s: the unit's model, recording and result and the report equal the one-process paper's"

# 5. (issue 27) The time-limit path of paper.sbatch, run by hand with a stub scontrol.
stub="$work/stub"
mkdir -p "$stub"
printf '#!/bin/sh\necho "$@" >> "%s/scontrol.calls"\n' "$stub" > "$stub/scontrol"
chmod +x "$stub/scontrol"
"$bin" paper plan --out "$work/limit" "${flags[@]}" >/dev/null 2>&1
name="$(python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))["units"][0]["name"])' "$work/limit/plan.json")"
PATH="$stub:$PATH" SLURM_ARRAY_TASK_ID=0 SLURM_JOB_ID=4242 UWHUNT="$bin" \
  bash "$here/paper.sbatch" "$work/limit" > "$work/limit.out" 2>&1 &
task=$!
deadline=$((SECONDS + 60))
until [ -n "$(find "$work/limit/units" -mindepth 2 -maxdepth 2 -path "*/.partial-$name.*/.$name.train.mcap.*.tmp" -print -quit 2>/dev/null)" ]; do
  if [ "$SECONDS" -ge "$deadline" ]; then
    echo "test-cluster: unit 0 of the time-limit grid was not seen training" >&2
    exit 1
  fi
  sleep 0.02
done
kill -USR1 "$task"
status=0
wait "$task" || status=$?
cat "$work/limit.out"
if [ "$status" -ne 75 ] || [ "$(cat "$stub/scontrol.calls" 2>/dev/null)" != "requeue 4242" ]; then
  echo "test-cluster: SIGUSR1 gave exit $status and scontrol calls '$(cat "$stub/scontrol.calls" 2>/dev/null)', not 75 and 'requeue 4242'" >&2
  exit 1
fi
"$bin" paper run --out "$work/limit" --index 0 2>&1 | grep "going on from"
cmp -s <(cd "$work/one/units/$name" && cat ./*.uwm ./*.train.mcap result.msgpack) \
  <(cd "$work/limit/units/$name" && cat ./*.uwm ./*.train.mcap result.msgpack) || {
  echo "test-cluster: the unit stopped at the time limit differs from the one-process run's" >&2
  exit 1
}
echo "test-cluster: SIGUSR1 (the time-limit warning) stopped unit 0 at a checkpoint, paper.sbatch requeued its task, and the unit went on to the one-process run's bytes"
