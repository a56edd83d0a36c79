"""Stable-Baselines3 can train on the envs and evaluate_policy reads is_success."""

import numpy as np
import pytest

import perch_gym  # noqa: F401

sb3 = pytest.importorskip("stable_baselines3")


def test_ppo_trains_saves_and_reloads_the_same_policy(tmp_path, make_env):
    from stable_baselines3 import PPO

    env = make_env("perch_gym/PerchCeiling-v0")
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=0, device="cpu")
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(total_timesteps=128)
    assert model.num_timesteps == 128
    assert any(not (a == b.detach()).all() for a, b in zip(before, model.policy.parameters()))  # it updated
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == env.action_space.shape and env.action_space.contains(action.astype(np.float32))
    model.save(tmp_path / "ppo")
    reloaded = PPO.load(tmp_path / "ppo", device="cpu")
    np.testing.assert_array_equal(reloaded.predict(obs, deterministic=True)[0], action)


def test_evaluate_policy_runs_on_a_subproc_vec_env():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import SubprocVecEnv

    class Fall:
        """A policy with SB3's predict(): rotors off, so every episode ends in a crash."""

        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.zeros((len(obs), 4), dtype=np.float32), state

    # "module:id" makes each worker import perch_gym (registering the ids) first.
    envs = make_vec_env("perch_gym:perch_gym/PerchCeiling-v0", n_envs=2, vec_env_cls=SubprocVecEnv)
    rewards, lengths = evaluate_policy(Fall(), envs, n_eval_episodes=2, return_episode_rewards=True)
    envs.close()
    assert len(rewards) == 2 and all(r < 0 for r in rewards)  # crash penalty dominates
    assert all(n < 100 for n in lengths)  # falls 1 m to the floor in well under 1 s
