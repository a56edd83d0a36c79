"""perch-gym train: each algorithm trains, saves, reloads and predicts; resume; load_policy errors."""

from __future__ import annotations

import json
import os
import sys

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import gymnasium as gym  # noqa: E402

import perch_gym  # noqa: E402, F401
from perch_gym.policies import POLICY_DIR, load_policy  # noqa: E402
from perch_gym.train.cli import build_parser, latest_checkpoint, load_hyperparams, train  # noqa: E402

SMALL = {
    "ppo": ["--timesteps", "1024", "--n-envs", "2"],
    "sac": ["--timesteps", "600", "--n-envs", "2"],
    "td3": ["--timesteps", "600", "--n-envs", "2"],
}


def small_hyperparams(tmp_path, algo):
    """The shipped YAML block with sizes a test can afford."""
    block = load_hyperparams(algo, "perch_gym/PerchCeiling-v0")
    block.update(
        {"n_steps": 256, "batch_size": 128} if algo == "ppo" else {"learning_starts": 100, "batch_size": 64}
    )
    path = tmp_path / f"{algo}.yml"
    import yaml

    path.write_text(yaml.safe_dump({"perch_gym/PerchCeiling-v0": block}))
    return path


def run_args(tmp_path, algo, *extra):
    return build_parser().parse_args(
        [
            "--algo", algo, "--out", str(tmp_path / algo),
            "--hyperparams", str(small_hyperparams(tmp_path, algo)),
            "--checkpoint-every", "256", "--eval-every", "512",
            "--eval-episodes", "2", "--final-episodes", "2",
            *SMALL[algo], *extra,
        ]
    )  # fmt: skip


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
def test_trains_saves_reloads_and_predicts(tmp_path, algo):
    card = train(run_args(tmp_path, algo))
    out = tmp_path / algo
    assert card["timesteps"] >= int(SMALL[algo][1]) and card["algorithm"] == algo
    saved = json.loads((out / "model.json").read_text())
    assert saved["env_id"] == "perch_gym/PerchCeiling-v0" and saved["evaluation"]["episodes"] == 2
    assert 0.0 <= saved["evaluation"]["success_rate"] <= 1.0 and saved["wall_clock_s"] > 0
    policy = load_policy(out / "model.zip")
    env = gym.make("perch_gym/PerchCeiling-v0", action_type="attitude")
    obs, _ = env.reset(seed=0)
    action, _ = policy.predict(obs)
    assert env.action_space.contains(np.asarray(action, dtype=np.float32))
    np.testing.assert_array_equal(policy.predict(obs)[0], action)  # deterministic
    assert policy.obs_mean is not None  # the YAML normalises: the statistics came with it
    assert (out / "progress.csv").read_text().startswith("timesteps,wall_clock_s,success_rate")


def test_resume_continues_the_step_count(tmp_path):
    first = run_args(tmp_path, "ppo")
    train(first)
    out = tmp_path / "ppo"
    model_zip, stats = latest_checkpoint(out)
    assert model_zip.name == "model_1024_steps.zip" and stats is not None
    run = json.loads((out / "run.json").read_text())
    resumed = build_parser().parse_args(["--out", str(out), "--resume", "--timesteps", "2048"])
    card = train(resumed)
    assert card["timesteps"] == 2048  # 1024 done + 1024 more, not 2048 from zero
    assert card["wall_clock_s"] >= run["wall_clock_s"]
    assert latest_checkpoint(out)[0].name == "model_2048_steps.zip"


def test_load_policy_names_a_missing_or_corrupt_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="nothing_here.zip"):
        load_policy(tmp_path / "nothing_here.zip")
    corrupt = tmp_path / "ppo_broken.zip"
    corrupt.write_bytes(b"this is not a zip")
    with pytest.raises(ValueError, match="ppo_broken.zip"):
        load_policy(corrupt)


def test_the_shipped_ceiling_policy_loads_and_perches():
    policy = load_policy("ppo_PerchCeiling-v0")
    card = policy.card
    assert card["env_id"] == "perch_gym/PerchCeiling-v0" and card["evaluation"]["episodes"] == 50
    assert (POLICY_DIR / "ppo_PerchCeiling-v0.zip").stat().st_size < 5e6
    env = gym.make("perch_gym/PerchCeiling-v0", **card["env_kwargs"])
    successes = 0
    for seed in range(4):  # seeded, so the count is fixed: at the card's 92%, 2 or fewer of 4 is a 3% event
        obs, _ = env.reset(seed=seed)
        terminated = truncated = False
        while not (terminated or truncated):
            obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        successes += bool(info["is_success"])
    assert successes >= 3


@pytest.mark.slow
def test_rl_zoo3_trains_from_the_shipped_hyperparameter_file(tmp_path):
    """rl-zoo3's own CLI reads train/hyperparams/ppo.yml and trains on a perch_gym id."""
    pytest.importorskip("rl_zoo3")
    import subprocess

    command = [
        sys.executable,
        "-m",
        "rl_zoo3.train",
        "--algo",
        "ppo",
        "--env",
        "perch_gym/PerchCeiling-v0",
        "--gym-packages",
        "perch_gym",
        "--conf-file",
        str(POLICY_DIR.parent / "hyperparams" / "ppo.yml"),
        "--n-timesteps",
        "4096",
        "--eval-freq",
        "-1",
        "-f",
        str(tmp_path / "logs"),
        "--env-kwargs",
        "action_type:'attitude'",
        "randomize:True",
    ]
    done = subprocess.run(
        command, capture_output=True, text=True, timeout=600, env={**os.environ, "MUJOCO_GL": "egl"}
    )
    assert done.returncode == 0, done.stderr[-2000:]
    saved = list(
        (tmp_path / "logs" / "ppo").glob("perch_gym-PerchCeiling-v0_*/perch_gym-PerchCeiling-v0.zip")
    )
    assert len(saved) == 1 and saved[0].stat().st_size > 10_000
