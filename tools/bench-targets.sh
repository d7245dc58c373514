#!/usr/bin/env bash
# The training speed targets of issue 9, measured on this machine (a benchmark, not a test):
#   a gradient step (30-64-64-15, batch 128)        <= 0.15 ms      (uwhunt bench --nn)
#   DQN training, one core                          >= 5000 slots/s (uwhunt bench --nn)
#   one 5000-episode default training               <= 150 s wall, peak memory < 64 MB
#   the single-seed grid (uwhunt paper, 16 cells x 5000 episodes, --jobs 2) <= 20 min wall
# Wall time and peak resident memory of the two long commands come from the kernel's rusage
# of the child process (Python's resource module), so nothing else need be installed.
#
# Usage: tools/bench-targets.sh [--no-grid]   (the grid alone takes about 20 minutes)
set -euo pipefail
cd "$(dirname "$0")/.."
grid=1
[ "${1:-}" = "--no-grid" ] && grid=0
cargo build --quiet --locked --release --no-default-features --bin uwhunt
bin="$PWD/target/release/uwhunt"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

"$bin" bench --nn --repeat 9 --json > "$work/bench.json"

measure() { # NAME CMD...: wall seconds and peak RSS of CMD into $work/NAME.json
  local name="$1"
  shift
  python3 - "$work/$name.json" "$@" <<'PY'
import json, resource, subprocess, sys, time
out, cmd = sys.argv[1], sys.argv[2:]
t = time.perf_counter()
subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
wall = time.perf_counter() - t
rss_kib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
json.dump({"wall_s": wall, "max_rss_mib": rss_kib / 1024}, open(out, "w"))
PY
}

measure train "$bin" train -o "$work/t/model.uwm"
if [ "$grid" = 1 ]; then
  measure grid "$bin" paper --jobs 2 --out "$work/paper"
fi

python3 - "$work" "$grid" <<'PY'
import json, os, sys
work, grid = sys.argv[1], sys.argv[2] == "1"
b = json.load(open(f"{work}/bench.json"))
t = json.load(open(f"{work}/train.json"))
cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
print(f"machine: {cpu}, {os.cpu_count()} cores; kernels {b['nn_isa']} (this CPU runs {', '.join(b['nn_isa_available'])})")
rows = [
    ("gradient step", f"{b['nn_gradient_step_s'] * 1e3:.3f} ms", "<= 0.15 ms", b["nn_gradient_step_s"] <= 0.15e-3),
    ("DQN training", f"{b['train_slots_per_s']:.0f} slots/s", ">= 5000 slots/s", b["train_slots_per_s"] >= 5000),
    ("5000-episode training", f"{t['wall_s']:.1f} s", "<= 150 s", t["wall_s"] <= 150),
    ("peak memory of that training", f"{t['max_rss_mib']:.1f} MiB", "< 64 MB", t["max_rss_mib"] * 1.048576 < 64),
]
if grid:
    g = json.load(open(f"{work}/grid.json"))
    rows.append(("grid, 16 cells x 5000 episodes, 2 jobs", f"{g['wall_s'] / 60:.1f} min", "<= 20 min", g["wall_s"] <= 20 * 60))
for name, got, want, ok in rows:
    print(f"  {name:40} {got:>16}   target {want:16} {'met' if ok else 'MISSED'}")
PY
