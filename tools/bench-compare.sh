#!/usr/bin/env bash
# Compares two uwhunt builds side by side on this machine: RUNS alternating runs of
# `uwhunt bench --repeat REPEAT --json` each (old, new, old, new, ...), so slow spells of a
# shared machine hit both; prints the median of each figure per build and the change.
#
# Then the writers (issue 30), through the CLI so that a build whose `bench` has no export
# figures is measured the same way: in each run, each build records EPISODES episodes, exports
# that recording to a Rerun .rrd (when the build has the `rerun` feature) and to Foxglove, each
# timed; the export's speed over the recording's is that run's ratio, and each process's own
# peak memory is read with wait4. Last, each build exports a 100- and a 1000-episode recording
# once, for the growth of export memory with the run.
#
#   tools/bench-compare.sh OLD_BINARY NEW_BINARY [RUNS=7] [REPEAT=5] [EPISODES=200]
#
# The JSON of every run is kept in $OUT (default: a new temporary directory). BENCH_ARGS adds
# arguments to every `bench` (e.g. "--episodes 200"); ONLY_BENCH=1 skips the CLI part.
set -euo pipefail
old=${1:?usage: bench-compare.sh OLD_BINARY NEW_BINARY [RUNS] [REPEAT] [EPISODES]}
new=${2:?usage: bench-compare.sh OLD_BINARY NEW_BINARY [RUNS] [REPEAT] [EPISODES]}
runs=${3:-7}
repeat=${4:-5}
episodes=${5:-200}
out=${OUT:-$(mktemp -d)}
mkdir -p "$out"
for k in $(seq 1 "$runs"); do
  for side in old new; do
    bin=$old; [ "$side" = new ] && bin=$new
    # shellcheck disable=SC2086
    "$bin" bench --repeat "$repeat" ${BENCH_ARGS:-} --json > "$out/$side-$k.json"
  done
  echo "run $k of $runs done" >&2
done
python3 - "$out" "$runs" "$old" "$new" "$episodes" <<'PY'
import json, os, statistics, subprocess, sys, time
out, runs, bins, episodes = sys.argv[1], int(sys.argv[2]), {"old": sys.argv[3], "new": sys.argv[4]}, int(sys.argv[5])
keys = [("slots_per_s_no_recording", "no recording (slots/s)"),
        ("slots_per_s_recording", "recording (slots/s)"),
        ("recording_overhead", "recording overhead (median of pairs)"),
        ("recording_overhead_running", "of which while running"),
        ("recording_close_s", "closing the file (ms)"),
        ("slots_per_s_replay", "replay (slots/s)"),
        ("slots_per_s_game_vs_game", "game vs game (slots/s)"),
        ("train_slots_per_s", "DQN training (slots/s)"),
        ("nn_gradient_steps_per_s", "gradient steps/s")]
data = {s: [json.load(open(f"{out}/{s}-{k}.json")) for k in range(1, runs + 1)] for s in ("old", "new")}
print(f"| figure | old | new | change |\n|---|---|---|---|")
for key, name in keys:
    if not all(key in d for s in data for d in data[s]):
        if all(key in d for d in data["new"]):
            med = statistics.median(d[key] for d in data["new"])
            v = f"{1e3 * med:.2f}" if key == "recording_close_s" else f"{100 * med:.1f} %"
            print(f"| {name} | not in this build | {v} | |")
        continue
    med = {s: statistics.median(d[key] for d in data[s]) for s in data}
    fmt = ((lambda v: f"{100 * v:.1f} %") if key.startswith("recording_overhead")
           else (lambda v: f"{1e3 * v:.2f}") if key == "recording_close_s" else (lambda v: f"{v:.0f}"))
    print(f"| {name} | {fmt(med['old'])} | {fmt(med['new'])} | {100 * (med['new'] / med['old'] - 1):+.1f} % |")
for fmt_ in ("rrd", "foxglove"):
    if all(fmt_ in d.get("export", {}) for d in data["new"]):
        med = statistics.median(d["export"][fmt_]["of_record_speed"] for d in data["new"])
        print(f"| new's bench: export ({fmt_}) over recording speed | | {100 * med:.1f} % | |")

if os.environ.get("ONLY_BENCH") == "1":
    sys.exit(0)

def timed(cmd):
    """Wall seconds and the process's own peak resident memory (MB), or None if it failed."""
    t = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(p.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        return None
    # ru_maxrss is in KB on Linux (bytes on macOS).
    return time.perf_counter() - t, usage.ru_maxrss / 1024

rows = {(s, w): [] for s in bins for w in ("record", "rrd", "foxglove")}
mem = {(s, w): [] for s in bins for w in ("rrd", "foxglove")}
for k in range(runs):
    for side, b in bins.items():
        rec = f"{out}/{side}.mcap"
        r = timed([b, "record", "--episodes", str(episodes), "-o", rec])
        if r is None:
            sys.exit(f"{b} record failed")
        rows[side, "record"].append(r[0])
        for w, extra in (("rrd", []), ("foxglove", ["--format", "foxglove"])):
            e = timed([b, "export", *extra, rec, "-o", f"{out}/{side}.{w}"])
            if e is not None:
                rows[side, w].append(e[0])
                mem[side, w].append(e[1])
print(f"\n| CLI, {episodes} episodes (medians of {runs} alternating runs) | old | new |\n|---|---|---|")
def cell(side, w):
    if not rows[side, w]:
        return "not in this build"
    ratio = statistics.median(r / e for r, e in zip(rows[side, "record"], rows[side, w]))
    return f"{statistics.median(rows[side, w]):.2f} s ({100 * ratio:.0f} % of record speed), {statistics.median(mem[side, w]):.0f} MB"
print(f"| record | {statistics.median(rows['old', 'record']):.2f} s | {statistics.median(rows['new', 'record']):.2f} s |")
for w in ("rrd", "foxglove"):
    print(f"| export ({w}) | {cell('old', w)} | {cell('new', w)} |")
print(f"\n| export peak memory (MB) | old, 100 episodes | old, 1000 | ratio | new, 100 | new, 1000 | ratio |\n|---|---|---|---|---|---|---|")
for w, extra in (("rrd", []), ("foxglove", ["--format", "foxglove"])):
    cells = []
    for side, b in bins.items():
        m = {}
        for n in (100, 1000):
            rec = f"{out}/{side}-{n}.mcap"
            if not os.path.exists(rec):
                timed([b, "record", "--episodes", str(n), "-o", rec])
            e = timed([b, "export", *extra, rec, "-o", f"{out}/{side}-{n}.{w}"])
            m[n] = e[1] if e else None
        cells += [f"{m[100]:.0f}", f"{m[1000]:.0f}", f"{m[1000] / m[100]:.2f}x"] if m[100] and m[1000] else ["-", "-", "-"]
    print(f"| {w} | " + " | ".join(cells) + " |")
print(f"\n{runs} alternating runs each; JSON and files in {out}")
PY
