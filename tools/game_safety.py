#!/usr/bin/env python3
"""The game's hunters with and without the separation filter (issue 29), as markdown.

    python3 tools/game_safety.py [--bin target/release/uwhunt] [--seed 2000] [--episodes 200]

Every team plays `flee` and `game` at delay models `none` and `acoustic`, with the same seed
and episodes (spawns) in every cell, through `uwhunt eval --json`. Rates carry 95 % Wilson
intervals (inside [0, 1]). The 10 s horizon was chosen on the tuning seed 1000 (the default's
30 s trails a fleeing target at about 30 s x 1.03 m/s = 31 m, beyond the 15 m attack radius);
the table is reported on another seed (2000 unless given)."""

import argparse
import json
import math
import subprocess

TEAMS = [
    ("pursuit", ["policy.hunters=pursuit"]),
    ("game (the paper's)", ["policy.hunters=game"]),
    ("game, 10 s horizon", ["policy.hunters=game", "game.horizon_s=10"]),
    ("game (cbf)", ["policy.hunters=game", "game.safety=cbf"]),
    ("game (cbf), 10 s horizon", ["policy.hunters=game", "game.safety=cbf", "game.horizon_s=10"]),
]
TARGETS = ["flee", "game"]
DELAYS = ["none", "acoustic"]


def wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple:
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def cell(binary: str, sets: list, target: str, delay: str, seed: int, episodes: int) -> dict:
    cmd = [binary, "eval", "--json", "--seed", str(seed), "--episodes", str(episodes),
           "--set", f"policy.target={target}", "--set", f"delay.model={delay}"]
    for s in sets:
        cmd += ["--set", s]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def rate(k: int, n: int) -> str:
    lo, hi = wilson(k, n)
    return f"{k / n:.3f} [{lo:.3f}, {hi:.3f}]"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bin", default="target/release/uwhunt")
    ap.add_argument("--seed", type=int, default=2000)
    ap.add_argument("--episodes", type=int, default=200)
    a = ap.parse_args()
    print(f"Seed {a.seed}, {a.episodes} episodes per cell, the same spawns in every cell; "
          "rates with 95 % Wilson intervals; capture time: the mean over captures, in slots.\n")
    print("| delay | target | hunters | capture rate [95 % CI] | collision rate [95 % CI] | escapes | timeouts | capture time (slots) |")
    print("|---|---|---|---|---|---|---|---|")
    for delay in DELAYS:
        for target in TARGETS:
            for name, sets in TEAMS:
                d = cell(a.bin, sets, target, delay, a.seed, a.episodes)
                n = d["episodes"]
                t = d["mean_capture_slots"]
                print(f"| {delay} | {target} | {name} | {rate(d['captures'], n)} | "
                      f"{rate(d['collisions'], n)} | {d['escapes']} | {d['timeouts']} | "
                      f"{'-' if t is None else f'{t:.1f}'} |")


if __name__ == "__main__":
    main()
