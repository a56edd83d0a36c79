"""perch-gym imitate: DAgger from the scripted pipeline; the fit, the labels, resume, the saved policy."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import perch_gym  # noqa: E402, F401
from perch_gym.baselines.scripted import ScriptedPerchPolicy  # noqa: E402
from perch_gym.policies import load_policy  # noqa: E402
from perch_gym.train.hold_labels import still_on_four_pads  # noqa: E402
from perch_gym.train.imitation import ImitationConfig, build_parser, fit_actor, fly_episode, imitate  # noqa: E402
from perch_gym.util.validation import UsageError  # noqa: E402

SHORT = {"max_episode_seconds": 1.0}  # the start of the trajectory phase on the wall


def small_run(tmp_path, *extra):
    return build_parser().parse_args(
        [
            "--env", "perch_gym/PerchWall-v0", "--env-kwargs", json.dumps(SHORT),
            "--expert-episodes", "2", "--episodes-per-round", "1", "--final-episodes", "1",
            "--out", str(tmp_path / "run"), *extra,
        ]
    )  # fmt: skip


def test_labels_are_the_pipelines_actions_on_the_visited_states(make_env):
    env = make_env("perch_gym/PerchWall-v0", **SHORT)
    expert = ScriptedPerchPolicy(env)
    # The learner hovers in place (zero collective is no thrust): it flies its own states.
    hover = np.zeros(4, dtype=np.float32)
    episode = fly_episode(env, expert, seed=5, learner=lambda obs, first: hover, expert_share=0.0)
    observations, labels = episode["observations"], episode["labels"]
    assert observations.shape == (len(labels), 32) and labels.shape == (len(labels), 4)
    # Replaying the same observations through a fresh pipeline gives the same labels.
    replay = ScriptedPerchPolicy(env)
    again = np.array([replay.predict(obs)[0] for obs in observations])
    np.testing.assert_allclose(again, labels, atol=1e-6)
    # A falling vehicle: the flown states differ from the pipeline's own episode.
    own = fly_episode(env, ScriptedPerchPolicy(env), seed=5)
    assert episode["crashed"] and len(own["labels"]) > len(labels)


def test_fit_brings_the_mean_action_onto_the_labels(tmp_path):
    import stable_baselines3 as sb3

    from perch_gym.sb3 import make_perch_vec_env

    venv = make_perch_vec_env("perch_gym/PerchWall-v0", n_envs=1, seed=0)
    model = sb3.PPO("MlpPolicy", venv, device="cpu", seed=0, policy_kwargs={"net_arch": [64, 64]})
    rng = np.random.default_rng(0)
    observations = rng.normal(size=(2000, 32)).astype(np.float32)
    labels = np.tanh(observations[:, :4] - 0.5 * observations[:, 4:8]).astype(np.float32)
    before = float(np.mean((model.predict(observations, deterministic=True)[0] - labels) ** 2))
    loss = fit_actor(model, lambda o: o, observations, labels, epochs=30, batch_size=200,
                     learning_rate=3e-3, seed=0)  # fmt: skip
    after = float(np.mean((model.predict(observations, deterministic=True)[0] - labels) ** 2))
    assert loss < 0.01 and after < 0.01 < 0.1 * before


def test_weighted_fit_lands_on_the_weighted_mean_of_conflicting_labels():
    import stable_baselines3 as sb3

    from perch_gym.sb3 import make_perch_vec_env

    venv = make_perch_vec_env("perch_gym/PerchWall-v0", n_envs=1, seed=0)
    model = sb3.PPO("MlpPolicy", venv, device="cpu", seed=0, policy_kwargs={"net_arch": [64, 64]})
    # One observation labelled 0.6 (weight 1) and -0.4 (weight 0.25): the weighted least-squares
    # answer is (1 * 0.6 + 0.25 * -0.4) / 1.25 = 0.4; unweighted it would be 0.1.
    observations = np.zeros((400, 32), dtype=np.float32)
    labels = np.where(np.arange(400)[:, None] % 2 == 0, 0.6, -0.4).astype(np.float32) * np.ones(4)
    weights = np.where(np.arange(400) % 2 == 0, 1.0, 0.25)
    fit_actor(model, lambda o: o, observations, labels, epochs=60, batch_size=400,
              learning_rate=3e-3, seed=0, weights=weights)  # fmt: skip
    mean = model.predict(observations[:1], deterministic=True)[0][0]
    np.testing.assert_allclose(mean, 0.4, atol=0.02)


def test_a_run_resumes_with_its_rounds_and_saves_a_loadable_policy(tmp_path):
    card = imitate(small_run(tmp_path, "--rounds", "1", "--perched-weight", "0.5"))
    out = tmp_path / "run"
    state = json.loads((out / "state.json").read_text())
    assert state["rounds_flown"] == 1 and state["fitted"]
    samples = state["samples"]
    assert card["labelled_states"] == samples and card["evaluation"]["episodes"] == 1
    assert card["env_kwargs"]["action_type"] == "rates"
    assert card["algorithm"] == "dagger" and card["sb3_class"] == "ppo"  # load_policy reads the class
    # Resumed with a later goal, it flies only the missing round and keeps the data.
    imitate(
        build_parser().parse_args(["--out", str(out), "--resume", "--rounds", "2", "--final-episodes", "1"])
    )
    state = json.loads((out / "state.json").read_text())
    assert state["rounds_flown"] == 2 and state["samples"] > samples
    assert state["config"]["perched_weight"] == 0.5  # the run's own setting, not the default
    assert len(np.load(out / "data.npz")["labels"]) == state["samples"]
    assert sorted(p.name for p in (out / "rounds").glob("*.zip")) == ["round_1.zip", "round_2.zip"]
    rows = (out / "progress.csv").read_text().strip().splitlines()
    assert rows[0].startswith("timesteps,wall_clock_s,success_rate") and len(rows) == 1 + 3
    policy = load_policy(out / "model.zip")
    action, _ = policy.predict(np.zeros((3, 32), dtype=np.float32))
    assert action.shape == (3, 4) and np.all(np.abs(action) <= 1.0)


def test_hindsight_hold_labels_give_one_hold_throttle_per_episode(tmp_path):
    def run(out, *extra):
        return imitate(build_parser().parse_args(
            ["--env", "perch_gym/PerchCeiling-v0", "--expert-episodes", "1", "--rounds", "0",
             "--hold-labels", "hindsight", "--final-episodes", "1", "--out", str(tmp_path / out), *extra]
        ))  # fmt: skip

    card = run("run")
    assert "without timers" in card["method"]
    with np.load(tmp_path / "run" / "data.npz") as data:
        observations, labels = data["observations"], data["labels"]
    still = still_on_four_pads(observations, 0.05)
    assert still.sum() > 500  # most of a perched episode
    held = np.unique(labels[still], axis=0)
    assert held.shape == (1, 4) and np.all(held[0, 1:] == 0.0) and 0.0 < held[0, 0] < 0.6
    # With a margin, the same episode's holds are that much higher (the same seed, so the same vehicle).
    run("margin", "--hold-margin", "0.05")
    with np.load(tmp_path / "margin" / "data.npz") as data:
        np.testing.assert_allclose(np.unique(data["labels"][still][:, 0]), held[0, 0] + 0.05, atol=1e-6)
    assert not np.allclose(labels[~still], held[0])  # the flight keeps the pipeline's labels
    with pytest.raises(UsageError, match="--dataset"):
        imitate(build_parser().parse_args(["--dataset", "x", "--hold-labels", "hindsight", "--out", "y"]))


def test_bad_settings_name_the_setting():
    with pytest.raises(ValueError, match="rounds"):
        ImitationConfig(rounds=-1)
    with pytest.raises(ValueError, match="expert_share"):
        ImitationConfig(expert_share=1.5)
    with pytest.raises(ValueError, match="perched_weight"):
        ImitationConfig(perched_weight=0.0)
    with pytest.raises(ValueError, match="hold_labels"):
        ImitationConfig(hold_labels="timers")
    with pytest.raises(ValueError, match="hold_margin"):
        ImitationConfig(hold_margin=-0.1)


def _episodes_only_memory_can_label(rng, count: int, steps: int):
    """Episodes whose every label is half the sign of the first observation's feature 0; the rest is noise."""
    episodes = []
    for _ in range(count):
        obs = rng.normal(scale=0.3, size=(steps, 32)).astype(np.float32)
        sign = rng.choice([-1.0, 1.0])
        obs[0, 0] = 2.0 * sign
        episodes.append((obs, np.full((steps, 4), 0.5 * sign, dtype=np.float32)))
    return episodes


def test_the_lstm_fit_learns_a_label_that_only_memory_can_give():
    # One observation alone says nothing after the first step, so the best network without
    # memory predicts 0 there (mean squared error 0.25). Windows of 10 of the 30 steps: the
    # memory must pass from window to window. Checked on episodes the fit has not seen.
    sb3_contrib = pytest.importorskip("sb3_contrib")

    from perch_gym.sb3 import make_perch_vec_env
    from perch_gym.train.sequence_fit import fit_recurrent_actor

    venv = make_perch_vec_env("perch_gym/PerchWall-v0", n_envs=1, seed=0)
    kwargs = {"lstm_hidden_size": 32, "net_arch": [32]}
    model = sb3_contrib.RecurrentPPO("MlpLstmPolicy", venv, device="cpu", seed=0, policy_kwargs=kwargs)
    rng = np.random.default_rng(0)
    loss = fit_recurrent_actor(
        model, lambda o: o, _episodes_only_memory_can_label(rng, 256, 30), epochs=30, batch_episodes=32,
        window=10, learning_rate=3e-3, perched_weight=1.0, seed=0,
    )  # fmt: skip
    assert loss < 0.02
    # Flown step by step through predict, with the state carried, on new episodes.
    errors = []
    for obs, labels in _episodes_only_memory_can_label(rng, 8, 30):
        state = None
        for t in range(len(obs)):
            action, state = model.predict(obs[t : t + 1], state, np.array([t == 0]), deterministic=True)
            errors.append(float(np.mean((action[0] - labels[t]) ** 2)))
    assert np.mean(errors[1:]) < 0.03 < 0.25


def test_an_lstm_student_resumes_with_its_episodes_and_saves_a_recurrent_policy(tmp_path):
    pytest.importorskip("sb3_contrib")
    from perch_gym.sb3.memory import is_recurrent

    card = imitate(small_run(tmp_path, "--student", "lstm", "--rounds", "1", "--first-epochs", "2"))
    out = tmp_path / "run"
    assert card["sb3_class"] == "recurrentppo" and "truncated back-propagation" in card["method"]
    imitate(
        build_parser().parse_args(["--out", str(out), "--resume", "--rounds", "2", "--final-episodes", "1"])
    )
    state = json.loads((out / "state.json").read_text())
    data = np.load(out / "data.npz")
    # Round 0's 2 episodes and one per round: each episode's length kept, summing to the states.
    assert len(data["episode_lengths"]) == 2 + 2 and data["episode_lengths"].sum() == state["samples"]
    assert state["config"]["student"] == "lstm"
    policy = load_policy(out / "model.zip")
    assert is_recurrent(policy)
    action, memory = policy.predict(np.zeros((3, 32), dtype=np.float32), None, np.ones(3, bool))
    assert action.shape == (3, 4) and memory[0].shape[1] == 3


def test_a_history_student_fits_the_stacks_it_flies_with_and_loads_as_a_history_policy(tmp_path):
    from pathlib import Path

    from perch_gym.sb3.memory import ObservationHistory, is_recurrent
    from perch_gym.train.imitation import DaggerRun, _checked_config, _restore_or_start, load_hyperparams

    card = imitate(small_run(tmp_path, "--history", "3", "--rounds", "1", "--first-epochs", "2"))
    out = tmp_path / "run"
    assert card["history"] == 3 and card["sb3_class"] == "ppo"
    policy = load_policy(out / "model.zip")
    assert is_recurrent(policy) and policy.normalisation.obs_mean.shape == (96,)
    # The fit's inputs are what the policy stacks in flight, episode by episode.
    args = build_parser().parse_args(
        ["--out", str(out), "--resume", "--rounds", "1", "--final-episodes", "1"]
    )
    saved = json.loads((out / "state.json").read_text())
    _restore_or_start(args, saved)
    config = _checked_config(args)
    run = DaggerRun(args, config, load_hyperparams("ppo", args.env, Path(args.hyperparams_file)))
    run.resume(saved)
    inputs, history, row = run.inputs(), ObservationHistory(3, 32), 0
    for length in run.lengths:
        state = None
        for t in range(length):
            expected, state = history.stack(run.observations[row], state, np.array([t == 0]))
            np.testing.assert_array_equal(inputs[row], expected)
            row += 1
    run.close()
    with pytest.raises(UsageError, match="--history"):
        imitate(small_run(tmp_path / "lstm", "--student", "lstm", "--history", "2"))
