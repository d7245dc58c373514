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
        rng = random.Random(26)
        rows = [json.load(open(f"{d}/eval{s}.json")) for s in seeds]
        n = [r["episodes"] for r in rows]
        cap = [r["capture_rate"] for r in rows]
        col = [r["collisions"] / e for r, e in zip(rows, n)]
        esc = [r["escapes"] / e for r, e in zip(rows, n)]
        ok = sum(1 for c, k in zip(cap, col) if c >= 0.9 and k <= 0.05)
        print(f"| {name} | {ok} of {len(rows)} | {fmt(boot(cap, rng))} | {fmt(boot(col, rng))} | "
              f"{fmt(boot(esc, rng))} |")
        if pursuit is None:
            pursuit = rows
    rng = random.Random(26)
    pv = [r["vs"] for r in pursuit]
    pn = [v.get("episodes", r["episodes"]) for v, r in zip(pv, pursuit)]
    pc = [v["capture_rate"] for v in pv]
    pk = [v["collisions"] / e for v, e in zip(pv, pn)]
    pe = [v["escapes"] / e for v, e in zip(pv, pn)]
    pok = sum(1 for c, k in zip(pc, pk) if c >= 0.9 and k <= 0.05)
    print(f"| pursuit (same episodes) | {pok} of {len(pv)} | {fmt(boot(pc, rng))} | "
          f"{fmt(boot(pk, rng))} | {fmt(boot(pe, rng))} |")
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
