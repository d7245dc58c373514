"""Environment steps per second from Python with random actions: uwhunt's PettingZoo
environment (the built-in paper scenario) beside PettingZoo's MPE simple_tag (mpe2, simple_tag_v4), in the
same process on the same machine. One step is one parallel step of every agent.

    python tools/bench_python.py [--steps N]
    python tools/bench_python.py --vector [--steps N]   # world-steps/s, side by side in one run

`--vector` (issue 28): world-steps per second (one decision slot of one world) of
`uwhunt.vector_env` at 1, 64 and 1024 worlds on 1 and 2 threads, the single shared-policy
environment, Gymnasium's `SyncVectorEnv` over 64 single environments, VMAS's `simple_tag` on the
CPU at the same numbers of worlds and torch threads (when `vmas` and torch are installed, as in
tools/requirements-rl.txt; skipped otherwise), and
the native simulator (`uwhunt bench --bare`, no recording, its scripted pursuit against flee;
UWHUNT_BIN or uwhunt on PATH), the Python environments with random actions drawn in advance, in
alternating rounds; medians. Each vector case is paired with the native simulator run right
after it (about half a second each), and its share per thread is the median of the pairs'
ratios, with a 95 % percentile-bootstrap interval of that median; a one-thread case and its
partner run pinned to the same CPU, the CPUs in turn from pair to pair (--no-pin: unpinned);
a two-thread case is paired with two `uwhunt bench --bare`
processes started together (what two independent simulators get of the machine's two cores,
each: the ceiling of a two-thread figure's share per thread, under 100 % on a shared 2-core VM).
"""

import argparse
import json
import os
import time

import numpy as np

ALL_CPUS = sorted(os.sched_getaffinity(0))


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


def vector_rate(env, world_steps, seed):
    """World-steps per second of a Gymnasium VectorEnv with random actions drawn in advance."""
    env.reset(seed=seed)
    env.action_space.seed(seed)
    pool = [env.action_space.sample() for _ in range(16)]
    calls = max(20, world_steps // env.num_envs)
    start = time.perf_counter()
    for k in range(calls):
        env.step(pool[k % len(pool)])
    return calls * env.num_envs / (time.perf_counter() - start)


def single_rate(env, steps, seed):
    env.reset(seed=seed)
    env.action_space.seed(seed)
    pool = [env.action_space.sample() for _ in range(16)]
    start = time.perf_counter()
    for k in range(steps):
        _, _, term, trunc, _ = env.step(pool[k % len(pool)])
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - start)


def vmas_rate(num_envs, world_steps, seed, threads):
    import torch
    import vmas

    torch.set_num_threads(threads)
    env = vmas.make_env("simple_tag", num_envs=num_envs, device="cpu", continuous_actions=False, seed=seed)
    env.reset()
    # VMAS takes milliseconds a call even for one world: at most 200 calls, so a run stays short.
    calls = max(20, min(200, world_steps // num_envs))
    g = torch.Generator().manual_seed(seed)
    pool = [[torch.randint(0, 5, (num_envs,), generator=g) for _ in env.agents] for _ in range(16)]
    start = time.perf_counter()
    for k in range(calls):
        env.step(pool[k % len(pool)])
    return calls * num_envs / (time.perf_counter() - start)


def native_binary():
    """The uwhunt binary (UWHUNT_BIN, or uwhunt on PATH), or None."""
    import os
    import shutil

    return os.environ.get("UWHUNT_BIN") or shutil.which("uwhunt")


def native_rates(copies):
    """`uwhunt bench --bare`'s slots/s (no recording; the median of 15 runs of the default 50
    episodes, about half a second), of `copies` processes started together, one figure per
    process. A child inherits the calling thread's CPU affinity. Every process is waited for
    before a failure is raised."""
    import subprocess

    cmd = [native_binary(), "bench", "--bare", "--repeat", "15", "--json"]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True) for _ in range(copies)]
    outs = [proc.communicate()[0] for proc in procs]
    if any(proc.returncode != 0 for proc in procs):
        raise RuntimeError(f"{' '.join(cmd)} exited with {[proc.returncode for proc in procs]}")
    return [json.loads(out)["slots_per_s_no_recording"] for out in outs]


def pinned(cpu):
    """Pins the calling thread (and so the children it starts) to `cpu`, or to every CPU the
    process began with when `cpu` is None. A one-thread vector case steps on the calling thread."""
    os.sched_setaffinity(0, ALL_CPUS if cpu is None else {cpu})


def median_interval(ratios, seed=0, draws=2000):
    """The median of `ratios` and a 95 % percentile-bootstrap interval of it (inside the
    ratios' own range)."""
    r = np.asarray(ratios, dtype=float)
    if len(r) < 3:
        return float(np.median(r)), None
    rng = np.random.default_rng(seed)
    meds = np.median(r[rng.integers(0, len(r), size=(draws, len(r)))], axis=1)
    return float(np.median(r)), (float(np.quantile(meds, 0.025)), float(np.quantile(meds, 0.975)))


def two_threads(case):
    return "2 thread" in case


def vector_main(args):
    import gymnasium
    import uwhunt

    cases = {}
    for n in (1, 64, 1024):
        for t in (1, 2):
            cases[f"vector_env {n} worlds, {t} thread(s)"] = (lambda n=n, t=t: vector_rate(uwhunt.vector_env(n, threads=t), args.steps, 1))
    cases["gym_env (single)"] = lambda: single_rate(uwhunt.gym_env(), max(2000, args.steps // 20), 1)
    cases["SyncVectorEnv of 64 gym_env"] = lambda: vector_rate(
        gymnasium.vector.SyncVectorEnv([uwhunt.gym_env for _ in range(64)]), max(2000, args.steps // 20), 1
    )
    try:
        import vmas  # noqa: F401

        for n in (1, 64, 1024):
            for t in (1, 2):
                cases[f"VMAS simple_tag {n} worlds, {t} thread(s) (CPU)"] = lambda n=n, t=t: vmas_rate(n, args.steps, 1, t)
    except ImportError:
        print("VMAS: not installed (pip install vmas, with torch): skipped")
    # Each vector case is paired with the native simulator measured right after it (one
    # process after a one-thread case; two processes at once after a two-thread case: what the
    # machine's two cores give two independent simulators, each), and the share reported is the
    # median of the pairs' ratios, so a slow spell of a shared machine hits both sides of a pair.
    have_native = native_binary() is not None
    runs = {k: [] for k in cases}
    shares = {k: [] for k in cases if k.startswith("vector_env")}
    native, pair = [], []
    ones = 0
    for _ in range(args.repeat):
        for k, f in cases.items():
            # A one-thread vector case and its native partner run on the same CPU, the CPUs
            # taken in turn from pair to pair (--no-pin: wherever the kernel puts them).
            paired = k in shares and have_native
            one = paired and not two_threads(k)
            pinned(ALL_CPUS[ones % len(ALL_CPUS)] if one and args.pin else None)
            try:
                v = f()
                runs[k].append(v)
                if paired:
                    if two_threads(k):
                        each = float(np.mean(native_rates(2)))
                        pair.append(each)
                        shares[k].append(v / 2 / each)
                    else:
                        alone = native_rates(1)[0]
                        native.append(alone)
                        shares[k].append(v / alone)
                        ones += 1
            finally:
                pinned(None)
    med = {k: float(np.median(v)) for k, v in runs.items()}
    summary = {k: median_interval(v) for k, v in shares.items() if v}
    nat = float(np.median(native)) if native else None
    two = float(np.median(pair)) if pair else None
    print("| environment | world-steps/s | per thread, of the native simulator beside it (median of pairs [95 % bootstrap]) | of VMAS at the same worlds and threads |")
    print("|---|---|---|---|")
    for k, v in med.items():
        share = ""
        if k in summary:
            mid, ci = summary[k]
            share = f"{mid * 100:.0f} %" + (f" [{ci[0] * 100:.0f}, {ci[1] * 100:.0f}]" if ci else "")
            if two_threads(k):
                share += " of two processes' each"
        peer = k.replace("vector_env", "VMAS simple_tag") + " (CPU)"
        times = f"{v / med[peer]:.1f}x" if peer in med else ""
        print(f"| {k} | {v:.0f} | {share} | {times} |")
    if nat:
        print(f"| native simulator (uwhunt bench, no recording, 1 process) | {nat:.0f} | 100 % | |")
        print(f"| native simulator, two processes at once (each; the machine's two-core ceiling) | {two:.0f} | {two / nat * 100:.0f} % | |")
    print(
        json.dumps(
            {
                "world_steps_per_s": med,
                "native_slots_per_s": nat,
                "native_two_processes_slots_per_s_each": two,
                "per_thread_share_of_native": {k: mid for k, (mid, _) in summary.items()},
                "per_thread_share_interval_95": {k: ci for k, (_, ci) in summary.items()},
                "per_thread_share_runs": shares,
                "pinned": args.pin,
                "runs": runs,
                "native_runs": native,
                "native_two_process_runs": pair,
            }
        )
    )


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=20000)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--vector", action="store_true")
    p.add_argument("--no-pin", dest="pin", action="store_false", help="--vector: leave a one-thread case and its native partner wherever the kernel puts them")
    args = p.parse_args()
    if args.vector:
        return vector_main(args)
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
