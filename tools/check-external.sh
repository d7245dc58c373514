#!/usr/bin/env bash
# Independent readers of our files, in a venv of pinned packages:
# - the official Python `mcap` reader and `msgpack` read every golden recording and fresh
#   `uwhunt record` files end to end, check every CRC, decode every message, validate it against
#   the schema embedded in the file, and compare the per-channel counts with `uwhunt info --json`;
# - the Rerun CLI of `rerun-sdk` verifies the `.rrd` export of each, checks its entity paths and
#   timelines, and compares two exports of the same file;
# - every Foxglove export (json messages) validates against Foxglove's published schemas,
#   pinned in schemas/foxglove/, and decodes with the Python mcap reader;
# - a copy of a golden with an extra channel, written by the Python `mcap` writer, passes info,
#   replay and export, and a filtered copy is described and refused with what it lacks;
# - rliable's own functions give the aggregate views that uwhunt's test pins (a venv of its own:
#   rliable's dependencies are many).
#
# Usage: tools/check-external.sh [UWHUNT_BINARY]
# Without an argument it builds and uses the debug binary (the profile `cargo test` already
# built, so CI compiles one profile only).
set -euo pipefail
cd "$(dirname "$0")/.."

if [ $# -ge 1 ]; then
  bin="$1"
else
  cargo build --quiet --bin uwhunt
  bin="target/debug/uwhunt"
fi

venv=".venv-external"
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r tools/requirements-external.txt

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

files=()
for golden in recordings/*.mcap; do
  files+=("$golden")
done
"$bin" record --episodes 3 --set disturbance.tau_max_n=5 -o "$work/fresh.mcap" >/dev/null
files+=("$work/fresh.mcap")
"$bin" record --episodes 1 --substeps --set acoustics.mac=aloha --set scenario.max_slots=40 -o "$work/fresh-substeps.mcap" >/dev/null
files+=("$work/fresh-substeps.mcap")
# A training recording (/train/episode, slots of every 2nd episode, model selection's
# validation objects after episodes 2 and 4) and a run of its model (the model embedded in
# /run/start).
small=(--set dqn.batch=16 --set dqn.memory=64 --set "dqn.hidden=[16, 16]" --set dqn.record_every=2 --set scenario.max_slots=60)
"$bin" train --episodes 4 "${small[@]}" --set dqn.select_every=2 --set dqn.select_episodes=3 -o "$work/m.uwm" >/dev/null
files+=("$work/m.train.mcap")
"$bin" record --model "$work/m.uwm" --episodes 2 --set scenario.max_slots=60 -o "$work/dqn-run.mcap" >/dev/null
files+=("$work/dqn-run.mcap")
"$venv/bin/python" tools/check_external.py --model "$work/m.uwm"
# A learning target (policy.target = "dqn"): its training recording (/train/episode with the
# target's side), a run of both networks, and the model file holding both.
"$bin" train --episodes 4 "${small[@]}" --set policy.target=dqn -o "$work/t.uwm" >/dev/null
files+=("$work/t.train.mcap")
"$bin" record --model "$work/t.uwm" --episodes 2 --set scenario.max_slots=60 --set policy.target=dqn -o "$work/dqn-target-run.mcap" >/dev/null
files+=("$work/dqn-target-run.mcap")
"$venv/bin/python" tools/check_external.py --model "$work/t.uwm"

for f in "${files[@]}"; do
  "$bin" info "$f" --json > "$work/info.json"
  "$venv/bin/python" tools/check_external.py "$f" "$work/info.json"
done

# Another tool's channel beside a run (the Python mcap writer's copy with notes) and a filtered
# copy: what info, replay and export make of them.
"$venv/bin/python" tools/check_channels.py "$bin" recordings/acoustic-disturbed.mcap "$work"

# The Foxglove exports: every json message validated against Foxglove's pinned schemas (and
# ours), read by the official Python mcap reader.
for f in "${files[@]}"; do
  "$bin" export --format foxglove "$f" -o "$work/fox.mcap" >/dev/null
  training=()
  if "$bin" info "$f" | grep -q "^training recording"; then training=(--training); fi
  "$venv/bin/python" tools/check_foxglove.py "$work/fox.mcap" "${training[@]}"
done

# The Rerun exports, read by the pinned Rerun CLI.
"$venv/bin/rerun" analytics disable >/dev/null 2>&1 || true
for f in "${files[@]}"; do
  "$bin" info "$f" --json > "$work/info.json"
  RERUN_ANALYTICS=0 "$venv/bin/python" tools/check_rrd.py "$venv/bin/rerun" "$bin" "$f" "$work" "$work/info.json"
done
# --no-footer: the same content without the footer (flat memory; `rrd verify` wants the footer).
"$bin" export "$work/fresh.mcap" -o "$work/footer.rrd" >/dev/null
"$bin" export "$work/fresh.mcap" -o "$work/no-footer.rrd" --no-footer >/dev/null
RERUN_ANALYTICS=0 "$venv/bin/rerun" rrd compare "$work/footer.rrd" "$work/no-footer.rrd"
echo "ok export --no-footer: the same chunks as with the footer (rerun rrd compare)"
# diff --rrd: a recording against itself (every gap exactly zero, nothing marked) and against
# another seed (marked where the JSON says the runs part).
"$bin" record --episodes 3 --seed 2 --set disturbance.tau_max_n=5 -o "$work/fresh-seed2.mcap" >/dev/null
RERUN_ANALYTICS=0 "$venv/bin/python" tools/check_rrd.py --diff "$venv/bin/rerun" "$bin" "$work/fresh.mcap" "$work/fresh.mcap" "$work" same
RERUN_ANALYTICS=0 "$venv/bin/python" tools/check_rrd.py --diff "$venv/bin/rerun" "$bin" "$work/fresh.mcap" "$work/fresh-seed2.mcap" "$work" different
# A what-if: a calm run (0 N) re-simulated with 20 N parts at once and drifts.
"$bin" record --episodes 2 --set disturbance.tau_max_n=0 -o "$work/calm.mcap" >/dev/null
RERUN_ANALYTICS=0 "$venv/bin/python" tools/check_rrd.py --whatif "$venv/bin/rerun" "$bin" "$work/calm.mcap" "$work"
# The .rrd of a `uwhunt paper` directory: every cell's curves and paths.
"$bin" paper --episodes 3 --levels 0,10 --eval-episodes 2 "${small[@]}" --out "$work/paper" >/dev/null
RERUN_ANALYTICS=0 "$venv/bin/python" tools/check_rrd.py --paper "$venv/bin/rerun" "$bin" "$work/paper" "$work"
# And against a learning target: the target's reward curves too.
"$bin" paper --episodes 3 --levels 0 --no-baseline --target dqn --eval-episodes 2 "${small[@]}" --out "$work/paper-target" >/dev/null
RERUN_ANALYTICS=0 "$venv/bin/python" tools/check_rrd.py --paper "$venv/bin/rerun" "$bin" "$work/paper-target" "$work"
# A sweep's .rrd (issue 24): a pursuit-only experiment (no training) over a ladder of fixed
# delays; sweep.rrd holds its dose-response series.
cat > "$work/dose.toml" <<'TOML'
[experiment]
name = "dose-check"
eval_episodes = 4
seeds = "1..=3"
[base.delay]
model = "fixed"
[[factor]]
name = "delay"
key = "delay.fixed_slots"
levels = [0, 10, 30]
[[treatment]]
name = "pursuit"
kind = "pursuit"
[[treatment]]
name = "random"
kind = "random"
[[hypothesis]]
name = "collides"
test = "trend"
treatment = "pursuit"
response = "collision_rate"
factor = "delay"
expect = "increase"
TOML
"$bin" sweep "$work/dose.toml" --out "$work/sweep" --jobs 2 >/dev/null
RERUN_ANALYTICS=0 "$venv/bin/python" tools/check_rrd.py --sweep "$venv/bin/rerun" "$bin" "$work/sweep" "$work"
# rliable's own aggregate views (IQM, its stratified bootstrap interval, the probability of
# improvement, the performance profile) on the per-seed numbers that uwhunt's test
# (src/learn/aggregate/tests.rs) checks its functions against: both meet in one file.
rvenv=".venv-rliable"
if [ ! -x "$rvenv/bin/python" ]; then
  python3 -m venv "$rvenv"
fi
"$rvenv/bin/python" -m pip install --quiet --disable-pip-version-check -r tools/requirements-rliable.txt
"$rvenv/bin/python" tools/check_rliable.py tools/rliable-example.json
echo "check-external: ${#files[@]} files, a model file and a paper .rrd read independently, all consistent"
