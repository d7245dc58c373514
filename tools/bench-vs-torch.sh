#!/usr/bin/env bash
# uwhunt's DQN gradient step against PyTorch's on the CPU, measured side by side in one run.
#
# Both do the same work: a 30-64-64-15 ReLU network in f32, a batch of 128, forward, MSE on the
# selected action (0.5 * mean of squared errors), backward, Adam (lr 2e-4, betas 0.9/0.999,
# eps 1e-8). PyTorch runs on one thread (tools/torch_step.py), uwhunt on one core
# (`uwhunt bench --nn`). The two alternate for ROUNDS rounds, so slow spells of a shared machine
# hit both; the medians of the rounds and their ratio are printed. PyTorch is timed with its
# default Adam (what a researcher gets) and with `fused=True` (its fastest on the CPU).
#
# Usage: tools/bench-vs-torch.sh            (ROUNDS=5 by default)
#        UWHUNT_TORCH_VENV=DIR tools/bench-vs-torch.sh   (a venv of tools/requirements-torch.txt)
# The first run makes the venv (about 3 GB to download from PyPI). CI does not run this.
set -euo pipefail
cd "$(dirname "$0")/.."
rounds="${ROUNDS:-5}"
venv="${UWHUNT_TORCH_VENV:-target/torch-venv}"
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps \
    -r tools/requirements-torch.txt
fi
cargo build --quiet --locked --release --no-default-features --bin uwhunt
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

for r in $(seq "$rounds"); do
  target/release/uwhunt bench --nn --repeat 5 --json > "$work/uwhunt.$r.json"
  "$venv/bin/python" tools/torch_step.py --json --steps 1000 --repeat 5 > "$work/torch.$r.json"
  "$venv/bin/python" tools/torch_step.py --json --steps 1000 --repeat 5 --adam fused > "$work/fused.$r.json"
  echo "round $r of $rounds done" >&2
done

python3 - "$work" "$rounds" <<'PY'
import json, platform, statistics, sys
work, rounds = sys.argv[1], int(sys.argv[2])
load = lambda k, r: json.load(open(f"{work}/{k}.{r}.json"))
u = [load("uwhunt", r)["nn_gradient_step_s"] for r in range(1, rounds + 1)]
t = [load("torch", r)["step_s_median"] for r in range(1, rounds + 1)]
f = [load("fused", r)["step_s_median"] for r in range(1, rounds + 1)]
last = load("uwhunt", rounds)
tv = load("torch", rounds)["torch_version"]
cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), platform.processor())
med = statistics.median
print(f"machine: {cpu}; uwhunt kernels {last['nn_isa']}; torch {tv}, 1 thread; {rounds} alternating rounds")
print(f"gradient step (30-64-64-15, batch 128, f32, MSE, Adam), medians of the rounds:")
print(f"  uwhunt                     {med(u) * 1e3:7.3f} ms   (rounds: {', '.join(f'{x * 1e3:.3f}' for x in u)})")
print(f"  PyTorch, default Adam      {med(t) * 1e3:7.3f} ms   (rounds: {', '.join(f'{x * 1e3:.3f}' for x in t)})")
print(f"  PyTorch, fused Adam        {med(f) * 1e3:7.3f} ms   (rounds: {', '.join(f'{x * 1e3:.3f}' for x in f)})")
print(f"ratio: uwhunt is {med(t) / med(u):.1f}x PyTorch (default Adam), {med(f) / med(u):.1f}x PyTorch (fused Adam)")
PY
