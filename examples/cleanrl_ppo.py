"""A CleanRL-style single-file PPO (after CleanRL's ``ppo.py``) on uwhunt's vector environment,
evaluated on uwhunt's evaluation episodes.

    python examples/cleanrl_ppo.py --total-timesteps 1000000 --out runs/cleanrl   # the README's run
    python examples/cleanrl_ppo.py --total-timesteps 4096 --eval-episodes 4 --out /tmp/cleanrl

- Training: ``uwhunt.vector_env(--num-envs, autoreset_mode="same_step")`` driven directly (no
  wrapper), world k seeded ``--seed + k``. One policy for every UUV, as the shared-policy view
  gives it: the (M, n) observation flattened, an actor with one 15-way categorical head per UUV
  (the joint action's log-probability is their sum), a critic of the team's value. CleanRL's
  defaults where they apply: learning rate 2.5e-4 annealed, 4 minibatches, 4 epochs, gamma
  0.99, GAE 0.95, clip 0.2, entropy 0.01, value 0.5, gradient norm 0.5, advantage
  normalisation; a 64-64 tanh network with orthogonal initialisation. As in CleanRL, an episode
  cut off by the slot limit is treated as ended (no bootstrap).
- Evaluation: the greedy joint action (each head's most likely action) plays episodes
  0 .. N-1 of ``--eval-seed`` through ``uwhunt.evaluate`` (recorded: ``uwhunt replay`` verifies
  the file, ``uwhunt info`` counts it; ``uwhunt eval --seed S --episodes N`` plays the same
  episodes).
- Writes ``OUT/agent.pt``, ``OUT/eval.mcap`` and ``OUT/summary.json``; prints the summary.
  Needs torch (``tools/requirements-rl.txt``).
"""

import argparse
import json
import os
import random
import sys
import time

import numpy as np
import torch
import torch.nn as nn
from torch.distributions.categorical import Categorical

import uwhunt


def layer_init(layer, std=np.sqrt(2), bias_const=0.0):
    torch.nn.init.orthogonal_(layer.weight, std)
    torch.nn.init.constant_(layer.bias, bias_const)
    return layer


class Agent(nn.Module):
    def __init__(self, obs_dim, num_uuvs, num_actions):
        super().__init__()
        self.m, self.k = num_uuvs, num_actions
        self.critic = nn.Sequential(
            layer_init(nn.Linear(obs_dim, 64)), nn.Tanh(),
            layer_init(nn.Linear(64, 64)), nn.Tanh(),
            layer_init(nn.Linear(64, 1), std=1.0),
        )
        self.actor = nn.Sequential(
            layer_init(nn.Linear(obs_dim, 64)), nn.Tanh(),
            layer_init(nn.Linear(64, 64)), nn.Tanh(),
            layer_init(nn.Linear(64, num_uuvs * num_actions), std=0.01),
        )

    def get_value(self, x):
        return self.critic(x)

    def dist(self, x):
        return Categorical(logits=self.actor(x).reshape(-1, self.m, self.k))

    def get_action_and_value(self, x, action=None):
        d = self.dist(x)
        if action is None:
            action = d.sample()
        return action, d.log_prob(action).sum(1), d.entropy().sum(1), self.critic(x)


def parse():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seed", type=int, default=2000, help="world k of the training is seeded this + k; torch's seed too")
    p.add_argument("--total-timesteps", type=int, default=1_000_000)
    p.add_argument("--learning-rate", type=float, default=2.5e-4)
    p.add_argument("--num-envs", type=int, default=8)
    p.add_argument("--num-steps", type=int, default=256, help="rollout steps per world")
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--gae-lambda", type=float, default=0.95)
    p.add_argument("--num-minibatches", type=int, default=4)
    p.add_argument("--update-epochs", type=int, default=4)
    p.add_argument("--clip-coef", type=float, default=0.2)
    p.add_argument("--ent-coef", type=float, default=0.01)
    p.add_argument("--vf-coef", type=float, default=0.5)
    p.add_argument("--max-grad-norm", type=float, default=0.5)
    p.add_argument("--eval-seed", type=int, default=7)
    p.add_argument("--eval-episodes", type=int, default=200)
    p.add_argument("--threads", type=int, default=None, help="the vector's threads (default: one per 32 worlds, at most one per core)")
    p.add_argument("--out", required=True)
    return p.parse_args()


def main():
    args = parse()
    os.makedirs(args.out, exist_ok=True)
    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    envs = uwhunt.vector_env(args.num_envs, threads=args.threads, autoreset_mode="same_step")
    m = envs.single_observation_space.shape[0]
    obs_dim = int(np.prod(envs.single_observation_space.shape))
    agent = Agent(obs_dim, m, uwhunt.NUM_ACTIONS)
    optimizer = torch.optim.Adam(agent.parameters(), lr=args.learning_rate, eps=1e-5)

    batch_size = args.num_envs * args.num_steps
    minibatch_size = batch_size // args.num_minibatches
    num_iterations = max(1, args.total_timesteps // batch_size)
    obs = torch.zeros((args.num_steps, args.num_envs, obs_dim))
    actions = torch.zeros((args.num_steps, args.num_envs, m), dtype=torch.long)
    logprobs = torch.zeros((args.num_steps, args.num_envs))
    rewards = torch.zeros((args.num_steps, args.num_envs))
    dones = torch.zeros((args.num_steps, args.num_envs))
    values = torch.zeros((args.num_steps, args.num_envs))

    start = time.perf_counter()
    next_obs, _ = envs.reset(seed=args.seed)
    next_obs = torch.as_tensor(next_obs.reshape(args.num_envs, -1))
    next_done = torch.zeros(args.num_envs)
    steps = 0
    for iteration in range(1, num_iterations + 1):
        frac = 1.0 - (iteration - 1.0) / num_iterations
        optimizer.param_groups[0]["lr"] = frac * args.learning_rate
        for step in range(args.num_steps):
            steps += args.num_envs
            obs[step], dones[step] = next_obs, next_done
            with torch.no_grad():
                action, logprob, _, value = agent.get_action_and_value(next_obs)
            values[step], actions[step], logprobs[step] = value.flatten(), action, logprob
            o, r, term, trunc, _ = envs.step(action.numpy())
            rewards[step] = torch.as_tensor(r, dtype=torch.float32)
            next_obs = torch.as_tensor(o.reshape(args.num_envs, -1))
            next_done = torch.as_tensor(term | trunc, dtype=torch.float32)

        with torch.no_grad():
            next_value = agent.get_value(next_obs).reshape(1, -1)
            advantages = torch.zeros_like(rewards)
            lastgaelam = 0
            for t in reversed(range(args.num_steps)):
                if t == args.num_steps - 1:
                    nextnonterminal, nextvalues = 1.0 - next_done, next_value
                else:
                    nextnonterminal, nextvalues = 1.0 - dones[t + 1], values[t + 1]
                delta = rewards[t] + args.gamma * nextvalues * nextnonterminal - values[t]
                advantages[t] = lastgaelam = delta + args.gamma * args.gae_lambda * nextnonterminal * lastgaelam
            returns = advantages + values

        b_obs, b_actions = obs.reshape(-1, obs_dim), actions.reshape(-1, m)
        b_logprobs, b_adv = logprobs.reshape(-1), advantages.reshape(-1)
        b_returns, b_values = returns.reshape(-1), values.reshape(-1)
        b_inds = np.arange(batch_size)
        for _ in range(args.update_epochs):
            np.random.shuffle(b_inds)
            for lo in range(0, batch_size, minibatch_size):
                mb = b_inds[lo : lo + minibatch_size]
                _, newlogprob, entropy, newvalue = agent.get_action_and_value(b_obs[mb], b_actions[mb])
                ratio = (newlogprob - b_logprobs[mb]).exp()
                adv = b_adv[mb]
                adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                pg_loss = torch.max(-adv * ratio, -adv * torch.clamp(ratio, 1 - args.clip_coef, 1 + args.clip_coef)).mean()
                newvalue = newvalue.view(-1)
                v_clipped = b_values[mb] + torch.clamp(newvalue - b_values[mb], -args.clip_coef, args.clip_coef)
                v_loss = 0.5 * torch.max((newvalue - b_returns[mb]) ** 2, (v_clipped - b_returns[mb]) ** 2).mean()
                loss = pg_loss - args.ent_coef * entropy.mean() + v_loss * args.vf_coef
                optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), args.max_grad_norm)
                optimizer.step()
        if sys.stderr.isatty():
            rate = steps / max(time.perf_counter() - start, 1e-9)
            print(f"\r{steps}/{num_iterations * batch_size} world-steps, {rate:.0f}/s", end="", file=sys.stderr, flush=True)
    train_s = time.perf_counter() - start
    if sys.stderr.isatty():
        print(file=sys.stderr)
    envs.close()
    torch.save(agent.state_dict(), os.path.join(args.out, "agent.pt.partial"))
    os.replace(os.path.join(args.out, "agent.pt.partial"), os.path.join(args.out, "agent.pt"))

    def policy(o):
        with torch.no_grad():
            logits = agent.actor(torch.as_tensor(o.reshape(1, -1))).reshape(m, -1)
        return logits.argmax(1).numpy()

    start = time.perf_counter()
    summary = uwhunt.evaluate(policy, os.path.join(args.out, "eval.mcap"), episodes=args.eval_episodes, seed=args.eval_seed)
    summary.update(
        team="CleanRL-style PPO",
        timesteps=steps,
        train_wall_s=round(train_s, 1),
        eval_wall_s=round(time.perf_counter() - start, 1),
        train_seed=args.seed,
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
