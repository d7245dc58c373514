"""The Python package against the ecosystem's own conformance tests (PettingZoo's
parallel_api_test and parallel_seed_test) and against the Rust side, bit for bit."""

import struct

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test, parallel_seed_test

import uwhunt

# The Rust test `experiment::env::tests::a_pinned_action_sequence_gives_pinned_bits` pins the
# same digest of the same action sequence: both sides step the same world bit for bit.
PINNED_PLAY_DIGEST = 0x8BA07467D25789E2
# ... and of its continuous sequence (`play_continuous`).
PINNED_CONTINUOUS_DIGEST = 0xA1E8C7F86060C1E0
# The Rust test `experiment::vector::tests::a_pinned_action_sequence_gives_pinned_bits` pins the
# digest of the same vector run (8 worlds, 2 threads, seed 40, 70 steps).
PINNED_VECTOR_DIGEST = 0x06863D463BC2115D


def fnv1a64(data: bytes) -> int:
    h = 0xCBF29CE484222325
    for b in data:
        h ^= b
        h = (h * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


def small_env():
    return uwhunt.parallel_env(overrides={"scenario.max_slots": 40})


def test_pettingzoo_parallel_api():
    parallel_api_test(small_env(), num_cycles=200)


def test_pettingzoo_parallel_seed():
    parallel_seed_test(small_env, num_cycles=200)


def target_env(**kw):
    return uwhunt.parallel_env(
        overrides={"scenario.max_slots": 40, "policy.target": "external"}, **kw
    )


def test_an_external_target_is_an_agent_and_passes_the_conformance_tests(tmp_path):
    import subprocess

    parallel_api_test(target_env(), num_cycles=200)
    parallel_seed_test(target_env, num_cycles=200)
    env = target_env()
    obs, _ = env.reset(seed=2)
    assert env.agents == ["uuv_0", "uuv_1", "uuv_2", "target"]
    assert obs["target"].shape == obs["uuv_0"].shape
    _, rewards, _, _, _ = env.step({a: 7 for a in env.agents})
    # The target's reward is the negative of the hunters' team reward, their rewards' mean.
    team = np.mean([rewards[f"uuv_{i}"] for i in range(3)])
    assert rewards["target"] == pytest.approx(-team, abs=1e-12)
    # Recorded and replayed like the hunters.
    path = tmp_path / "target.mcap"
    rec = uwhunt.parallel_env(
        overrides={"scenario.max_slots": 40, "policy.target": "external", "run.episodes": 1},
        record_to=path,
    )
    rng = np.random.default_rng(9)
    rec.reset(seed=4)
    while rec.agents:
        rec.step({a: int(rng.integers(15)) for a in rec.agents})
    done = subprocess.run([uwhunt_binary(), "replay", str(path)], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    with pytest.raises(ValueError, match="parallel_env"):
        uwhunt.gym_env(overrides={"policy.target": "external"})


def test_gymnasium_check_env_on_the_shared_policy_wrapper():
    env = uwhunt.gym_env(overrides={"scenario.max_slots": 40})
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=3)
    assert obs.shape == (3, env.observation_space.shape[1])
    done = False
    while not done:
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        done = terminated or truncated
    assert info["outcome"] in ("capture", "escape", "collision", "timeout")


def play_digest(env, action):
    """The Rust tests' digest: every observation's f32 bits and every reward's f64 bits."""
    obs, _ = env.reset(seed=5)
    data = bytearray()
    for k in range(10_000):
        for a in env.possible_agents:
            data += obs[a].astype("<f4").tobytes()
        actions = {a: action(k, i) for i, a in enumerate(env.possible_agents)}
        obs, rewards, terms, truncs, infos = env.step(actions)
        for a in env.possible_agents:
            data += struct.pack("<d", rewards[a])
        if any(terms.values()) or any(truncs.values()):
            assert infos["uuv_0"]["outcome"] in ("capture", "escape", "collision", "timeout")
            break
    return fnv1a64(bytes(data))


def test_the_same_actions_give_the_rust_sides_bits():
    digest = play_digest(small_env(), lambda k, i: (k * 7 + i * 3) % 15)
    assert digest == PINNED_PLAY_DIGEST, hex(digest)


def continuous_env(**kw):
    return uwhunt.parallel_env(
        overrides={"scenario.max_slots": 40, "policy.external_actions": "continuous"}, **kw
    )


def test_continuous_actions_give_the_rust_sides_bits_and_pass_the_conformance_tests():
    env = continuous_env()
    assert env.action_space("uuv_0") == gymnasium.spaces.Box(-1.0, 1.0, (2,), np.float32)
    parallel_api_test(continuous_env(), num_cycles=200)
    parallel_seed_test(continuous_env, num_cycles=200)
    # The Rust side's continuous sequence, as float32 arrays (exact).
    def action(k, i):
        return np.array(
            [((k * 3 + i) % 9) / 4.0 - 1.0, ((k * 5 + 2 * i) % 17) / 8.0 - 1.0], dtype=np.float32
        )

    digest = play_digest(continuous_env(), action)
    assert digest == PINNED_CONTINUOUS_DIGEST, hex(digest)
    # The discrete actions are grid points of the box: the same episode, bit for bit.
    grid = lambda k, i: [((k * 7 + i * 3) % 15) // 5 - 1.0, (((k * 7 + i * 3) % 15) % 5 - 2) / 2.0]
    assert play_digest(continuous_env(), grid) == PINNED_PLAY_DIGEST
    env.reset(seed=1)
    with pytest.raises(ValueError, match="outside the action space"):
        env.step({a: [1.5, 0.0] for a in env.agents})
    with pytest.raises(ValueError, match="not \\(acceleration, turn\\)"):
        env.step({a: [0.5] for a in env.agents})
    gym = uwhunt.gym_env(overrides={"scenario.max_slots": 40, "policy.external_actions": "continuous"})
    assert gym.action_space.shape == (3, 2)
    check_env(gym, skip_render_check=True)


def test_a_continuous_recording_replays_with_exit_0(tmp_path):
    import subprocess

    path = tmp_path / "continuous.mcap"
    env = uwhunt.parallel_env(
        overrides={
            "scenario.max_slots": 40,
            "policy.external_actions": "continuous",
            "run.episodes": 1,
        },
        record_to=path,
    )
    env.reset(seed=4)
    while env.agents:
        env.step({a: env.action_space(a).sample() for a in env.agents})
    done = subprocess.run([uwhunt_binary(), "replay", str(path)], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    assert 'external_actions = "continuous"' in uwhunt.Reader(str(path)).run_start["config_toml"]


def test_spaces_and_observations():
    env = small_env()
    obs, infos = env.reset(seed=1)
    assert env.agents == env.possible_agents == ["uuv_0", "uuv_1", "uuv_2"]
    for a in env.agents:
        assert obs[a].dtype == np.float32
        assert env.observation_space(a).contains(obs[a])
        assert env.action_space(a).n == 15


def test_bad_input_is_refused_with_the_reason():
    with pytest.raises(ValueError, match="scenario.num_uuvs"):
        uwhunt.parallel_env(overrides={"scenario.num_uuvs": 1})
    env = small_env()
    env.reset(seed=1)
    with pytest.raises(ValueError, match="out of range"):
        env.step({a: 15 for a in env.agents})
    with pytest.raises(ValueError, match="no action for uuv_2"):
        env.step({"uuv_0": 0, "uuv_1": 0})


def golden(name):
    import pathlib

    return pathlib.Path(__file__).resolve().parents[2] / "recordings" / f"{name}.mcap"


def test_read_returns_a_dataframe_of_a_channel():
    steps = uwhunt.read(golden("acoustic-disturbed"))
    ends = uwhunt.read(golden("acoustic-disturbed"), "/episode/end")
    assert len(steps) > 10 and len(ends) >= 1
    assert {"episode", "slot", "vehicles.0.x_m", "commands.0.dpsi_rad", "reward"} <= set(steps.columns)
    # Each episode's slots, in order, as the episode ends count them.
    for _, end in ends.iterrows():
        slots = steps[steps.episode == end.episode].slot.tolist()
        assert slots == list(range(end.slots))
    start = uwhunt.Reader(str(golden("acoustic-disturbed"))).run_start
    assert start["program"] == "uwhunt" and "config_toml" in start


def test_read_refuses_a_foreign_a_truncated_and_an_unknown_channel(tmp_path):
    foreign = tmp_path / "foreign.mcap"
    foreign.write_bytes(b"not an mcap file at all")
    with pytest.raises(ValueError, match="not an MCAP file"):
        uwhunt.read(foreign)
    data = golden("none").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="damaged"):
        uwhunt.read(cut)
    with pytest.raises(ValueError, match="not a uwhunt channel"):
        uwhunt.read(golden("none"), "/no/such")


def test_overrides_take_numpy_values_nested_keys_and_strings():
    env = uwhunt.parallel_env(
        overrides={
            "scenario": {"max_slots": np.int64(30)},
            "disturbance.tau_max_n": np.float64(2.5),
            "disturbance.current": np.bool_(True),
            "policy.target": "flee",
        },
        render_mode=None,
    )
    toml = env.config_toml
    for line in ("max_slots = 30", "tau_max_n = 2.5", "current = true", 'target = "flee"'):
        assert line in toml, line
    env.reset(seed=77)
    assert "seed = 77" in env.config_toml
    with pytest.raises(ValueError, match="render_mode"):
        uwhunt.parallel_env(render_mode="human")


def test_readers_name_a_missing_file_and_a_run_read_as_training():
    with pytest.raises(FileNotFoundError):
        uwhunt.read("/no/such/file.mcap")
    with pytest.raises(ValueError, match="not of a training"):
        uwhunt.read_training(golden("none"))
    with uwhunt.Reader(str(golden("none")), "/episode/end") as r:
        assert len(list(r)) >= 1
    with pytest.raises(ValueError, match="closed"):
        next(r)


def uwhunt_binary():
    import os
    import pathlib

    if os.environ.get("UWHUNT_BIN"):
        return os.environ["UWHUNT_BIN"]
    root = pathlib.Path(__file__).resolve().parents[2]
    for build in ("release", "debug"):
        b = root / "target" / build / "uwhunt"
        if b.exists():
            return str(b)
    raise AssertionError("no uwhunt binary: build it (cargo build) or set UWHUNT_BIN")


def test_a_python_driven_recording_replays_with_exit_0(tmp_path):
    import subprocess

    path = tmp_path / "driven.mcap"
    env = uwhunt.parallel_env(
        overrides={"run.episodes": 2, "scenario.max_slots": 60, "disturbance.tau_max_n": 10.0},
        record_to=path,
    )
    rng = np.random.default_rng(4)
    for e in range(2):
        env.reset(seed=21 if e == 0 else None)
        assert not path.exists(), "the file appears when the last episode ends"
        while env.agents:
            env.step({a: int(rng.integers(15)) for a in env.agents})
    assert path.exists()
    with pytest.raises(RuntimeError, match="complete"):
        env.reset()
    done = subprocess.run([uwhunt_binary(), "replay", str(path)], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "identical" in done.stdout
    steps = uwhunt.read(path)
    assert sorted(set(steps.episode)) == [0, 1]


def _play(env, rng, episodes, seed=None):
    """Plays `episodes` whole episodes with random actions (the first reset seeded)."""
    for e in range(episodes):
        env.reset(seed=seed if e == 0 else None)
        while env.agents:
            env.step({a: int(rng.integers(15)) for a in env.agents})


def _replays_with(path, episodes):
    """`uwhunt replay` verifies the file (exit 0), and it holds exactly `episodes` episodes,
    its config saying so."""
    import subprocess

    done = subprocess.run([uwhunt_binary(), "replay", str(path)], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    assert sorted(set(uwhunt.read(path).episode)) == list(range(episodes))
    run_start = uwhunt.Reader(str(path)).run_start
    assert run_start["episodes"] == episodes
    assert f"episodes = {episodes}\n" in run_start["config_toml"]


OVERRIDES = {"run.episodes": 10, "scenario.max_slots": 40}


def test_close_after_3_of_10_episodes_keeps_those_3(tmp_path):
    path = tmp_path / "closed.mcap"
    env = uwhunt.parallel_env(overrides=OVERRIDES, record_to=path)
    rng = np.random.default_rng(1)
    _play(env, rng, 3, seed=7)
    # A fourth episode cut off after two slots: not written, and the warning says so.
    env.reset()
    for _ in range(2):
        env.step({a: int(rng.integers(15)) for a in env.agents})
    assert not path.exists()
    with pytest.warns(uwhunt.RecordingClosedEarly, match=r"closed after 3 of run.episodes = 10.*episode 3, cut off after 2 slots"):
        env.close()
    _replays_with(path, 3)
    # A reset after the recording ends is refused: a recording holds one run.
    with pytest.raises(RuntimeError, match="complete: it holds its 3 episodes"):
        env.reset()
    env.close()  # again: nothing


def test_an_exception_after_2_episodes_keeps_those_2(tmp_path):
    path = tmp_path / "raised.mcap"
    rng = np.random.default_rng(2)
    with pytest.warns(uwhunt.RecordingClosedEarly, match="closed after 2 of"):
        with pytest.raises(ZeroDivisionError):
            with uwhunt.parallel_env(overrides=OVERRIDES, record_to=path) as env:
                _play(env, rng, 2, seed=8)
                env.reset()
                env.step({a: 0 for a in env.agents})
                1 / 0
    _replays_with(path, 2)


def test_garbage_collection_keeps_the_complete_episodes(tmp_path):
    import gc

    path = tmp_path / "collected.mcap"

    def run():
        env = uwhunt.parallel_env(overrides=OVERRIDES, record_to=path)
        _play(env, np.random.default_rng(3), 4, seed=9)

    with pytest.warns(uwhunt.RecordingClosedEarly, match="closed after 4 of"):
        run()
        gc.collect()
    _replays_with(path, 4)


def test_the_kept_episodes_are_the_full_runs_first_ones(tmp_path):
    """Closed early after 2 episodes, the recording is the one a run of 2 episodes records,
    byte for byte."""
    rng_a, rng_b = np.random.default_rng(5), np.random.default_rng(5)
    short, full = tmp_path / "short.mcap", tmp_path / "full.mcap"
    env = uwhunt.parallel_env(overrides=OVERRIDES, record_to=short)
    _play(env, rng_a, 2, seed=11)
    with pytest.warns(uwhunt.RecordingClosedEarly):
        env.close()
    env = uwhunt.parallel_env(overrides={**OVERRIDES, "run.episodes": 2}, record_to=full)
    _play(env, rng_b, 2, seed=11)
    assert full.exists()
    assert short.read_bytes() == full.read_bytes()


VEC = {"scenario.max_slots": 30}


def _vector_run(threads, num_envs=8, steps=70):
    env = uwhunt.vector_env(num_envs, overrides=VEC, threads=threads)
    obs, _ = env.reset(seed=40)
    m = obs.shape[1]
    out = [obs.copy()]
    for t in range(steps):
        a = (np.arange(num_envs * m).reshape(num_envs, m) * 7 + t * 3) % 15
        obs, rew, term, trunc, infos = env.step(a)
        out += [obs.copy(), rew.copy(), term.copy(), trunc.copy()]
    return out


def test_the_vector_is_the_same_at_1_and_2_threads_and_world_k_is_the_single_env_seeded_s_plus_k():
    one, two = _vector_run(1), _vector_run(2)
    assert all(np.array_equal(a, b) for a, b in zip(one, two))
    env = uwhunt.vector_env(8, overrides=VEC, threads=2)
    assert env.observation_space.shape == (8, 3, env.single_observation_space.shape[1])
    assert env.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.NEXT_STEP
    # World 3 against the single shared-policy environment seeded 43, with NEXT_STEP autoreset.
    single = uwhunt.gym_env(overrides=VEC)
    obs, _ = single.reset(seed=43)
    k, ended = 3, False
    assert np.array_equal(one[0][k], obs)
    for t in range(70):
        a = ((np.arange(8 * 3).reshape(8, 3) * 7 + t * 3) % 15)[k]
        vec_obs, vec_rew = one[1 + 4 * t][k], one[2 + 4 * t][k]
        if ended:
            obs, _ = single.reset()
            ended = False
            assert vec_rew == 0.0
        else:
            obs, rew, term, trunc, _ = single.step(a)
            assert vec_rew == rew
            ended = term or trunc
        assert np.array_equal(vec_obs, obs), t


def test_the_vector_gives_the_rust_sides_bits():
    data = bytearray()
    for k, a in enumerate(_vector_run(2)):
        if k == 0 or k % 4 == 1:
            data += a.astype("<f4").tobytes()
        elif k % 4 == 2:
            data += a.astype("<f8").tobytes()
        else:
            data += a.astype(np.uint8).tobytes()
    digest = fnv1a64(bytes(data))
    assert digest == PINNED_VECTOR_DIGEST, hex(digest)


def test_the_vector_refuses_bad_actions_and_reports_outcomes():
    env = uwhunt.vector_env(4, overrides=VEC, threads=1)
    env.reset(seed=1)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((4, 2), dtype=np.int64))
    bad = np.zeros((4, 3), dtype=np.int64)
    bad[2, 1] = 15
    with pytest.raises(ValueError, match="env 2"):
        env.step(bad)
    seen = set()
    for _ in range(60):
        _, _, term, trunc, infos = env.step(env.action_space.sample())
        if "outcome" in infos:
            assert list(infos["_outcome"]) == list(term | trunc)
            seen |= set(infos["outcome"][infos["_outcome"]])
    assert seen and seen <= {"capture", "escape", "collision", "timeout"}


def test_the_multiagent_vector_gives_per_agent_rewards_and_the_true_state():
    ma = uwhunt.multiagent_vector_env(4, overrides={**VEC, "reward.individual_progress": True}, threads=2)
    sh = uwhunt.vector_env(4, overrides={**VEC, "reward.individual_progress": True}, threads=1)
    obs, infos = ma.reset(seed=3)
    obs2, _ = sh.reset(seed=3)
    assert np.array_equal(obs, obs2)
    m = obs.shape[1]
    assert infos["state"].shape == (4, (m + 1) * len(uwhunt.STATE_FIELDS)) == ma.state_space.shape
    for t in range(40):
        a = ma.action_space.sample()
        obs, rew, term, trunc, infos = ma.step(a)
        obs2, rew2, *_ = sh.step(a)
        assert rew.shape == (4, m)
        assert np.allclose(rew.mean(axis=1), rew2, rtol=0, atol=1e-12)
        assert np.array_equal(obs, obs2)
        assert infos["state"].shape == (4, (m + 1) * 6)


@pytest.mark.parametrize("mode", [gymnasium.vector.AutoresetMode.NEXT_STEP, gymnasium.vector.AutoresetMode.SAME_STEP])
def test_the_vector_matches_gymnasiums_own_sync_vector_env_of_the_single_env(mode):
    """Gymnasium has no checker for vector environments; its own SyncVectorEnv over the single
    environment is the reference: the same spaces, metadata and, step by step, the same arrays
    and outcomes (and final observations in SAME_STEP mode), with the vector on 2 threads."""
    from gymnasium.utils.env_checker import data_equivalence

    ours = uwhunt.vector_env(8, overrides=VEC, threads=2, autoreset_mode=mode)
    ref = gymnasium.vector.SyncVectorEnv([lambda: uwhunt.gym_env(overrides=VEC)] * 8, autoreset_mode=mode)
    assert ours.metadata["autoreset_mode"] == ref.metadata["autoreset_mode"] == mode
    assert ours.observation_space == ref.observation_space
    assert ours.action_space == ref.action_space
    assert ours.single_observation_space == ref.single_observation_space
    assert ours.single_action_space == ref.single_action_space
    obs, _ = ours.reset(seed=40)
    obs_ref, _ = ref.reset(seed=40)
    assert data_equivalence(obs, obs_ref, exact=True) and ours.observation_space.contains(obs)
    ended = 0
    for t in range(70):
        a = (np.arange(24).reshape(8, 3) * 7 + t * 3) % 15
        o, r, te, tr, info = ours.step(a)
        o2, r2, te2, tr2, info2 = ref.step(a)
        for x, y in ((o, o2), (r, r2), (te, te2), (tr, tr2)):
            assert data_equivalence(x, y, exact=True), t
        assert ours.observation_space.contains(o)
        done = te | tr
        ended += int(done.sum())
        if mode == gymnasium.vector.AutoresetMode.SAME_STEP:
            where = info.get("final_info", {})
            for k in np.flatnonzero(done):
                assert np.array_equal(info["final_obs"][k], info2["final_obs"][k]), (t, k)
                assert where["outcome"][k] == info2["final_info"]["outcome"][k]
            assert list(info.get("_final_obs", np.zeros(8, bool))) == list(done)
        else:
            for k in np.flatnonzero(done):
                assert info["outcome"][k] == info2["outcome"][k], (t, k)
    assert ended >= 8
    with pytest.raises(ValueError, match="autoreset_mode"):
        uwhunt.vector_env(2, autoreset_mode="disabled")


def test_evaluate_records_episodes_that_replay_and_info_counts_the_same(tmp_path):
    import json
    import subprocess

    path = tmp_path / "eval.mcap"
    rng = np.random.default_rng(2)
    # A wide attack radius, so that random hunters capture too and the slot counts are checked.
    overrides = {"scenario.max_slots": 80, "scenario.attack_radius_m": 35.0}
    out = uwhunt.evaluate(lambda obs: rng.integers(15, size=obs.shape[0]), path, episodes=6, seed=9, overrides=overrides)
    assert out["episodes"] == 6 and sum(out[k] for k in ("capture", "escape", "collision", "timeout")) == 6
    done = subprocess.run([uwhunt_binary(), "replay", str(path)], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    info = json.loads(subprocess.run([uwhunt_binary(), "info", "--json", str(path)], capture_output=True, text=True, check=True).stdout)
    assert info["run"]["seed"] == 9 and info["run"]["episodes_complete"] == 6
    assert {k: v for k, v in out.items() if k in ("capture", "escape", "collision", "timeout") and v} == info["run"]["outcomes"]
    ends = uwhunt.read(path, "/episode/end")
    assert list(ends.outcome) and len(ends) == 6
    caps = ends[ends.outcome == "capture"].slots
    assert out["capture"] and out["mean_capture_slots"] == float(caps.mean())


def test_every_step_gives_new_writable_arrays():
    env = uwhunt.multiagent_vector_env(4, overrides=VEC, threads=1)
    obs, infos = env.reset(seed=5)
    before = [obs, infos["state"]]
    a = env.action_space.sample()
    obs2, rew, term, trunc, infos2 = env.step(a)
    for x in (obs2, rew, term, trunc, infos2["state"]):
        assert x.flags.writeable
    assert not np.shares_memory(obs, obs2) and not np.shares_memory(infos["state"], infos2["state"])
    kept = obs2.copy()
    obs2[:] = 7.0  # a caller's edit changes nothing the vector holds
    env.step(a)
    assert np.array_equal(before[0], obs) and not np.array_equal(kept, obs2)
