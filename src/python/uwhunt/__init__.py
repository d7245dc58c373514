"""uwhunt: underwater multi-vehicle pursuit on a deterministic event-time world.

``parallel_env()`` is a PettingZoo ``ParallelEnv``: agents ``uuv_0`` .. ``uuv_{M-1}`` (and
``target`` with ``policy.target = "external"``, rewarded with the negative of the hunters'
team reward); each ``step`` is one decision slot of the same world ``uwhunt record`` runs
(acoustic delays, losses, collisions and disturbances included); otherwise the target follows
its configured policy.

- Observations: each UUV's delay-aware observation, the one the DQN of the paper's Algorithm 1
  sees (its own state and its beliefs of the others with their ages, scaled by the sensing
  radius, the top speed and the age scale), as float32. The bounds are (-inf, inf): the values
  are scaled to about [-2, 2] but not clipped, since a belief can be far off.
- Actions: ``Discrete(15)``, the DQN's (3 accelerations x 5 turns); with
  ``policy.external_actions = "continuous"``, ``Box(-1, 1, (2,), float32)``: (acceleration,
  turn), scaled by the vehicle's ``max_accel_mps2`` and ``turn_range_rad`` (the discrete
  actions are 15 of its points). An action outside the box is refused (``ValueError``), not
  clipped: wrap the environment in ``ClipAction`` for a policy whose actions can leave it.
- Rewards: the shaped per-slot reward (SPEC 10), each UUV's own with
  ``reward.individual_progress``.
- An episode ends ``terminated`` by capture, escape or collision, ``truncated`` by the slot
  limit; ``infos[agent]["outcome"]`` names it.
- ``read(path, channel="/sim/step")`` and ``read_training(path)`` return a recording's
  messages as a pandas DataFrame.
- ``vector_env(num_envs, ...)`` and ``multiagent_vector_env(num_envs, ...)``: many worlds as
  one Gymnasium ``VectorEnv``, stepped in Rust on threads (``UwhuntVectorEnv``).
- ``evaluate(policy, record_to, episodes, seed)``: a Python policy plays ``uwhunt eval``'s
  episodes of a seed, recorded (``uwhunt replay`` verifies the file).
- ``reset(seed=s)`` starts episode 0 of seed ``s``'s run and ``reset()`` the run's next
  episode, so the k-th episode after ``reset(seed=s)`` is episode k of
  ``uwhunt record --seed s`` (with hunters that draw nothing from the episode's policy stream,
  as greedy ones; the target's draws are the same). Nothing is drawn from entropy: a fresh
  environment's first ``reset()`` without a seed is episode 0 of the config's ``run.seed``, so
  copies of an environment (a vectorised one) need their own seeds.
"""

from __future__ import annotations

import json
import numbers
import os
import warnings
from typing import Any, Callable, Dict, Mapping, Optional, Union

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from ._uwhunt import NUM_ACTIONS, PROGRAM_VERSION, Env, Reader, VecEnv

__all__ = [
    "parallel_env",
    "gym_env",
    "vector_env",
    "multiagent_vector_env",
    "UwhuntParallelEnv",
    "SharedPolicyEnv",
    "UwhuntVectorEnv",
    "UwhuntMultiAgentVectorEnv",
    "RecordingClosedEarly",
    "STATE_FIELDS",
    "Env",
    "Reader",
    "read",
    "read_training",
    "evaluate",
    "NUM_ACTIONS",
    "PROGRAM_VERSION",
]
__version__ = PROGRAM_VERSION


def _toml(key: str, value: Any) -> str:
    """A Python value as a TOML value (numpy scalars included; strings quoted)."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        return repr(float(value))
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(key, v) for v in value) + "]"
    raise TypeError(f"override {key}: {type(value).__name__} is not a TOML value")


def _overrides(values: Mapping[str, Any], prefix: str = "") -> list:
    """``--set`` overrides (``key=value``) of a mapping; nested mappings give dotted keys."""
    out = []
    for k, v in values.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out += _overrides(v, key + ".")
        else:
            out.append(f"{key}={_toml(key, v)}")
    return out


class UwhuntParallelEnv(ParallelEnv):
    """The PettingZoo environment (see the module's documentation)."""

    metadata = {"name": "uwhunt_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(
        self,
        config: Optional[Union[str, os.PathLike]] = None,
        overrides: Optional[Mapping[str, Any]] = None,
        render_mode: Optional[str] = None,
        record_to: Optional[Union[str, os.PathLike]] = None,
    ):
        text = ""
        if config is not None:
            with open(config, encoding="utf-8") as f:
                text = f.read()
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r}: uwhunt renders through Rerun (uwhunt export), not here")
        path = None if record_to is None else os.fspath(record_to)
        self._env = Env(text, _overrides(overrides or {}), path)
        self.render_mode = None
        self.possible_agents = [f"uuv_{i}" for i in range(self._env.num_uuvs)]
        if self._env.external_target:
            self.possible_agents.append("target")
        self.agents: list = []
        n = self._env.observation_len
        self._observation_space = spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float32)
        self._continuous = self._env.external_actions == "continuous"
        if self._continuous:
            self._action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        else:
            self._action_space = spaces.Discrete(NUM_ACTIONS)
        self._observation_spaces = {a: self._observation_space for a in self.possible_agents}
        self._action_spaces = {a: self._action_space for a in self.possible_agents}

    @property
    def observation_spaces(self) -> Dict[str, spaces.Space]:
        return self._observation_spaces

    @property
    def action_spaces(self) -> Dict[str, spaces.Space]:
        return self._action_spaces

    def observation_space(self, agent: str) -> spaces.Space:
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self._action_spaces[agent]

    @property
    def config_toml(self) -> str:
        """The full config in canonical TOML."""
        return self._env.config_toml

    def _obs(self, observations) -> Dict[str, np.ndarray]:
        return {
            a: np.asarray(o, dtype=np.float32) for a, o in zip(self.possible_agents, observations)
        }

    def reset(self, seed: Optional[int] = None, options: Optional[dict] = None):
        observations = self._env.reset(seed)
        self.agents = list(self.possible_agents)
        return self._obs(observations), {a: {} for a in self.agents}

    def step(self, actions: Mapping[str, Any]):
        if not self.agents:
            raise RuntimeError("step after the episode ended: call reset")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"no action for {', '.join(missing)}")
        if self._continuous:
            pairs = [_pair(a, actions[a]) for a in self.agents]
            observations, rewards, terminated, truncated, outcome = self._env.step_continuous(pairs)
        else:
            acts = [int(actions[a]) for a in self.agents]
            observations, rewards, terminated, truncated, outcome = self._env.step(acts)
        agents = self.agents
        obs = self._obs(observations)
        rew = {a: float(r) for a, r in zip(agents, rewards)}
        terms = {a: bool(terminated) for a in agents}
        truncs = {a: bool(truncated) for a in agents}
        infos = {a: ({"outcome": outcome} if outcome is not None else {}) for a in agents}
        if terminated or truncated:
            self.agents = []
        return obs, rew, terms, truncs, infos

    def render(self):
        return None

    def close(self):
        """Ends the recording, if there is one: the file holds every complete episode, as the
        run of that many (its config says ``run.episodes = k``; ``uwhunt replay`` verifies it).
        An episode cut off in the middle is not written, and a ``RecordingClosedEarly``
        warning says so; later resets raise ``RuntimeError``. Called again, or without a
        recording, it does nothing. Garbage collection and ``with`` blocks close too."""
        env = getattr(self, "_env", None)
        if env is None:
            return
        closed = env.close_recording()
        if closed is None:
            return
        path, episodes, planned, cut_off = closed
        if episodes < planned:
            what = f"{path}: closed after {episodes} of run.episodes = {planned} episodes"
            if episodes == 0:
                what += "; no episode was complete, so no file was written"
            else:
                what += f"; the recording holds those {episodes} (its config says run.episodes = {episodes})"
            if cut_off is not None:
                what += f"; episode {cut_off[0]}, cut off after {cut_off[1]} slots, is not written"
            warnings.warn(what, RecordingClosedEarly, stacklevel=2)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass


class RecordingClosedEarly(UserWarning):
    """A recording closed before its run's last episode: it holds the complete episodes."""


def _pair(agent: str, action: Any):
    """A continuous action as the (acceleration, turn) pair of floats the Rust side takes
    (float32 to float64 is exact)."""
    v = np.asarray(action, dtype=np.float64).reshape(-1)
    if v.shape != (2,):
        raise ValueError(f"action of {agent}: {v.size} values, not (acceleration, turn)")
    return (float(v[0]), float(v[1]))


def _stack(agents, obs: Dict[str, np.ndarray]) -> np.ndarray:
    """The agents' observations stacked, (M, n) float32: the shared policy's input."""
    return np.stack([obs[a] for a in agents]).astype(np.float32)


def _joint_actions(agents, continuous: bool, action) -> Dict[str, Any]:
    """One action per agent from the shared policy's joint action ((M,) discrete, (M, 2)
    continuous), refused with its shape when it is not one per agent."""
    if continuous:
        rows = np.asarray(action, dtype=np.float64)
        if rows.shape != (len(agents), 2):
            raise ValueError(f"actions of shape {rows.shape} for {len(agents)} UUVs: ({len(agents)}, 2)")
        return {a: row for a, row in zip(agents, rows)}
    flat = np.asarray(action).reshape(-1)
    if flat.shape != (len(agents),):
        raise ValueError(f"{flat.size} actions for {len(agents)} UUVs: one per UUV")
    return {a: int(x) for a, x in zip(agents, flat)}


class SharedPolicyEnv(gymnasium.Env):
    """One policy for every UUV, as a single-agent Gymnasium environment (Stable-Baselines3 and
    the like): the observation stacks the UUVs' (shape (M, n), float32), the action is one
    DQN action per UUV (``MultiDiscrete([15] * M)``; with ``policy.external_actions =
    "continuous"`` a ``Box(-1, 1, (M, 2), float32)``, a row per UUV), the reward the mean of the
    UUVs' (the team's reward). Seeds as in the ``ParallelEnv``."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        config: Optional[Union[str, os.PathLike]] = None,
        overrides: Optional[Mapping[str, Any]] = None,
        render_mode: Optional[str] = None,
    ):
        self._par = UwhuntParallelEnv(config=config, overrides=overrides, render_mode=render_mode)
        if "target" in self._par.possible_agents:
            raise ValueError(
                'policy.target = "external" makes the target an agent of its own: use parallel_env'
            )
        m = len(self._par.possible_agents)
        n = self._par._env.observation_len
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(m, n), dtype=np.float32)
        if self._par._continuous:
            self.action_space = spaces.Box(-1.0, 1.0, shape=(m, 2), dtype=np.float32)
        else:
            self.action_space = spaces.MultiDiscrete([NUM_ACTIONS] * m)
        self.render_mode = None

    def _stack(self, obs: Dict[str, np.ndarray]) -> np.ndarray:
        return _stack(self._par.possible_agents, obs)

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        obs, _ = self._par.reset(seed=seed)
        return self._stack(obs), {}

    def step(self, action):
        agents = self._par.possible_agents
        obs, rewards, terms, truncs, infos = self._par.step(_joint_actions(agents, self._par._continuous, action))
        reward = float(np.mean([rewards[a] for a in agents]))
        return self._stack(obs), reward, terms[agents[0]], truncs[agents[0]], infos[agents[0]]


def evaluate(
    policy: Callable[[np.ndarray], Any],
    record_to: Union[str, os.PathLike],
    episodes: int = 200,
    seed: int = 1,
    config: Optional[Union[str, os.PathLike]] = None,
    overrides: Optional[Mapping[str, Any]] = None,
) -> Dict[str, Any]:
    """Plays episodes 0 .. ``episodes - 1`` of ``seed`` (``uwhunt eval --seed SEED --episodes
    EPISODES`` plays the same ones) with a Python policy for every UUV and records them to
    ``record_to``, an ordinary recording that ``uwhunt replay`` verifies and ``uwhunt info``
    summarises. ``policy(obs)`` takes the stacked observations, ``(M, n)`` float32 as
    ``gym_env`` gives them, and returns one action per UUV (``(M,)`` discrete, or ``(M, 2)``
    with continuous actions). Returns the outcome counts (``capture``, ``escape``,
    ``collision``, ``timeout``), ``episodes``, ``capture_rate`` and ``mean_capture_slots``
    (over the captures; ``None`` without one), read back from the recording's
    ``/episode/end`` messages (what ``uwhunt info`` counts)."""
    env = parallel_env(config=config, overrides={**(overrides or {}), "run.episodes": int(episodes)}, record_to=record_to)
    if "target" in env.possible_agents:
        raise ValueError('policy.target = "external": evaluate drives the hunters only')
    agents = env.possible_agents
    with env:
        for e in range(int(episodes)):
            obs, _ = env.reset(seed=int(seed) if e == 0 else None)
            while env.agents:
                action = policy(_stack(agents, obs))
                obs, _, _, _, _ = env.step(_joint_actions(agents, env._continuous, action))
    # Counted from the recording's /episode/end messages, as `uwhunt info` counts them.
    counts = {"capture": 0, "escape": 0, "collision": 0, "timeout": 0}
    capture_slots = []
    with Reader(os.fspath(record_to), "/episode/end") as ends:
        for end in ends:
            counts[end["outcome"]] += 1
            if end["outcome"] == "capture":
                capture_slots.append(end["slots"])
    n = max(int(episodes), 1)
    return {
        "episodes": int(episodes),
        "seed": int(seed),
        **counts,
        "capture_rate": counts["capture"] / n,
        "mean_capture_slots": float(np.mean(capture_slots)) if capture_slots else None,
        "recording": os.fspath(record_to),
    }


def _flatten(value: Any, prefix: str, row: Dict[str, Any]) -> None:
    """Nested maps and arrays as dotted columns: ``uuvs.0.x_m``."""
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(v, f"{prefix}{k}.", row)
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _flatten(v, f"{prefix}{i}.", row)
    else:
        row[prefix[:-1]] = value


def read(path: Union[str, os.PathLike], channel: str = "/sim/step"):
    """A recording's messages on ``channel`` as a pandas DataFrame, one row per message,
    nested fields flattened to columns (``vehicles.0.x_m``, ``commands.2.dpsi_rad``). The file
    is streamed with the Rust reader's checks: a file that is not an MCAP file, not uwhunt's,
    or damaged raises ``ValueError`` saying what and where."""
    import pandas as pd

    rows = []
    with Reader(os.fspath(path), channel) as messages:
        for message in messages:
            row: Dict[str, Any] = {}
            _flatten(message, "", row)
            rows.append(row)
    return pd.DataFrame(rows)


def read_training(path: Union[str, os.PathLike]):
    """A training recording's episodes (``/train/episode``) as a DataFrame (see ``read``);
    a recording of a run (not of a training) raises ``ValueError``."""
    with Reader(os.fspath(path), "/train/episode") as r:
        if not r.run_start.get("training", False):
            raise ValueError(f"{os.fspath(path)}: a recording of a run, not of a training (uwhunt train)")
    return read(path, "/train/episode")


class UwhuntVectorEnv(gymnasium.vector.VectorEnv):
    """``num_envs`` worlds of the shared-policy view as one Gymnasium ``VectorEnv``, stepped in
    Rust on ``threads`` threads with the GIL released (``None``: one per 32 worlds, at most one
    per core). Observations
    ``(num_envs, M, n)`` float32; actions ``(num_envs, M)`` of ``Discrete(15)`` (with
    ``policy.external_actions = "continuous"``, ``(num_envs, M, 2)`` in [-1, 1]); rewards the
    team's (the mean of the UUVs'); ``infos["outcome"]`` (masked by ``infos["_outcome"]``) where
    an episode ended. ``reset(seed=s)`` seeds world k with ``s + k``, so world k replays the
    single environment seeded ``s + k``. Autoreset is Gymnasium's ``NEXT_STEP`` by default: the
    step after a world's episode ended starts its next episode (its actions ignored, reward 0).
    With ``autoreset_mode=AutoresetMode.SAME_STEP`` (or ``"same_step"``; what Stable-Baselines3's
    vectorised environments do) the step that ends an episode returns the next episode's first
    observation, and, as Gymnasium's ``SyncVectorEnv`` in that mode, the ended one's last in
    ``infos["final_obs"]`` (an object array, ``None`` elsewhere) and its outcome in
    ``infos["final_info"]["outcome"]``, each with its ``_`` mask. The arrays are the same bits
    at any thread count."""

    metadata = {"autoreset_mode": gymnasium.vector.AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int,
        config: Optional[Union[str, os.PathLike]] = None,
        overrides: Optional[Mapping[str, Any]] = None,
        threads: Optional[int] = None,
        autoreset_mode: Union[str, gymnasium.vector.AutoresetMode] = gymnasium.vector.AutoresetMode.NEXT_STEP,
    ):
        text = ""
        if config is not None:
            with open(config, encoding="utf-8") as f:
                text = f.read()
        Mode = gymnasium.vector.AutoresetMode
        modes = {"next_step": Mode.NEXT_STEP, "same_step": Mode.SAME_STEP}
        name = {Mode.NEXT_STEP: "next_step", Mode.SAME_STEP: "same_step"}.get(autoreset_mode, autoreset_mode)
        if name not in modes:
            raise ValueError(
                f"autoreset_mode {autoreset_mode!r}: NEXT_STEP or SAME_STEP (or 'next_step', 'same_step'); not DISABLED"
            )
        self._same_step = name == "same_step"
        self.metadata = {**type(self).metadata, "autoreset_mode": modes[name]}
        self._v = VecEnv(text, _overrides(overrides or {}), int(num_envs), int(threads or 0), name)
        self.num_envs = self._v.num_envs
        self.render_mode = None
        m, n = self._v.num_uuvs, self._v.observation_len
        self._shape = (self.num_envs, m, n)
        self._continuous = self._v.external_actions == "continuous"
        self.single_observation_space = spaces.Box(-np.inf, np.inf, shape=(m, n), dtype=np.float32)
        if self._continuous:
            self.single_action_space = spaces.Box(-1.0, 1.0, shape=(m, 2), dtype=np.float32)
        else:
            self.single_action_space = spaces.MultiDiscrete([NUM_ACTIONS] * m)
        self.observation_space = gymnasium.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, self.num_envs)

    def reset(self, seed: Optional[int] = None, options: Optional[dict] = None):
        if isinstance(seed, (list, tuple)):
            raise ValueError("one seed for the vector: world k is seeded seed + k")
        obs_b, states_b = self._v.reset(seed)
        obs = np.frombuffer(obs_b, dtype="<f4").reshape(self._shape)
        return obs, self._reset_infos(states_b)

    def _reset_infos(self, states_b) -> Dict[str, Any]:
        return {}

    # The native side hands back a new writable bytearray per array and step, which numpy wraps
    # without a copy: every step's arrays are new, as Gymnasium's own vector environments give.
    def step(self, actions):
        m = self._shape[1]
        if self._continuous:
            a = np.asarray(actions, dtype=np.float64)
            if a.shape != (self.num_envs, m, 2):
                raise ValueError(f"actions of shape {a.shape}, not {(self.num_envs, m, 2)}")
            out = self._v.step_continuous(a.astype("<f8").tobytes())
        else:
            a = np.asarray(actions)
            if a.shape != (self.num_envs, m):
                raise ValueError(f"actions of shape {a.shape}, not {(self.num_envs, m)}")
            if a.min(initial=0) < 0:
                raise ValueError("an action is negative: 0 to 14")
            out = self._v.step(a.astype("<u4").tobytes())
        obs_b, rew_b, term_b, trunc_b, outcomes, uuv_rew_b, states_b, finals_b = out
        obs = np.frombuffer(obs_b, dtype="<f4").reshape(self._shape)
        rewards = self._rewards(rew_b, uuv_rew_b)
        terminated = np.frombuffer(term_b, dtype=np.uint8).astype(bool)
        truncated = np.frombuffer(trunc_b, dtype=np.uint8).astype(bool)
        infos: Dict[str, Any] = {}
        mask = terminated | truncated
        if mask.any():
            outcome = np.array([o if o is not None else "" for o in outcomes], dtype=object)
            if self._same_step:
                finals = np.frombuffer(finals_b, dtype="<f4").reshape(self._shape)
                final_obs = np.full(self.num_envs, None, dtype=object)
                for k in np.flatnonzero(mask):
                    final_obs[k] = finals[k]
                infos["final_obs"], infos["_final_obs"] = final_obs, mask
                infos["final_info"] = {"outcome": outcome, "_outcome": mask}
                infos["_final_info"] = mask
            else:
                infos["outcome"], infos["_outcome"] = outcome, mask
        infos.update(self._reset_infos(states_b))
        return obs, rewards, terminated, truncated, infos

    def _rewards(self, rew_b, uuv_rew_b):
        return np.frombuffer(rew_b, dtype="<f8")

    def close_extras(self, **kwargs):
        pass


class UwhuntMultiAgentVectorEnv(UwhuntVectorEnv):
    """The same worlds for MAPPO/IPPO-style code: rewards per agent, ``(num_envs, M)`` (each
    UUV's own; the same for all unless ``reward.individual_progress``), and
    ``infos["state"]``, ``(num_envs, state_len)`` float32: every vehicle's **true** state
    (``STATE_FIELDS`` of the UUVs, then the target), which no agent observes (each sees its
    delayed beliefs): the global state a centralised critic may take. ``state_space`` is its
    batched space. Observations, actions, seeds and autoreset as in ``UwhuntVectorEnv``."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        n = self._v.state_len
        self.single_state_space = spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float32)
        self.state_space = gymnasium.vector.utils.batch_space(self.single_state_space, self.num_envs)

    def _reset_infos(self, states_b) -> Dict[str, Any]:
        return {"state": np.frombuffer(states_b, dtype="<f4").reshape(self.num_envs, -1)}

    def _rewards(self, rew_b, uuv_rew_b):
        return np.frombuffer(uuv_rew_b, dtype="<f8").reshape(self.num_envs, -1)


STATE_FIELDS = ("x_m", "y_m", "psi_rad", "u_mps", "v_mps", "r_radps")


def vector_env(
    num_envs: int,
    config: Optional[Union[str, os.PathLike]] = None,
    overrides: Optional[Mapping[str, Any]] = None,
    threads: Optional[int] = None,
    autoreset_mode: Union[str, gymnasium.vector.AutoresetMode] = gymnasium.vector.AutoresetMode.NEXT_STEP,
) -> UwhuntVectorEnv:
    """``num_envs`` worlds as one Gymnasium ``VectorEnv`` (see ``UwhuntVectorEnv``)."""
    return UwhuntVectorEnv(num_envs, config=config, overrides=overrides, threads=threads, autoreset_mode=autoreset_mode)


def multiagent_vector_env(
    num_envs: int,
    config: Optional[Union[str, os.PathLike]] = None,
    overrides: Optional[Mapping[str, Any]] = None,
    threads: Optional[int] = None,
    autoreset_mode: Union[str, gymnasium.vector.AutoresetMode] = gymnasium.vector.AutoresetMode.NEXT_STEP,
) -> UwhuntMultiAgentVectorEnv:
    """``num_envs`` worlds with per-agent rewards and the global (true) state (see
    ``UwhuntMultiAgentVectorEnv``)."""
    return UwhuntMultiAgentVectorEnv(
        num_envs, config=config, overrides=overrides, threads=threads, autoreset_mode=autoreset_mode
    )


def gym_env(
    config: Optional[Union[str, os.PathLike]] = None,
    overrides: Optional[Mapping[str, Any]] = None,
    render_mode: Optional[str] = None,
) -> SharedPolicyEnv:
    """The single-agent Gymnasium environment of the shared-policy case (see
    ``SharedPolicyEnv``)."""
    return SharedPolicyEnv(config=config, overrides=overrides, render_mode=render_mode)


def parallel_env(
    config: Optional[Union[str, os.PathLike]] = None,
    overrides: Optional[Mapping[str, Any]] = None,
    render_mode: Optional[str] = None,
    record_to: Optional[Union[str, os.PathLike]] = None,
) -> UwhuntParallelEnv:
    """The PettingZoo environment of a config file (the built-in paper scenario when none)
    with ``overrides`` such as ``{"delay.model": "fixed", "scenario.num_uuvs": 4}``."""
    return UwhuntParallelEnv(
        config=config, overrides=overrides, render_mode=render_mode, record_to=record_to
    )
