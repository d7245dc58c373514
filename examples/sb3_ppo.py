"""Stable-Baselines3 PPO on uwhunt's vector environment, evaluated on uwhunt's evaluation
episodes.

    python examples/sb3_ppo.py --timesteps 1000000 --out runs/sb3        # the README's run
    python examples/sb3_ppo.py --timesteps 4096 --eval-episodes 4 --out /tmp/sb3   # a smoke test

- Training: ``uwhunt.vector_env(--num-envs, autoreset_mode="same_step")`` behind a small
  Stable-Baselines3 ``VecEnv`` adapter (SB3 resets a world in the step that ends its episode and
  wants the last observation in ``infos[k]["terminal_observation"]``, which the vector's
  SAME_STEP mode gives). World k is seeded ``--train-seed + k``; the default scenario (acoustic
  delays, a fleeing target) unless ``--config`` or ``--set``. PPO keeps SB3's defaults
  (MlpPolicy, learning rate 3e-4, batch 64, 10 epochs, gamma 0.99, GAE 0.95, clip 0.2), except
  that its 2048-step rollout is ``--num-envs`` worlds x ``--n-steps`` steps (8 x 256).
- Evaluation: the greedy policy (``deterministic=True``) plays episodes 0 .. N-1 of
  ``--eval-seed`` through ``uwhunt.evaluate``, which records them: ``uwhunt replay`` verifies the
  file and ``uwhunt info`` counts it, and ``uwhunt eval --seed S --episodes N`` plays the same
  episodes with uwhunt's own teams (``examples/references.sh``). No training saw those episodes:
  the training worlds are seeded from ``--train-seed`` (default 1000).
- Writes ``OUT/model.zip``, ``OUT/eval.mcap`` and ``OUT/summary.json`` (the evaluation's
  counts, the steps and the wall time); prints the summary. Needs torch and stable-baselines3
  (``tools/requirements-rl.txt``).
"""

import argparse
import json
import os
import time

import sys

import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv

import uwhunt


class UwhuntSB3VecEnv(VecEnv):
    """A ``uwhunt.vector_env`` in SAME_STEP mode as an SB3 ``VecEnv``."""

    def __init__(self, num_envs, seed, overrides=None, config=None, threads=None):
        self.venv = uwhunt.vector_env(
            num_envs, config=config, overrides=overrides, threads=threads, autoreset_mode="same_step"
        )
        super().__init__(num_envs, self.venv.single_observation_space, self.venv.single_action_space)
        self._seed = seed
        self._actions = None

    def reset(self):
        obs, _ = self.venv.reset(seed=self._seed)
        self._seed = None  # later resets start each world's next episode
        return obs

    def step_async(self, actions):
        self._actions = actions

    def step_wait(self):
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        dones = terminated | truncated
        infos = [{} for _ in range(self.num_envs)]
        for k in np.flatnonzero(dones):
            infos[k]["terminal_observation"] = info["final_obs"][k]
            infos[k]["TimeLimit.truncated"] = bool(truncated[k] and not terminated[k])
            infos[k]["outcome"] = info["final_info"]["outcome"][k]
        return obs, rewards.astype(np.float32), dones, infos

    def close(self):
        self.venv.close()

    def get_attr(self, attr_name, indices=None):
        return [getattr(self, attr_name, None) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name, value, indices=None):
        setattr(self, attr_name, value)

    def env_method(self, method_name, *args, indices=None, **kwargs):
        raise NotImplementedError("the worlds are Rust objects: no per-world methods")

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False for _ in self._get_indices(indices)]


class Progress(BaseCallback):
    """A line of progress on stderr after each rollout, when stderr is a terminal."""

    def __init__(self, total):
        super().__init__()
        self.total, self.start = total, time.perf_counter()

    def _on_step(self):
        return True

    def _on_rollout_end(self):
        if sys.stderr.isatty():
            rate = self.num_timesteps / max(time.perf_counter() - self.start, 1e-9)
            print(f"\r{self.num_timesteps}/{self.total} world-steps, {rate:.0f}/s", end="", file=sys.stderr, flush=True)


def overrides_of(sets):
    out = {}
    for s in sets:
        key, _, value = s.partition("=")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--timesteps", type=int, default=1_000_000, help="training world-steps")
    p.add_argument("--num-envs", type=int, default=8)
    p.add_argument("--n-steps", type=int, default=256, help="rollout steps per world")
    p.add_argument("--train-seed", type=int, default=1000, help="world k of the training is seeded this + k; PPO's own seed too")
    p.add_argument("--eval-seed", type=int, default=7)
    p.add_argument("--eval-episodes", type=int, default=200)
    p.add_argument("--config", default=None, help="a TOML scenario (default: the built-in one)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key (repeatable)")
    p.add_argument("--threads", type=int, default=None, help="the vector's threads (default: one per 32 worlds, at most one per core)")
    p.add_argument("--out", required=True, help="a directory for model.zip, eval.mcap and summary.json")
    args = p.parse_args()
    overrides = overrides_of(args.set)
    os.makedirs(args.out, exist_ok=True)

    env = UwhuntSB3VecEnv(args.num_envs, args.train_seed, overrides, args.config, args.threads)
    model = PPO("MlpPolicy", env, n_steps=args.n_steps, seed=args.train_seed, device="cpu", verbose=0)
    start = time.perf_counter()
    model.learn(total_timesteps=args.timesteps, callback=Progress(args.timesteps))
    if sys.stderr.isatty():
        print(file=sys.stderr)
    train_s = time.perf_counter() - start
    model.save(os.path.join(args.out, "model.partial.zip"))
    os.replace(os.path.join(args.out, "model.partial.zip"), os.path.join(args.out, "model.zip"))
    env.close()

    def policy(obs):
        action, _ = model.predict(obs, deterministic=True)
        return action

    start = time.perf_counter()
    summary = uwhunt.evaluate(
        policy, os.path.join(args.out, "eval.mcap"), episodes=args.eval_episodes, seed=args.eval_seed,
        config=args.config, overrides=overrides,
    )
    summary.update(
        team="SB3 PPO",
        timesteps=int(model.num_timesteps),
        train_wall_s=round(train_s, 1),
        eval_wall_s=round(time.perf_counter() - start, 1),
        train_seed=args.train_seed,
        num_envs=args.num_envs,
    )
    # Written whole, then renamed: an interrupted run leaves no half-written summary.
    tmp = os.path.join(args.out, "summary.json.partial")
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(summary, f, indent=2)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, os.path.join(args.out, "summary.json"))
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
