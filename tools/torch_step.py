#!/usr/bin/env python3
"""PyTorch CPU reference benchmark of one DQN gradient step (single thread).

Network: Linear(30,64) -> ReLU -> Linear(64,64) -> ReLU -> Linear(64,15), float32,
PyTorch default init. Batch 128. Loss = 0.5 * mean((q_sel - y)^2) on the selected
action only; Adam(lr=2e-4, betas=(0.9, 0.999), eps=1e-8); zero_grad(set_to_none=True).

Modes
  default : one "train step" = forward, gather, loss, backward, Adam step, zero_grad,
            with fixed targets y.            -> reports step_s_median
  --dqn   : one "DQN step" = the above plus, first, a no_grad forward of a target
            network (same shape) on a second 128x30 batch, max over actions,
            target = r + 0.9 * max.          -> reports dqn_step_s_median

Timing: W warm-up steps, then R timed batches of N steps each (time.perf_counter);
the per-step time of a batch is elapsed / N; the median over the R batches is reported.

Usage: python torch_step.py [--steps N] [--warmup W] [--repeat R] [--json] [--dqn]
                            [--adam {default,foreach,fused}] [--seed S]
"""
import os

# Pin every thread pool to one thread *before* torch (and its OpenMP/MKL) loads.
for _v in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS",
           "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS"):
    os.environ[_v] = "1"

import argparse
import json
import statistics
import sys
import time

import torch
import torch.nn as nn

torch.set_num_threads(1)
try:
    torch.set_num_interop_threads(1)
except RuntimeError:  # already set / parallel work already started
    pass

OBS, HIDDEN, ACTIONS, BATCH = 30, 64, 15, 128
LR, BETAS, EPS, GAMMA = 2e-4, (0.9, 0.999), 1e-8, 0.9


def make_net() -> nn.Module:
    return nn.Sequential(
        nn.Linear(OBS, HIDDEN), nn.ReLU(),
        nn.Linear(HIDDEN, HIDDEN), nn.ReLU(),
        nn.Linear(HIDDEN, ACTIONS),
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000, help="steps per timed batch (N)")
    ap.add_argument("--warmup", type=int, default=200, help="untimed warm-up steps (W); the first step is always run untimed to record first_loss")
    ap.add_argument("--repeat", type=int, default=5, help="number of timed batches (R)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--dqn", action="store_true",
                    help="time a full DQN step (target-net no_grad forward + update)")
    ap.add_argument("--adam", choices=("default", "foreach", "fused"), default="default",
                    help="Adam implementation (default: PyTorch's choice, which on CPU "
                         "is the per-tensor for-loop)")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    if a.steps < 1 or a.repeat < 1 or a.warmup < 0:
        ap.error("--steps and --repeat must be >= 1, --warmup >= 0")

    torch.manual_seed(a.seed)
    net = make_net()                     # float32, default (Kaiming-uniform) init
    target_net = make_net()
    target_net.load_state_dict(net.state_dict())   # target starts as a copy
    target_net.requires_grad_(False)
    target_net.eval()

    # Fixed inputs.
    g = torch.Generator().manual_seed(a.seed + 1)
    x = torch.randn(BATCH, OBS, generator=g)                    # states, 128x30
    sel = torch.randint(0, ACTIONS, (BATCH, 1), generator=g)    # chosen actions, int64
    y = torch.randn(BATCH, generator=g)                         # fixed targets
    x2 = torch.randn(BATCH, OBS, generator=g)                   # next states (--dqn)
    r = torch.randn(BATCH, generator=g)                         # rewards (--dqn)

    adam_kw = {}
    if a.adam == "foreach":
        adam_kw["foreach"] = True
    elif a.adam == "fused":
        adam_kw["fused"] = True
    opt = torch.optim.Adam(net.parameters(), lr=LR, betas=BETAS, eps=EPS, **adam_kw)

    def train_step(target: torch.Tensor) -> torch.Tensor:
        out = net(x)                                  # 128x15
        q = out.gather(1, sel).squeeze(1)             # 128
        loss = 0.5 * ((q - target) ** 2).mean()
        loss.backward()
        opt.step()
        opt.zero_grad(set_to_none=True)
        return loss.detach()

    def dqn_step() -> torch.Tensor:
        with torch.no_grad():
            tq = target_net(x2).max(dim=1).values     # 128
            tgt = r + GAMMA * tq
        return train_step(tgt)

    step = dqn_step if a.dqn else (lambda: train_step(y))

    first_loss = step().item()
    for _ in range(max(a.warmup - 1, 0)):
        step()

    per_step = []
    last = None
    for _ in range(a.repeat):
        t0 = time.perf_counter()
        for _ in range(a.steps):
            last = step()
        per_step.append((time.perf_counter() - t0) / a.steps)
    med = statistics.median(per_step)
    threads = torch.get_num_threads()
    key = "dqn_step_s" if a.dqn else "step_s"

    if a.json:
        print(json.dumps({
            "torch_version": torch.__version__,
            "threads": threads,
            "interop_threads": torch.get_num_interop_threads(),
            "mode": "dqn" if a.dqn else "train",
            "adam": a.adam,
            "steps": a.steps, "warmup": a.warmup, "repeat": a.repeat,
            f"{key}_median": med,
            f"{key}_all": per_step,
            "first_loss": first_loss,
            "last_loss": last.item(),
        }))
    else:
        print(f"torch {torch.__version__}  threads={threads} "
              f"interop={torch.get_num_interop_threads()}  python {sys.version.split()[0]}")
        print(f"mode={'dqn' if a.dqn else 'train'} adam={a.adam} batch={BATCH} "
              f"net={OBS}-{HIDDEN}-{HIDDEN}-{ACTIONS}  N={a.steps} W={a.warmup} R={a.repeat}")
        print(f"{key}_median: {med * 1e6:.2f} us/step  ({med:.3e} s)")
        print("all batches (us/step): " + ", ".join(f"{t * 1e6:.2f}" for t in per_step))
        print(f"loss: first={first_loss:.6f} last={last.item():.6f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
