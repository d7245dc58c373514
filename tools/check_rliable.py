#!/usr/bin/env python3
"""rliable's own aggregate views on the per-seed numbers of tools/rliable-example.json, checked
against the numbers that file pins, which the Rust test (src/learn/aggregate/tests.rs) checks
uwhunt's functions against: so both meet in one file. The IQM, the probability of improvement
and the performance profile are compared to 1e-12; the IQM's stratified bootstrap interval is
replayed exactly (rliable draws from numpy's global legacy generator, seeded here as the file
says; the Rust test replays the same MT19937 draws), to 1e-9.

Usage: python tools/check_rliable.py [tools/rliable-example.json] [--write]
(--write fills in "expected" from rliable, for a new example.)
"""
import json
import sys

import numpy as np
from rliable import library as rly
from rliable import metrics


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    path = args[0] if args else "tools/rliable-example.json"
    d = json.load(open(path))
    x = np.asarray(d["x"], dtype=np.float64)
    y = np.asarray(d["y"], dtype=np.float64)
    got = {
        "iqm_x": float(metrics.aggregate_iqm(x)),
        "iqm_y": float(metrics.aggregate_iqm(y)),
        "probability_of_improvement": float(metrics.probability_of_improvement(x, y)),
    }
    np.random.seed(d["seed"])
    _, ci = rly.get_interval_estimates(
        {"x": x},
        lambda s: np.array([metrics.aggregate_iqm(s)]),
        method="percentile",
        reps=d["reps"],
        confidence_interval_size=0.95,
    )
    got["ci_iqm_x"] = [float(ci["x"][0, 0]), float(ci["x"][1, 0])]
    np.random.seed(d["seed"])
    profiles, _ = rly.create_performance_profile(
        {"x": x}, d["taus"], use_score_distribution=True, reps=100
    )
    got["performance_profile_x"] = [float(v) for v in profiles["x"]]
    if "--write" in sys.argv:
        d["expected"] = got
        open(path, "w").write(json.dumps(d, indent=1) + "\n")
        print(f"wrote {path}")
        return
    want = d["expected"]
    bad = []
    for k, v in got.items():
        w = want[k]
        vs, ws = (v, w) if isinstance(v, list) else ([v], [w])
        tol = 1e-9 if k == "ci_iqm_x" else 1e-12
        if len(vs) != len(ws) or any(abs(a - b) > tol for a, b in zip(vs, ws)):
            bad.append(f"{k}: rliable {v}, pinned {w}")
    if bad:
        print("rliable disagrees with the pinned numbers:\n  " + "\n  ".join(bad))
        sys.exit(1)
    print(
        f"ok rliable: IQM {got['iqm_x']:.6f} [{got['ci_iqm_x'][0]:.6f}, {got['ci_iqm_x'][1]:.6f}], "
        f"P(X > Y) {got['probability_of_improvement']:.4f} and the performance profile equal "
        f"the numbers uwhunt's test checks its functions against ({path})"
    )


if __name__ == "__main__":
    main()
