"""Residual policies: the pipeline's action plus a bounded correction, trained, loaded and flown."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import perch_gym  # noqa: E402, F401
from perch_gym.baselines.scripted import ScriptedPerchPolicy  # noqa: E402
from perch_gym.policies import load_policy  # noqa: E402
from perch_gym.sb3.residual import check_residual, residual_action, residual_input  # noqa: E402
from perch_gym.train.residual_env import PIPELINE, ResidualVecEnv, start_at_zero  # noqa: E402
from tests.test_batches import cell, fly_both  # noqa: E402

WALL = "perch_gym/PerchWall-v0"
KWARGS = {"action_type": "rates", "max_episode_seconds": 1.5}


def test_the_correction_is_bounded_by_the_scale_and_the_action_by_its_box():
    base = np.array([0.5, -0.95, 0.0, 0.1], dtype=np.float32)
    flown = residual_action(base, np.array([1.0, -1.0, 3.0, -0.5]), 0.2)  # the 3 clipped to 1
    np.testing.assert_allclose(flown, [0.7, -1.0, 0.2, 0.0], atol=1e-6)
    inputs = residual_input(np.zeros((2, 32)), np.array([[2.0, 0, 0, 0], [0, 0, 0, -0.5]]))
    assert inputs.shape == (2, 36) and inputs[0, 32] == 1.0 and inputs[1, 35] == -0.5
    for spec, match in (
        ({"base": "x"}, "must be"),
        ({"base": "nomodule", "scale": 0.2}, "module:factory"),
        ({"base": "a:b", "scale": 1.5}, "scale must be in"),
    ):
        with pytest.raises(ValueError, match=match):
            check_residual(spec, "card.json")


def test_a_zero_correction_flies_the_pipelines_own_episodes(make_env):
    from perch_gym.sb3 import make_perch_vec_env

    venv = ResidualVecEnv(make_perch_vec_env(WALL, n_envs=2, seed=7, **KWARGS), PIPELINE, 0.2)
    singles = [make_env(WALL, **KWARGS) for _ in range(2)]
    pilots = [ScriptedPerchPolicy(env) for env in singles]
    obs = venv.reset()
    single_obs = [env.reset(seed=7 + i)[0] for i, env in enumerate(singles)]
    assert obs.shape == (2, 36)
    for step in range(140):  # the trajectory phase toward the wall, in both (150-step episodes)
        for i, (env, pilot) in enumerate(zip(singles, pilots)):
            np.testing.assert_allclose(obs[i, :32], single_obs[i], atol=1e-9, err_msg=f"step {step}")
            action, _ = pilot.predict(single_obs[i], None, np.array([step == 0]))
            np.testing.assert_allclose(obs[i, 32:], np.clip(action, -1, 1), atol=1e-6)
            single_obs[i] = env.step(action)[0]
        obs, _, dones, _ = venv.step(np.zeros((2, 4), dtype=np.float32))
        assert not dones.any()


@pytest.fixture(scope="module")
def residual_zip(tmp_path_factory):
    """A PPO correction network started at zero on the residual env, saved with its card."""
    import stable_baselines3 as sb3

    from perch_gym.sb3 import make_perch_vec_env

    folder = tmp_path_factory.mktemp("residual")
    venv = ResidualVecEnv(make_perch_vec_env(WALL, n_envs=2, seed=0, **KWARGS), PIPELINE, 0.2)
    model = sb3.PPO("MlpPolicy", venv, seed=0, device="cpu", n_steps=64, batch_size=64)
    start_at_zero(model)
    path = folder / "residual_PerchWall-v0.zip"
    model.save(path)
    card = {
        "env_id": WALL,
        "env_kwargs": KWARGS,
        "algorithm": "ppo",
        "residual": {"base": PIPELINE, "scale": 0.2},
    }
    path.with_suffix(".json").write_text(json.dumps(card))
    return path


def test_a_loaded_residual_policy_builds_its_pipeline_per_env_and_flies_as_it(residual_zip, make_env):
    policy = load_policy(residual_zip)
    assert policy.residual == {"base": PIPELINE, "scale": 0.2}
    with pytest.raises(ValueError, match="for_env"):
        policy.predict(np.zeros(32, dtype=np.float32))
    env, alone = policy.make_env(), make_env(WALL, **KWARGS)
    flown, pipeline = policy.for_env(env), ScriptedPerchPolicy(alone)
    obs, own = env.reset(seed=3)[0], alone.reset(seed=3)[0]
    for step in range(100):
        start = np.array([step == 0])
        action, _ = flown.predict(obs, None, start)
        expected, _ = pipeline.predict(own, None, start)
        np.testing.assert_allclose(action, np.clip(expected, -1, 1), atol=1e-6)  # zero correction
        obs, own = env.step(action)[0], alone.step(expected)[0]


def test_a_residual_policy_flies_in_a_batch_the_per_episode_episodes(residual_zip):
    fly_both(cell("residual", str(residual_zip), "rates", 90.0, "nominal", 2, episode_seconds=1.0))


def test_evaluate_flies_a_residual_policy_vehicle_by_vehicle(residual_zip):
    from perch_gym.train.evaluate import evaluate

    result = evaluate(load_policy(residual_zip), None, 2, seed=11, n_envs=2, max_episode_seconds=1.0)
    assert result["episodes"] == 2 and result["crash_rate"] == 0.0  # the pipeline's approach


def test_train_residual_writes_a_card_that_loads_and_refuses_what_does_not_fit(tmp_path):
    from perch_gym.train.cli import build_parser, train
    from perch_gym.util.validation import UsageError

    common = ["--env", WALL, "--env-kwargs", json.dumps(KWARGS), "--n-envs", "2"]
    small = common + [
        "--timesteps",
        "256",
        "--final-episodes",
        "1",
        "--eval-episodes",
        "1",
        "--checkpoint-every",
        "128",
    ]
    hyperparams = tmp_path / "ppo_residual.yml"
    hyperparams.write_text(
        "perch_gym/PerchWall-v0: {n_envs: 2, policy: MlpPolicy, normalize: true, n_steps: 128, "
        "batch_size: 64}\n"
    )
    args = build_parser().parse_args(
        ["--residual", "--hyperparams", str(hyperparams), "--out", str(tmp_path / "run"), *small]
    )
    card = train(args)
    assert card["residual"] == {"base": PIPELINE, "scale": 0.2} and card["curriculum"] is None
    assert load_policy(tmp_path / "run" / "model.zip").residual["scale"] == 0.2
    # The card tells a reader what the residual may change, and by how much.
    assert f"A residual policy on `{PIPELINE}`" in (tmp_path / "run" / "model.md").read_text()
    assert "at most 0.2 times a correction in [-1, 1]" in (tmp_path / "run" / "model.md").read_text()
    # Resumed with a later goal, it goes on from its checkpoint (the 36-value input read back).
    resumed = build_parser().parse_args(["--out", str(tmp_path / "run"), "--resume", "--timesteps", "512"])
    assert train(resumed)["timesteps"] == 512
    for extra, match in ((["--algo", "sac"], "--algo ppo"), (["--curriculum", "default"], "--curriculum")):
        bad = build_parser().parse_args(["--residual", *extra, "--out", str(tmp_path / "bad"), *common])
        with pytest.raises(UsageError, match=match):
            train(bad)
