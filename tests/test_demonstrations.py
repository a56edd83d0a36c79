"""The demonstration loss of PPO fine-tuning (perch-gym train --demonstrations)."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import gymnasium as gym  # noqa: E402

import perch_gym  # noqa: E402, F401
from perch_gym.envs.observation import OBS_SLICES  # noqa: E402
from perch_gym.train.demonstrations import DemonstrationLoss, load_demonstrations  # noqa: E402

LABEL = 0.3  # every action component of the synthetic demonstrations


def demonstrations_file(tmp_path, n=600, perched=0):
    """``n`` observations of the ceiling env under random actions, all labelled LABEL."""
    env = gym.make("perch_gym/PerchCeiling-v0")
    env.reset(seed=0)
    observations = []
    obs, _ = env.reset(seed=0)
    for _ in range(n):
        observations.append(obs)
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            obs, _ = env.reset()
    observations = np.array(observations, dtype=np.float32)
    observations[:perched, OBS_SLICES["guard_contacts"]] = 1.0
    labels = np.full((n, env.action_space.shape[0]), LABEL, dtype=np.float32)
    env.close()
    path = tmp_path / "data.npz"
    np.savez(path, observations=observations, labels=labels)
    return path


def test_bad_files_and_weights_are_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="nothing_here"):
        load_demonstrations(tmp_path / "nothing_here")
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, something=np.zeros(3))
    with pytest.raises(ValueError, match="foreign.npz"):
        load_demonstrations(foreign)
    with pytest.raises(ValueError, match="perched_weight"):
        load_demonstrations(demonstrations_file(tmp_path, n=10), perched_weight=0.0)


def test_perched_states_weigh_the_perched_weight_and_the_folder_finds_its_file(tmp_path):
    demonstrations_file(tmp_path, n=40, perched=10)
    data = load_demonstrations(tmp_path, perched_weight=0.25)  # the run folder
    np.testing.assert_array_equal(data["weights"], [0.25] * 10 + [1.0] * 30)
    assert data["observations"].shape[0] == data["labels"].shape[0] == 40


def test_a_history_policys_demonstrations_are_stacked_as_it_stacks_them_in_flight(tmp_path):
    """Each state gets the last 3 observations of its own episode, as ObservationHistory stacks them."""
    from perch_gym.sb3.memory import ObservationHistory

    path = demonstrations_file(tmp_path, n=12, perched=2)
    with np.load(path) as data:
        observations, labels = data["observations"], data["labels"]
    lengths = [5, 7]  # two episodes
    np.savez(path, observations=observations, labels=labels, episode_lengths=np.array(lengths))
    data = load_demonstrations(path, perched_weight=0.5, history=3)
    history, state, expected = ObservationHistory(3, observations.shape[1]), None, []
    for index, obs in enumerate(observations):
        start = np.array([index in (0, lengths[0])])  # each episode's first state clears the stack
        stacked, state = history.stack(obs, state, start)
        expected.append(stacked)
    np.testing.assert_array_equal(data["observations"], np.array(expected))
    np.testing.assert_array_equal(data["weights"], [0.5, 0.5] + [1.0] * 10)  # from the current observation
    np.savez(path, observations=observations, labels=labels)
    with pytest.raises(ValueError, match="keeps no episode lengths.*--history 3"):
        load_demonstrations(path, history=3)
    np.savez(path, observations=observations, labels=labels, episode_lengths=np.array([5, 6]))
    with pytest.raises(ValueError, match="data.npz: episode lengths sum to 11; there are 12 states"):
        load_demonstrations(path, history=3)
    np.savez(path, observations=np.zeros((12, 64), np.float32), labels=labels)
    with pytest.raises(ValueError, match="want one 32-value observation per label"):
        load_demonstrations(path)


def _model():
    import stable_baselines3 as sb3
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import configure

    venv = make_vec_env("perch_gym/PerchCeiling-v0", n_envs=1, seed=0)
    model = sb3.PPO("MlpPolicy", venv, n_steps=64, batch_size=64, learning_rate=1e-3, seed=0, device="cpu")
    model.set_logger(configure(None, []))  # the loss logs its value after each update
    return model


def _mean_actions(model, observations):
    import torch

    with torch.no_grad():
        x = torch.as_tensor(observations)
        return model.policy.get_distribution(x).distribution.mean.numpy()


def test_the_loss_pulls_the_actor_mean_onto_the_labels(tmp_path):
    data = load_demonstrations(demonstrations_file(tmp_path))
    model = _model()
    loss = DemonstrationLoss(data, batches=25, batch_size=128, seed=0)
    loss.init_callback(model)
    loss._on_training_start()
    first = loss.step()
    for _ in range(7):
        last = loss.step()
    # 200 Adam steps at 1e-3 on a constant target: the squared error falls by a factor 10 or more
    assert last < 0.1 * first, (first, last)
    error = np.abs(_mean_actions(model, data["observations"]) - LABEL)
    assert np.mean(error) < 0.05, np.mean(error)


def test_a_frozen_actor_takes_no_step_and_the_first_rollout_none(tmp_path):
    data = load_demonstrations(demonstrations_file(tmp_path, n=100))
    model = _model()
    loss = DemonstrationLoss(data, batches=5, batch_size=32)
    loss.init_callback(model)
    loss._on_training_start()
    before = _mean_actions(model, data["observations"])
    loss._on_rollout_start()  # no PPO update yet
    np.testing.assert_array_equal(_mean_actions(model, data["observations"]), before)
    model._n_updates += 1
    for parameter in loss._actor_parameters():
        parameter.requires_grad_(False)  # as CriticWarmup leaves it
    loss._on_rollout_start()
    np.testing.assert_array_equal(_mean_actions(model, data["observations"]), before)
    for parameter in loss._actor_parameters():
        parameter.requires_grad_(True)
    model._n_updates += 1
    loss._on_rollout_start()
    assert not np.array_equal(_mean_actions(model, data["observations"]), before)


def test_train_with_demonstrations_records_them_on_the_card(tmp_path):
    from perch_gym.train.cli import build_parser, train

    path = demonstrations_file(tmp_path, n=200)
    args = build_parser().parse_args(
        [
            "--out", str(tmp_path / "run"), "--timesteps", "1024", "--n-envs", "2",
            "--checkpoint-every", "512", "--eval-every", "1024",
            "--eval-episodes", "1", "--final-episodes", "1",
            "--demonstrations", str(path), "--demo-batches", "3", "--demo-perched-weight", "0.5",
        ]
    )  # fmt: skip
    card = train(args)
    assert card["demonstrations"] == {
        "source": str(path),
        "states": 200,
        "batches_per_update": 3,
        "perched_weight": 0.5,
    }
    assert json.loads((tmp_path / "run" / "model.json").read_text())["demonstrations"]["states"] == 200
    with pytest.raises(ValueError, match="--algo ppo"):
        train(
            build_parser().parse_args(
                ["--algo", "sac", "--out", str(tmp_path / "sac"), "--demonstrations", str(path)]
            )
        )
