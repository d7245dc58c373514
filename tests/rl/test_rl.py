"""The RL libraries on uwhunt (issue 28): Stable-Baselines3's own check_env on the single
shared-policy environment, and the two examples as written, at a short budget (they train,
evaluate on uwhunt's evaluation episodes, and the recorded evaluation replays with exit 0).
Run by `.ci/run` in its own venv of tools/requirements-rl.txt (torch is large)."""

import json
import os
import pathlib
import subprocess
import sys
import warnings

import numpy as np
from stable_baselines3.common.env_checker import check_env

import uwhunt

ROOT = pathlib.Path(__file__).resolve().parents[2]


def uwhunt_binary():
    if os.environ.get("UWHUNT_BIN"):
        return os.environ["UWHUNT_BIN"]
    for build in ("release", "debug"):
        b = ROOT / "target" / build / "uwhunt"
        if b.exists():
            return str(b)
    raise AssertionError("no uwhunt binary: build it (cargo build) or set UWHUNT_BIN")


def test_sb3_check_env_passes_on_the_shared_policy_environment():
    for overrides in ({}, {"policy.external_actions": "continuous"}):
        env = uwhunt.gym_env(overrides={**overrides, "scenario.max_slots": 50})
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            check_env(env, warn=True)
        # SB3 only advises flattening the (M, n) observation; nothing else is wrong.
        others = [str(w.message) for w in seen if "observation" not in str(w.message).lower()]
        assert not others, others


def _run_example(script, args, out):
    done = subprocess.run(
        [sys.executable, str(ROOT / "examples" / script), *args, "--out", str(out)],
        capture_output=True, text=True, cwd=ROOT,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary == json.loads(done.stdout.strip().splitlines()[-1])
    rec = out / "eval.mcap"
    replay = subprocess.run([uwhunt_binary(), "replay", str(rec)], capture_output=True, text=True)
    assert replay.returncode == 0, replay.stdout + replay.stderr
    info = json.loads(subprocess.run([uwhunt_binary(), "info", "--json", str(rec)], capture_output=True, text=True, check=True).stdout)
    run = info["run"]
    assert run["seed"] == summary["seed"] == 7 and run["episodes_complete"] == summary["episodes"]
    counted = {k: summary[k] for k in ("capture", "escape", "collision", "timeout") if summary[k]}
    assert counted == run["outcomes"]
    return summary


def test_the_sb3_ppo_example_trains_evaluates_and_its_evaluation_replays(tmp_path):
    s = _run_example("sb3_ppo.py", ["--timesteps", "4096", "--eval-episodes", "5"], tmp_path)
    assert s["timesteps"] >= 4096 and (tmp_path / "model.zip").exists()


def test_the_cleanrl_style_ppo_example_trains_evaluates_and_its_evaluation_replays(tmp_path):
    s = _run_example("cleanrl_ppo.py", ["--total-timesteps", "4096", "--eval-episodes", "5"], tmp_path)
    assert s["timesteps"] == 4096 and (tmp_path / "agent.pt").exists()


def test_the_sb3_adapter_hands_sb3_the_final_observation():
    sys.path.insert(0, str(ROOT / "examples"))
    from sb3_ppo import UwhuntSB3VecEnv

    env = UwhuntSB3VecEnv(4, 40, {"scenario.max_slots": 30}, threads=2)
    single = [uwhunt.gym_env(overrides={"scenario.max_slots": 30}) for _ in range(4)]
    obs = env.reset()
    for k, e in enumerate(single):
        assert np.array_equal(obs[k], e.reset(seed=40 + k)[0])
    ends = 0
    for t in range(40):
        a = (np.arange(12).reshape(4, 3) * 5 + t) % 15
        env.step_async(a)
        obs, rew, dones, infos = env.step_wait()
        for k, e in enumerate(single):
            o, r, term, trunc, _ = e.step(a[k])
            assert np.float32(r) == rew[k] and dones[k] == (term or trunc)
            if dones[k]:
                ends += 1
                assert np.array_equal(infos[k]["terminal_observation"], o)
                assert infos[k]["TimeLimit.truncated"] == (trunc and not term)
                o, _ = e.reset()
            assert np.array_equal(obs[k], o), (t, k)
    assert ends >= 4
