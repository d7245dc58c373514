"""Environment steps per second from Python with random actions: uwhunt's PettingZoo
environment (the built-in paper scenario) beside PettingZoo's MPE simple_tag (mpe2, simple_tag_v4), in the
same process on the same machine. One step is one parallel step of every agent.

    python tools/bench_python.py [--steps N]
"""

import argparse
import json
import time

import numpy as np


def rate(env, steps, seed):
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    spaces = {a: env.action_space(a) for a in env.possible_agents}
    done_steps = 0
    start = time.perf_counter()
    while done_steps < steps:
        actions = {a: int(rng.integers(spaces[a].n)) for a in env.agents}
        obs, rewards, terms, truncs, infos = env.step(actions)
        done_steps += 1
        if not env.agents:
            env.reset()
    return done_steps / (time.perf_counter() - start)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=20000)
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args()
    import uwhunt
    from mpe2 import simple_tag_v4 as simple_tag

    out = {"uwhunt": [], "simple_tag": []}
    for k in range(args.repeat):
        out["uwhunt"].append(rate(uwhunt.parallel_env(), args.steps, k))
        out["simple_tag"].append(rate(simple_tag.parallel_env(), args.steps, k))
    med = {k: float(np.median(v)) for k, v in out.items()}
    print(f"uwhunt (paper scenario, 3 UUVs): {med['uwhunt']:.0f} steps/s")
    print(f"mpe2 simple_tag_v4 (defaults):   {med['simple_tag']:.0f} steps/s")
    print(f"ratio: {med['uwhunt'] / med['simple_tag']:.1f}x")
    print(json.dumps({"steps_per_s": med, "runs": out}))


if __name__ == "__main__":
    main()
