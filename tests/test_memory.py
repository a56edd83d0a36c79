"""Recurrent policies: loaded without pickles, their memory carried per vehicle wherever they fly."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

sb3_contrib = pytest.importorskip("sb3_contrib")

from perch_gym.baselines.benchmark.batches import run_task  # noqa: E402
from perch_gym.baselines.benchmark.pilots import BlockPredictor, policy_factory  # noqa: E402
from perch_gym.baselines.benchmark.tasks import EpisodeTask  # noqa: E402
from perch_gym.policies import load_policy  # noqa: E402
from perch_gym.sb3.memory import VehicleMemory, initial_state, is_recurrent  # noqa: E402
from perch_gym.sb3.sb3_zip import algorithm_in_zip  # noqa: E402
from perch_gym.train.evaluate import evaluate  # noqa: E402
from tests.helpers import CEILING  # noqa: E402
from tests.oracles import nominal_alone  # noqa: E402
from tests.test_batches import cell, fly_both  # noqa: E402

HIDDEN = 16
HOVER_ACTION = np.array([0.45, 0.0, 0.0, 0.0], dtype=np.float32)  # attitude actions: about a hover


@pytest.fixture(scope="module")
def recurrent_zip(tmp_path_factory):
    """An untrained RecurrentPPO whose mean action is a hover nudged by its LSTM, with a card."""
    import torch

    from perch_gym.sb3 import make_perch_vec_env

    folder = tmp_path_factory.mktemp("recurrent")
    venv = make_perch_vec_env(CEILING, n_envs=2, seed=0, action_type="attitude")
    policy_kwargs = dict(lstm_hidden_size=HIDDEN, net_arch=[16])
    model = sb3_contrib.RecurrentPPO("MlpLstmPolicy", venv, seed=3, device="cpu", policy_kwargs=policy_kwargs)
    with torch.no_grad():
        model.policy.action_net.weight.mul_(0.6)
        model.policy.action_net.bias.copy_(torch.as_tensor(HOVER_ACTION))
    path = folder / "rppo_PerchCeiling-v0.zip"
    model.save(path)
    venv.close()
    card = {
        "env_id": CEILING,
        "env_kwargs": {"action_type": "attitude"},
        "algorithm": "recurrentppo",
        "hyperparameters": {"policy": "MlpLstmPolicy", "policy_kwargs": str(policy_kwargs)},
    }
    path.with_suffix(".json").write_text(json.dumps(card))
    return path


def test_a_recurrent_zip_loads_without_pickles_and_acts_as_sb3_loads_it(recurrent_zip):
    with zipfile.ZipFile(recurrent_zip) as archive:
        assert '":serialized:"' in archive.read("data").decode()  # SB3 pickled some entries
    assert algorithm_in_zip(recurrent_zip) == "recurrentppo"
    safe = load_policy(recurrent_zip)
    pickled = sb3_contrib.RecurrentPPO.load(recurrent_zip, device="cpu")
    assert is_recurrent(safe) and not is_recurrent(load_policy("ppo_PerchCeiling-v0"))
    obs = np.random.default_rng(0).uniform(-1.0, 1.0, (3, 32)).astype(np.float32)
    state, pickled_state = None, None
    for step in range(4):  # the state carried from call to call, as SB3 carries it
        starts = np.array([step == 0] * 3)
        action, state = safe.predict(obs, state, starts, True)
        expected, pickled_state = pickled.predict(obs, pickled_state, starts, deterministic=True)
        np.testing.assert_array_equal(action, expected)
        np.testing.assert_array_equal(state[0], pickled_state[0])
    assert state[0].shape == (1, 3, HIDDEN) and len(state) == 2


def test_episode_start_clears_a_vehicles_memory_and_only_its_own(recurrent_zip):
    policy = load_policy(recurrent_zip)
    obs = np.random.default_rng(1).uniform(-1.0, 1.0, (2, 32)).astype(np.float32)
    _, state = policy.predict(obs, None, np.array([True, True]), True)
    fresh, _ = policy.predict(obs, None, np.array([True, True]), True)
    carried, _ = policy.predict(obs, state, np.array([False, False]), True)
    restarted, _ = policy.predict(obs, state, np.array([True, False]), True)
    assert np.abs(carried - fresh).max() > 1e-4  # the memory changes the action
    np.testing.assert_array_equal(restarted[0], fresh[0])  # cleared where its episode starts
    np.testing.assert_array_equal(restarted[1], carried[1])


def test_vehicle_memory_keeps_each_vehicles_state_when_only_some_fly(recurrent_zip):
    """Three vehicles, the middle one stopped after two steps: the others act as if it never was."""
    policy = BlockPredictor(load_policy(recurrent_zip))
    rng = np.random.default_rng(2)
    obs = rng.uniform(-1.0, 1.0, (5, 3, 32)).astype(np.float32)
    together = VehicleMemory(policy, 3)
    alone = [VehicleMemory(policy, 1) for _ in range(3)]
    for step in range(5):
        rows = np.array([0, 1, 2]) if step < 2 else np.array([0, 2])
        starts = np.full(len(rows), step == 0)
        actions, _ = together.predict(obs[step, rows], None, starts, True, vehicles=rows)
        for row, vehicle in enumerate(rows):
            single, _ = alone[vehicle].predict(obs[step, vehicle], None, np.array([step == 0]), True)
            np.testing.assert_array_equal(actions[row], single, err_msg=f"step {step} vehicle {vehicle}")
    with pytest.raises(ValueError, match="vehicles must give one index in \\[0, 2\\]"):
        together.predict(obs[0, :2], None, None, True, vehicles=np.array([0, 3]))
    with pytest.raises(ValueError, match="needs a policy with memory"):
        VehicleMemory(load_policy("ppo_PerchCeiling-v0"))
    assert initial_state(load_policy("ppo_PerchCeiling-v0"), 4) is None


def test_a_recurrent_policy_flies_in_a_batch_the_per_episode_episodes(recurrent_zip):
    source = str(recurrent_zip)
    nominal = cell("rppo", source, "attitude", 0.0, "nominal", 3, episode_seconds=1.0)
    nominal += cell("rppo", source, "attitude", 90.0, "nominal", 2, episode_seconds=1.0)
    fly_both(nominal)
    fly_both(cell("rppo", source, "attitude", 0.0, "gust", 2, episode_seconds=1.0, gust_seconds=0.3))
    # Each episode's memory is its own: a policy that forgot at every step flies (alone) another episode.
    task = EpisodeTask("rppo", source, "attitude", 0.0, "nominal", 0, 7, True, 1.0, keep_path=True)
    forgetful = policy_factory(source)(None)
    predict = forgetful.predict
    forgetful.predict = lambda obs, state, start, det: predict(obs, state, np.array([True]), det)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr("tests.oracles.policy_factory", lambda s: lambda env: forgetful)
        forgot = nominal_alone(task)
    assert forgot["path"] != run_task(task)["path"]


def test_evaluate_carries_the_state_and_clears_it_at_each_episode_start(recurrent_zip):
    policy = load_policy(recurrent_zip)
    calls = []
    predict = policy.predict

    def recording(obs, state=None, episode_start=None, deterministic=True):
        calls.append((state is None, np.array(episode_start, dtype=bool)))
        return predict(obs, state, episode_start, deterministic)

    policy.predict = recording
    result = evaluate(policy, None, 4, seed=5, n_envs=2, max_episode_seconds=0.3)
    assert result["episodes"] == 4
    assert calls[0][0] and calls[0][1].all()  # a fresh memory for the first episodes
    assert not any(missing for missing, _ in calls[1:])  # then always the carried state
    restarts = sum(int(starts.sum()) for _, starts in calls[1:])
    assert restarts >= 2  # every vehicle's second episode started afresh


def test_observation_history_stacks_as_sb3s_frame_stack_across_autoresets():
    """What a --history policy stacks for itself is what VecFrameStack fed it in training."""
    from stable_baselines3.common.vec_env import VecFrameStack

    from perch_gym.sb3 import make_perch_vec_env
    from perch_gym.sb3.memory import ObservationHistory

    venv = make_perch_vec_env(CEILING, n_envs=3, seed=4, max_episode_seconds=0.2)
    stacked_venv = VecFrameStack(make_perch_vec_env(CEILING, n_envs=3, seed=4, max_episode_seconds=0.2), 3)
    history = ObservationHistory(3, 32)
    obs, expected = venv.reset(), stacked_venv.reset()
    stacked, state = history.stack(obs, None, np.ones(3, bool))
    np.testing.assert_array_equal(stacked, expected)
    rng = np.random.default_rng(0)
    for step in range(45):  # 20-step episodes: two autoresets each
        actions = (HOVER_ACTION + rng.normal(0.0, 0.2, (3, 4))).astype(np.float32)
        obs, _, dones, _ = venv.step(actions)
        expected, *_ = stacked_venv.step(actions)
        stacked, state = history.stack(obs, state, dones)
        np.testing.assert_array_equal(stacked, expected, err_msg=f"step {step}")
    assert state[0].shape == (1, 3, 96)
    with pytest.raises(ValueError, match="history must be an integer in \\[2, 1000\\]"):
        ObservationHistory(1, 32)


@pytest.fixture(scope="module")
def history_run(tmp_path_factory):
    """A small PPO run on 3 observations side by side: its card and folder."""
    from perch_gym.train.cli import train
    from tests.test_train import run_args

    tmp = tmp_path_factory.mktemp("history")
    return train(run_args(tmp, "ppo", "--history", "3")), tmp / "ppo"


def test_a_history_policy_reads_the_raw_env_and_flies_a_batch_as_its_episodes(history_run):
    card, out = history_run
    assert card["history"] == 3 and json.loads((out / "model.json").read_text())["history"] == 3
    assert "reads the last 3 observations side by side" in (out / "model.md").read_text()
    policy = load_policy(out / "model.zip")
    assert is_recurrent(policy) and policy.normalisation.obs_mean.shape == (96,)
    obs = np.random.default_rng(1).uniform(-1.0, 1.0, (2, 32)).astype(np.float32)
    action, state = policy.predict(obs, None, np.ones(2, bool))
    assert action.shape == (2, 4) and state[0].shape == (1, 2, 96)
    again, _ = policy.predict(obs, state, np.zeros(2, bool))
    assert np.abs(again - action).max() > 0.0  # the older observations count
    source = str(out / "model.zip")
    fly_both(cell("history", source, "attitude", 0.0, "nominal", 3, episode_seconds=0.5))


def test_history_is_refused_where_the_model_cannot_stack(tmp_path):
    from perch_gym.train.cli import build_parser, train
    from perch_gym.util.validation import UsageError

    for algo, value, match in (
        ("ppo", "0", "--history must be"),
        ("recurrentppo", "2", "--history works with"),
    ):
        args = build_parser().parse_args(["--algo", algo, "--history", value, "--out", str(tmp_path / algo)])
        with pytest.raises(UsageError, match=match):
            train(args)
    assert not any(tmp_path.iterdir())  # refused before anything was written


def test_a_history_run_resumes_from_its_checkpoint(history_run, tmp_path):
    import shutil

    from perch_gym.train.cli import build_parser, train

    _, out = history_run
    copy = tmp_path / "run"
    shutil.copytree(out, copy)
    card = train(build_parser().parse_args(["--out", str(copy), "--resume", "--timesteps", "2048"]))
    assert card["timesteps"] == 2048 and card["history"] == 3
