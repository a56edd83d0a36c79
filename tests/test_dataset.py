"""perch-gym dataset: the scripted pipeline's episodes as a Minari dataset, and imitate reading it."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

minari = pytest.importorskip("minari")
pytest.importorskip("h5py")

import perch_gym  # noqa: E402, F401
from perch_gym import cli  # noqa: E402
from perch_gym.baselines import dataset as maker  # noqa: E402

INCLINES = (60.0, 120.0)
EPISODE_SECONDS = 1.0  # the flip or the trajectory's start: 100 steps at 100 Hz
STEPS = round(EPISODE_SECONDS * 100)


def make(dataset_id, *extra, episodes=3, inclines=INCLINES, seconds=EPISODE_SECONDS):
    argv = ["dataset", "--inclines", *map(str, inclines), "--episodes", str(episodes),
            "--dataset-id", dataset_id, "--episode-seconds", str(seconds), *extra]  # fmt: skip
    return cli.main(argv)


@pytest.fixture(scope="module")
def datasets_root(tmp_path_factory):
    """A private MINARI_DATASETS_PATH for the module, holding one dataset made by the command."""
    root = tmp_path_factory.mktemp("minari")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("MINARI_DATASETS_PATH", str(root))
        assert make("perch_gym/test-v0") == 0
        yield root


@pytest.fixture
def made(datasets_root):
    return minari.load_dataset("perch_gym/test-v0")


def test_dataset_loads_with_the_episodes_asked_for(made):
    assert made.total_episodes == 3 and len(list(made.iterate_episodes())) == 3
    for k, episode in enumerate(made.iterate_episodes()):
        steps = len(episode.actions)
        assert episode.observations.shape == (steps + 1, 32) and episode.actions.shape == (steps, 4)
        assert episode.rewards.shape == episode.terminations.shape == episode.truncations.shape == (steps,)
        for values in (episode.observations, episode.actions, episode.rewards):
            assert np.all(np.isfinite(values))
        assert np.all(np.abs(episode.actions) <= 1.0)  # as the env applied them
        # The episode ends at its last step and not before: a crash, or the time limit at STEPS.
        ended = episode.terminations | episode.truncations
        assert ended[-1] and not ended[:-1].any()
        assert episode.terminations[-1] or steps == STEPS
        # Infos for the reset and every step; episode k at inclines[k % 2].
        assert set(episode.infos) == set(maker.INFO_KEYS)
        assert all(len(v) == steps + 1 for v in episode.infos.values())
        np.testing.assert_allclose(episode.infos["incline_deg"], INCLINES[k % 2], atol=1e-9)


def test_metadata_and_reference_scores(made):
    meta = made.storage.metadata
    assert meta["algorithm_name"] == maker.ALGORITHM_NAME and "perch_gym" in meta["code_permalink"]
    returns = [float(np.sum(e.rewards)) for e in made.iterate_episodes()]
    # The pipeline's reference is the mean return of the episodes themselves (3 < REFERENCE_EPISODES).
    assert meta["num_episodes_average_score"] == 3
    assert meta["ref_max_score"] == pytest.approx(np.mean(returns), rel=1e-9)
    # Uniform random actions crash or drift within the second: well below the pipeline.
    assert meta["ref_min_score"] < meta["ref_max_score"] - 1.0
    np.testing.assert_allclose(minari.get_normalized_score(made, np.array(returns)).mean(), 1.0, atol=1e-6)


def test_recovered_env_replays_the_episodes(made):
    env = made.recover_environment()
    base = env.unwrapped
    assert base.incline_range_deg == INCLINES and base.action_type == "rates"
    assert base.config.max_episode_seconds == EPISODE_SECONDS
    seeds = [m["seed"] for m in made.storage.get_episode_metadata(range(made.total_episodes))]
    assert seeds == [maker.episode_seed(0, k) for k in range(3)]
    # From the episode's seed at its incline, its actions give back its observations.
    episode = made[1]
    base.configure_start(incline_deg=float(episode.infos["incline_deg"][0]))
    obs, _ = env.reset(seed=seeds[1])
    replayed = [obs] + [env.step(action)[0] for action in episode.actions]
    np.testing.assert_allclose(np.array(replayed), episode.observations, atol=1e-6)


def test_same_seed_same_dataset_other_seed_other_dataset(datasets_root, made):
    assert make("perch_gym/again-v0") == 0 and make("perch_gym/other-v0", "--seed", "1") == 0
    again, other = minari.load_dataset("perch_gym/again-v0"), minari.load_dataset("perch_gym/other-v0")
    for a, b in zip(made.iterate_episodes(), again.iterate_episodes()):
        for field in ("observations", "actions", "rewards", "terminations", "truncations"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
        for key in maker.INFO_KEYS:
            np.testing.assert_array_equal(a.infos[key], b.infos[key])
    # The start noise differs with the seed.
    assert not np.allclose(made[0].observations[0], other[0].observations[0])


@pytest.mark.parametrize(
    "argv, named",
    [
        (["--episodes", "0"], "--episodes"),
        (["--episodes", "100001"], "--episodes"),
        (["--inclines", "200"], "--inclines"),
        (["--inclines", "-5"], "--inclines"),
        (["--episode-seconds", "0"], "--episode-seconds"),
        (["--seed", "-1"], "--seed"),
        (["--dataset-id", "perch_gym/no_version"], "--dataset-id"),
        (["--dataset-id", "bad id!-v0"], "--dataset-id"),
        (["--dataset-id", "perch_gym/test-v0"], "--dataset-id"),  # taken by the module's dataset
    ],
)
def test_bad_arguments_fail_before_any_work(datasets_root, made, monkeypatch, capsys, argv, named):
    monkeypatch.setattr(maker, "fly_episode", _no_flying)
    defaults = {"--inclines": ["90"], "--episodes": ["2"], "--dataset-id": ["perch_gym/bad-v0"]}
    defaults.update({argv[0]: argv[1:]})
    command = ["dataset", *[x for key, values in defaults.items() for x in (key, *values)]]
    before = sorted(os.listdir(datasets_root / "perch_gym"))
    assert cli.main(command) == 2
    error = capsys.readouterr().err
    assert named in error
    assert sorted(os.listdir(datasets_root / "perch_gym")) == before
    assert len(minari.load_dataset("perch_gym/test-v0")) == 3  # the taken id is untouched


def test_bad_range_names_the_allowed_range(datasets_root, capsys):
    assert make("perch_gym/bad-v0", episodes=0) == 2
    assert "[1, 100000]" in capsys.readouterr().err


def test_interrupted_run_leaves_no_dataset(datasets_root, monkeypatch):
    real = maker.fly_episode
    flown = []

    def interrupted(*args, **kwargs):
        if len(flown) == 2:
            raise KeyboardInterrupt
        flown.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(maker, "fly_episode", interrupted)
    with pytest.raises(KeyboardInterrupt):
        make("perch_gym/cut-v0", seconds=0.2)
    assert len(flown) == 2
    assert not (datasets_root / "perch_gym" / "cut-v0").exists()
    assert not [p for p in os.listdir(datasets_root) if p.startswith(".")]  # no staging folder left
    assert "perch_gym/cut-v0" not in minari.list_local_datasets()


def _no_flying(*args, **kwargs):
    raise AssertionError("a bad argument must fail before any episode is flown")


# ------------------------------------------------------------ imitate --dataset
def test_imitate_reads_the_dataset_as_round_zero(made):
    from perch_gym.train.imitation import episodes_from_dataset

    episodes, spec = episodes_from_dataset("perch_gym/test-v0")
    assert spec.id == maker.ENV_ID and spec.kwargs["incline_deg"] == list(INCLINES)
    for mine, theirs in zip(episodes, made.iterate_episodes()):
        np.testing.assert_array_equal(mine["observations"], theirs.observations[:-1])
        np.testing.assert_array_equal(mine["labels"], theirs.actions)
        assert mine["return"] == pytest.approx(float(np.sum(theirs.rewards)))


def test_behaviour_cloning_from_the_dataset_gives_a_loadable_policy(made, tmp_path):
    pytest.importorskip("stable_baselines3")
    from perch_gym.policies import load_policy
    from perch_gym.train.imitation import build_parser, imitate

    out = tmp_path / "bc"
    args = build_parser().parse_args(
        ["--dataset", "perch_gym/test-v0", "--rounds", "0", "--final-episodes", "1", "--out", str(out)]
    )
    card = imitate(args)
    states = sum(len(e.actions) for e in made.iterate_episodes())
    assert card["labelled_states"] == states and card["env_id"] == maker.ENV_ID
    assert card["env_kwargs"]["incline_deg"] == list(INCLINES)  # the dataset's env by default
    assert card["method"].startswith("Behaviour cloning") and "perch_gym/test-v0" in card["method"]
    policy = load_policy(out / "model.zip")
    action, _ = policy.predict(made[0].observations[:5], deterministic=True)
    assert action.shape == (5, 4) and np.all(np.isfinite(action))
    assert json.loads((out / "state.json").read_text())["args"]["dataset"] == "perch_gym/test-v0"


def test_imitate_refuses_a_dataset_of_another_action_type(made, tmp_path):
    pytest.importorskip("stable_baselines3")
    from perch_gym.train.imitation import build_parser, imitate

    args = build_parser().parse_args(
        ["--dataset", "perch_gym/test-v0", "--env-kwargs", '{"action_type": "attitude"}',
         "--rounds", "0", "--out", str(tmp_path / "bc")]
    )  # fmt: skip
    with pytest.raises(ValueError, match="--dataset perch_gym/test-v0 was flown with action_type 'rates'"):
        imitate(args)
