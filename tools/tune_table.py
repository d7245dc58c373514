#!/usr/bin/env python3
"""Summarise tools/tune-dqn.sh directories as a markdown table (issue 26's tuning study).

Usage: tools/tune_table.py NAME=DIR... [--seeds 1000-1009]

Per directory: the seeds meeting issue 11's target (greedy capture >= 0.9 with collisions <= 5 %
of 200 evaluation episodes), and the mean over seeds of the capture rate, the collision rate and
the escape rate, each with a 95 % percentile bootstrap interval over seeds (10 000 resamples,
fixed seed 26, so the table is reproducible), and the same for pursuit on the same episodes'
seeds. With --per-seed, one row per seed as well.
"""
import json
import random
import sys


def boot(xs, rng, n=10000):
    m = len(xs)
    means = sorted(sum(rng.choice(xs) for _ in range(m)) / m for _ in range(n))
    return sum(xs) / m, means[int(0.025 * n)], means[int(0.975 * n) - 1]


def fmt(t):
    return f"{t[0]:.3f} [{t[1]:.3f}, {t[2]:.3f}]"


def row(name, rows):
    """One table row: seeds meeting the target, then capture, collision and escape rates."""
    rng = random.Random(26)
    cap = [r["capture_rate"] for r in rows]
    col = [r["collisions"] / r["episodes"] for r in rows]
    esc = [r["escapes"] / r["episodes"] for r in rows]
    ok = sum(1 for c, k in zip(cap, col) if c >= 0.9 and k <= 0.05)
    return (f"| {name} | {ok} of {len(rows)} | {fmt(boot(cap, rng))} | {fmt(boot(col, rng))} | "
            f"{fmt(boot(esc, rng))} |")


def main(argv):
    seeds = list(range(1000, 1010))
    per_seed = False
    dirs = []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a == "--seeds":
            lo, hi = argv[i + 1].split("-")
            seeds = list(range(int(lo), int(hi) + 1))
            i += 2
            continue
        if a == "--per-seed":
            per_seed = True
        else:
            name, d = a.split("=", 1)
            dirs.append((name, d))
        i += 1
    print("| setting | seeds meeting the target | capture [95 % CI] | collisions | escapes |")
    print("|---|---|---|---|---|")
    pursuit = None
    for name, d in dirs:
        rows = [json.load(open(f"{d}/eval{s}.json")) for s in seeds]
        print(row(name, rows))
        if pursuit is None:
            pursuit = rows
    # Pursuit's outcomes on the same seeds and episodes (each eval's "vs" part).
    print(row("pursuit (same episodes)", [r["vs"] for r in pursuit]))
    if per_seed:
        for name, d in dirs:
            print(f"\n**{name}**, seed by seed\n")
            print("| seed | capture | collisions | escapes | capture time (slots) | pursuit's | meets |")
            print("|---|---|---|---|---|---|---|")
            for s in seeds:
                r = json.load(open(f"{d}/eval{s}.json"))
                v = r["vs"]
                ct = r["mean_capture_slots"]
                pt = v["mean_capture_slots"]
                meets = r["capture_rate"] >= 0.9 and r["collisions"] <= 0.05 * r["episodes"]
                print(f"| {s} | {r['capture_rate']:.3f} | {r['collisions']} | {r['escapes']} | "
                      f"{'-' if ct is None else f'{ct:.1f}'} | {'-' if pt is None else f'{pt:.1f}'} | "
                      f"{'yes' if meets else 'no'} |")


if __name__ == "__main__":
    main(sys.argv[1:])
