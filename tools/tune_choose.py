#!/usr/bin/env python3
"""docs/tuning-26.md's rules as code: the winner of the tuning seeds, and the choice after the
winner's-curse check.

  tools/tune_choose.py winner SEEDS NAME=DIR...        prints the winner's name (rule 1)
  tools/tune_choose.py choose SEEDS incumbent=DIR winner=DIR   prints "incumbent" or "winner" (rule 2)

SEEDS is LO-HI. The first NAME=DIR of `winner` must be the incumbent (it wins an exact tie).
"""
import json
import sys


def score(d, seeds):
    rows = [json.load(open(f"{d}/eval{s}.json")) for s in seeds]
    met = sum(1 for r in rows
              if r["capture_rate"] >= 0.9 and r["collisions"] <= 0.05 * r["episodes"])
    margin = sum(r["capture_rate"] - r["collisions"] / r["episodes"] for r in rows) / len(rows)
    return met, margin


def main(argv):
    mode, rng = argv[0], argv[1]
    lo, hi = map(int, rng.split("-"))
    seeds = range(lo, hi + 1)
    pairs = [a.split("=", 1) for a in argv[2:]]
    if mode == "winner":
        best = None
        for name, d in pairs:
            s = score(d, seeds)
            print(f"{name}: {s[0]} seeds meet the target, mean capture - collisions {s[1]:.4f}",
                  file=sys.stderr)
            if best is None or s > best[1]:  # strictly better: the first (incumbent) wins ties
                best = (name, s)
        print(best[0])
    elif mode == "choose":
        (_, inc), (_, win) = pairs
        si, sw = score(inc, seeds), score(win, seeds)
        print(f"held-out: incumbent {si[0]}, winner {sw[0]}", file=sys.stderr)
        print("winner" if sw[0] >= si[0] else "incumbent")


if __name__ == "__main__":
    main(sys.argv[1:])
