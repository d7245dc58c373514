"""The examples' evaluations beside uwhunt's own teams, on the same evaluation episodes: the
README's table.

    python examples/compare.py runs/sb3/summary.json runs/cleanrl/summary.json --out runs

- Reference teams, played by ``uwhunt eval --seed S --episodes N`` on the episodes the examples
  were evaluated on (``--eval-seed``, default 7, episodes 0 .. N-1): pursuit, random turns, the
  untrained DQN network, and uwhunt's DQN trained by ``uwhunt train --seed 1 --episodes 1500``
  (its defaults, the training of CI's learning check; written to OUT/dqn.uwm unless
  ``--dqn-model`` names one). None of the learners trained on the evaluation seed's episodes.
- Each capture rate has a 95 % Wilson score interval over the N episodes (inside [0, 1]). That
  interval is over evaluation episodes only: each learner is one training run of one seed, so
  the table says how these trained policies play, not which algorithm is better; no verdict is
  drawn from it.
- Needs the uwhunt binary (UWHUNT_BIN, or ``uwhunt`` on PATH).
"""

import argparse
import json
import math
import os
import shutil
import subprocess
import time


def binary():
    b = os.environ.get("UWHUNT_BIN") or shutil.which("uwhunt")
    if b is None:
        raise SystemExit("no uwhunt binary: set UWHUNT_BIN or put uwhunt on PATH")
    return b


def wilson(k, n, z=1.959963984540054):
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, c - h), min(1.0, c + h))


def eval_team(args, extra):
    cmd = [binary(), "eval", "--seed", str(args.eval_seed), "--episodes", str(args.episodes), "--json", *extra]
    s = json.loads(subprocess.run(cmd, capture_output=True, text=True, check=True).stdout)
    return {
        "episodes": s["episodes"], "capture": s["captures"], "escape": s["escapes"],
        "collision": s["collisions"], "timeout": s["timeouts"], "mean_capture_slots": s["mean_capture_slots"],
    }


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("summaries", nargs="*", help="the examples' summary.json files")
    p.add_argument("--eval-seed", type=int, default=7)
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--dqn-model", default=None)
    p.add_argument("--out", required=True)
    args = p.parse_args()
    os.makedirs(args.out, exist_ok=True)
    rows = []
    for path in args.summaries:
        with open(path, encoding="utf-8") as f:
            s = json.load(f)
        if (s["seed"], s["episodes"]) != (args.eval_seed, args.episodes):
            raise SystemExit(f"{path}: evaluated on seed {s['seed']}, {s['episodes']} episodes; this table is of seed {args.eval_seed}, {args.episodes}")
        rows.append((s["team"], f"{s['timesteps']} world-steps, {s['train_wall_s']:.0f} s", s))
    model = args.dqn_model
    dqn_training = "given"
    if model is None:
        model = os.path.join(args.out, "dqn.uwm")
        start = time.perf_counter()
        subprocess.run([binary(), "train", "--seed", "1", "--episodes", "1500", "--checkpoint-every", "0", "-o", model],
                       check=True, capture_output=True)
        wall = time.perf_counter() - start
        info = json.loads(subprocess.run([binary(), "info", "--json", model[:-4] + ".train.mcap"], capture_output=True, text=True, check=True).stdout)
        import tomllib

        default = subprocess.run([binary(), "config", "--print-default"], capture_output=True, text=True, check=True).stdout
        slot_s = tomllib.loads(default)["time"]["slot_s"]
        slots = round(info["run"]["sim_duration_s"] / slot_s)
        dqn_training = f"{slots} world-steps (1500 episodes), {wall:.0f} s"
    rows.append(("uwhunt DQN (modified, tuned preset)", dqn_training, eval_team(args, ["--model", model])))
    rows.append(("untrained DQN network", "none", eval_team(args, ["--untrained"])))
    rows.append(("pursuit", "none", eval_team(args, ["--hunters", "pursuit"])))
    rows.append(("random turns", "none", eval_team(args, ["--hunters", "random"])))
    lines = [
        f"Evaluation: seed {args.eval_seed}, episodes 0-{args.episodes - 1} (the same episodes for every team); "
        "capture rate with its 95 % Wilson interval over those episodes.",
        "",
        "| team | training | capture rate [95 % interval] | mean capture slots | escapes | collisions | timeouts |",
        "|---|---|---|---|---|---|---|",
    ]
    for team, training, s in rows:
        n = s["episodes"]
        lo, hi = wilson(s["capture"], n)
        mcs = "-" if s["mean_capture_slots"] is None else f"{s['mean_capture_slots']:.1f}"
        lines.append(f"| {team} | {training} | {s['capture'] / n:.3f} [{lo:.3f}, {hi:.3f}] | {mcs} | {s['escape']} | {s['collision']} | {s['timeout']} |")
    text = "\n".join(lines) + "\n"
    with open(os.path.join(args.out, "compare.md"), "w", encoding="utf-8") as f:
        f.write(text)
    print(text, end="")


if __name__ == "__main__":
    main()
