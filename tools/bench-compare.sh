#!/usr/bin/env bash
# Compares two uwhunt builds side by side on this machine: RUNS alternating runs of
# `uwhunt bench --repeat REPEAT --json` each (old, new, old, new, ...), so slow spells of a
# shared machine hit both; prints the median of each figure per build and the change.
#
#   tools/bench-compare.sh OLD_BINARY NEW_BINARY [RUNS=7] [REPEAT=5]
#
# The JSON of every run is kept in $OUT (default: a new temporary directory).
set -euo pipefail
old=${1:?usage: bench-compare.sh OLD_BINARY NEW_BINARY [RUNS] [REPEAT]}
new=${2:?usage: bench-compare.sh OLD_BINARY NEW_BINARY [RUNS] [REPEAT]}
runs=${3:-7}
repeat=${4:-5}
out=${OUT:-$(mktemp -d)}
mkdir -p "$out"
for k in $(seq 1 "$runs"); do
  for side in old new; do
    bin=$old; [ "$side" = new ] && bin=$new
    "$bin" bench --repeat "$repeat" --json > "$out/$side-$k.json"
  done
  echo "run $k of $runs done" >&2
done
python3 - "$out" "$runs" <<'PY'
import json, statistics, sys
out, runs = sys.argv[1], int(sys.argv[2])
keys = [("slots_per_s_no_recording", "no recording (slots/s)"),
        ("slots_per_s_recording", "recording (slots/s)"),
        ("slots_per_s_replay", "replay (slots/s)"),
        ("slots_per_s_game_vs_game", "game vs game (slots/s)"),
        ("train_slots_per_s", "DQN training (slots/s)"),
        ("nn_gradient_steps_per_s", "gradient steps/s")]
data = {s: [json.load(open(f"{out}/{s}-{k}.json")) for k in range(1, runs + 1)] for s in ("old", "new")}
print(f"| figure | old | new | change |\n|---|---|---|---|")
for key, name in keys:
    med = {s: statistics.median(d[key] for d in data[s]) for s in data}
    print(f"| {name} | {med['old']:.0f} | {med['new']:.0f} | {100 * (med['new'] / med['old'] - 1):+.1f} % |")
print(f"\n{runs} alternating runs each; JSON in {out}")
PY
