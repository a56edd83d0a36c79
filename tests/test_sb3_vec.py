"""perch_gym.sb3.vec_env: SB3's VecEnv contract over the batched env, VecNormalize and PPO on it."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import perch_gym  # noqa: F401

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize  # noqa: E402

from perch_gym.sb3.vec_env import PerchVecEnv, make_perch_vec_env  # noqa: E402


def test_matches_sb3s_dummy_vec_env_step_for_step(make_env):
    kwargs = dict(action_type="attitude", max_episode_seconds=0.3)
    ours = make_perch_vec_env("perch_gym/PerchWall-v0", n_envs=3, seed=5, **kwargs)
    theirs = DummyVecEnv([lambda: make_env("perch_gym/PerchWall-v0", **kwargs) for _ in range(3)])
    theirs.seed(5)
    np.testing.assert_allclose(ours.reset(), theirs.reset(), atol=1e-9)
    rng = np.random.default_rng(1)
    ended = 0
    for _ in range(70):
        actions = rng.uniform(-1, 1, (3, 4)).astype(np.float32) * 0.3 + [0.45, 0, 0, 0]
        obs_a, rew_a, done_a, info_a = ours.step(actions)
        obs_b, rew_b, done_b, info_b = theirs.step(actions)
        np.testing.assert_allclose(obs_a, obs_b, atol=1e-6)
        np.testing.assert_allclose(rew_a, rew_b, atol=1e-6)
        np.testing.assert_array_equal(done_a, done_b)
        for a, b, done in zip(info_a, info_b, done_a):
            assert a["is_success"] == b["is_success"]
            if done:
                ended += 1
                np.testing.assert_allclose(a["terminal_observation"], b["terminal_observation"], atol=1e-6)
                assert a["TimeLimit.truncated"] == b["TimeLimit.truncated"]
    assert ended >= 6


def test_attributes_methods_and_seed():
    venv = make_perch_vec_env("perch_gym/PerchCeiling-v0", n_envs=2)
    assert isinstance(venv, PerchVecEnv) and venv.num_envs == 2
    assert venv.get_attr("action_type") == ["rates", "rates"]
    assert venv.env_method("_start_noise_m", indices=[1]) == [venv.vector_env.envs[1]._start_noise_m()]
    assert venv.env_is_wrapped(gym.Wrapper) == [False, False]
    venv.seed(3)
    first = venv.reset()
    venv.seed(3)
    np.testing.assert_array_equal(first, venv.reset())
    with pytest.raises(ValueError, match="perch_gym id"):
        make_perch_vec_env("CartPole-v1", n_envs=2)
    venv.close()


def test_ppo_with_vec_normalize_trains_on_it(tmp_path):
    venv = VecNormalize(
        make_perch_vec_env("perch_gym/PerchCeiling-v0", n_envs=4, seed=0, action_type="attitude")
    )
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=256)
    assert model.num_timesteps == 256
    assert venv.obs_rms.count > 256  # the normaliser saw every step
    venv.save(tmp_path / "vecnormalize.pkl")
    assert (tmp_path / "vecnormalize.pkl").stat().st_size > 0
