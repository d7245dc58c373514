#!/usr/bin/env bash
# One DQN training setting on a set of seeds (issue 11's tuning discipline: choose settings on
# tuning seeds such as 1000-1009, report on other seeds): for each seed, a 5000-episode training
# (`uwhunt train`, any --set keys) and a greedy evaluation of 200 episodes beside pursuit on the
# same seed (`uwhunt eval --vs pursuit`); then per seed the capture rate, collisions and capture
# time against pursuit's, and how many seeds meet issue 11's target (capture >= 0.9 with at most
# 5 % collisions). Two seeds run at a time (the machines have 2 cores). Finished seeds are kept:
# run it again to add seeds.
#
# Usage: tools/tune-dqn.sh OUT_DIR SEED... -- KEY=VALUE...
#   tools/tune-dqn.sh out/tune/paper 1000 1001 1002 --
#   tools/tune-dqn.sh out/tune/double 1000 1001 1002 -- dqn.double_dqn=true dqn.learning_starts=1000
# EPISODES=N changes the training length (5000 by default). UWHUNT_BIN=PATH runs that binary
# instead of building one (a queue of studies then runs one program even while the tree changes).
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -ge 2 ] || { sed -n 2,16p "$0"; exit 2; }
dir="$1"
shift
seeds=()
while [ $# -gt 0 ] && [ "$1" != "--" ]; do
  seeds+=("$1")
  shift
done
[ $# -gt 0 ] && shift
[ ${#seeds[@]} -gt 0 ] || { echo "tune-dqn.sh: give at least one seed" >&2; exit 2; }
sets=()
for s in "$@"; do sets+=(--set "$s"); done
episodes="${EPISODES:-5000}"
if [ -n "${UWHUNT_BIN:-}" ]; then
  bin="$UWHUNT_BIN"
else
  cargo build --quiet --locked --release --no-default-features --bin uwhunt
  bin="$PWD/target/release/uwhunt"
fi
mkdir -p "$dir"
run() {
  local s="$1"
  [ -f "$dir/eval$s.json" ] && return 0
  "$bin" train --seed "$s" --episodes "$episodes" --checkpoint-every 0 "${sets[@]}" \
    -o "$dir/m$s.uwm" > /dev/null
  "$bin" eval --seed "$s" --model "$dir/m$s.uwm" --episodes 200 --vs pursuit --json \
    "${sets[@]}" > "$dir/eval$s.json.tmp"
  mv "$dir/eval$s.json.tmp" "$dir/eval$s.json"
}
i=0
for s in "${seeds[@]}"; do
  run "$s" &
  i=$((i + 1))
  if [ $((i % 2)) = 0 ]; then wait; fi
done
wait
python3 - "$dir" "${seeds[@]}" <<'PY'
import json, sys
d, seeds = sys.argv[1], sys.argv[2:]
rows = [json.load(open(f"{d}/eval{s}.json")) for s in seeds]
f = lambda x: "-" if x is None else f"{x:.1f}"
for s, r in zip(seeds, rows):
    v = r["vs"]
    ratio = "-" if v["capture_time_ratio"] is None else f"{v['capture_time_ratio']:.2f}x"
    print(f"seed {s}: capture {r['capture_rate']:.3f}, collisions {r['collisions']}, escapes "
          f"{r['escapes']} of {r['episodes']}; capture time {f(r['mean_capture_slots'])} slots, "
          f"pursuit {f(v['mean_capture_slots'])} ({ratio})")
ok = sum(1 for r in rows if r["capture_rate"] >= 0.9 and r["collisions"] <= 0.05 * r["episodes"])
caps = [r["capture_rate"] for r in rows]
print(f"{d}: mean greedy capture {sum(caps) / len(caps):.3f} over {len(rows)} seeds; "
      f"{ok} meet capture >= 0.9 with collisions <= 5 %")
PY
