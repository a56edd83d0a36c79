"""HoverController speaks SB3's policy API: one observation or a batch, and evaluate_policy runs it."""

import numpy as np
import pytest

import perch_gym  # noqa: F401
from perch_gym.control.hover import HoverController
from perch_gym.envs.observation import OBS_SLICES


def controller_for(env, target=(0.0, 0.0, -1.0)):
    sim = env.unwrapped.sim
    return HoverController(sim.mass_kg, sim.params.rotor.max_thrust_n, np.array(target))


def test_predict_reads_the_observation_like_action(make_env):
    env = make_env("perch_gym/Perch-v0", incline_deg=45.0, action_type="rates")
    obs, _ = env.reset(seed=2)
    controller = controller_for(env)
    action, state = controller.predict(obs)
    sin_a, cos_a = obs[OBS_SLICES["incline"]]
    expected = controller.action(
        obs[OBS_SLICES["position"]],
        obs[OBS_SLICES["velocity"]],
        obs[OBS_SLICES["rotation"]].reshape(3, 3).astype(np.float64),
        np.array([0.0, -sin_a, cos_a]),
    )
    assert action.dtype == np.float32 and action.shape == (4,) and state is None
    np.testing.assert_array_equal(action, expected)
    assert env.action_space.contains(action)


def test_predict_takes_a_batch_and_passes_state_through(make_env):
    env = make_env("perch_gym/Perch-v0", incline_deg=120.0, action_type="rates")
    rng = np.random.default_rng(0)
    batch = np.stack([env.reset(seed=s)[0] for s in range(3)])
    batch[1, OBS_SLICES["velocity"]] += rng.normal(0.0, 1.0, 3).astype(np.float32)
    controller = controller_for(env)
    actions, state = controller.predict(batch, state=("kept",), episode_start=np.ones(3, bool))
    assert actions.dtype == np.float32 and actions.shape == (3, 4) and state == ("kept",)
    for row, action in zip(batch, actions):
        np.testing.assert_array_equal(action, controller.predict(row)[0])
    assert not np.array_equal(actions[0], actions[1])
    with pytest.raises(ValueError, match="observation"):
        controller.predict(np.zeros(31, np.float32))


def test_evaluate_policy_runs_the_hover_controller(make_env):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    env = Monitor(make_env("perch_gym/PerchCeiling-v0", action_type="rates", max_episode_seconds=1.0))
    obs, _ = env.reset(seed=0)
    controller = controller_for(env, obs[OBS_SLICES["position"]])  # hold the start
    rewards, lengths = evaluate_policy(controller, env, n_eval_episodes=1, return_episode_rewards=True)
    assert len(rewards) == 1 and np.isfinite(rewards[0])
    assert lengths == [round(1.0 / env.unwrapped.config.control_dt)]  # held the whole 1 s: no crash
    env.close()
