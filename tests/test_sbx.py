"""SBX learners: perch-gym train runs them, their zips hold no pickle, loading rebuilds them exactly."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

pytest.importorskip("sbx")

import jax  # noqa: E402

import perch_gym  # noqa: E402, F401
from perch_gym.policies import load_policy  # noqa: E402
from perch_gym.sb3.sb3_zip import algorithm_in_zip, load_model  # noqa: E402
from perch_gym.sb3.sbx_zip import STATES, build_sbx_model, sbx_model_bytes  # noqa: E402
from perch_gym.train.cli import build_parser, train  # noqa: E402
from perch_gym.train.run_files import model_bytes  # noqa: E402

SMALL = {"learning_starts": 64, "batch_size": 32, "train_freq": 1, "gradient_steps": 1,
         "buffer_size": 2000, "policy_kwargs": "dict(net_arch=[32, 32])"}  # fmt: skip


def flat(tree) -> np.ndarray:
    return np.concatenate([np.ravel(leaf) for leaf in jax.tree_util.tree_leaves(tree)])


def observations(n=6):
    return np.random.default_rng(1).normal(size=(n, 32)).astype(np.float32)


@pytest.fixture(scope="module")
def crossq(tmp_path_factory):
    """A CrossQ model after a few hundred steps of learning, and its saved zip."""
    from perch_gym.sb3 import make_perch_vec_env

    venv = make_perch_vec_env("perch_gym/PerchCeiling-v0", n_envs=2, seed=0, action_type="attitude")
    model = build_sbx_model("sbx_crossq", SMALL, venv, seed=0)
    model.learn(200)
    path = tmp_path_factory.mktemp("sbx") / "crossq.zip"
    path.write_bytes(model_bytes(model))
    return model, path


def test_a_saved_model_acts_exactly_as_before_and_keeps_its_step_counts(crossq):
    model, path = crossq
    loaded = load_model(path)
    actions = model.predict(observations(), deterministic=True)[0]
    np.testing.assert_array_equal(loaded.predict(observations(), deterministic=True)[0], actions)
    assert type(loaded).__name__ == "CrossQ" and algorithm_in_zip(path) == "sbx_crossq"
    assert (loaded.num_timesteps, loaded._n_updates) == (model.num_timesteps, model._n_updates)
    assert model.num_timesteps == 200 and model._n_updates > 0
    # The critics' batch-renorm statistics and the optimiser's moments come back too (exact resume).
    saved, restored = model.policy.qf_state, loaded.policy.qf_state
    for a, b in ((saved.batch_stats, restored.batch_stats), (saved.opt_state, restored.opt_state)):
        np.testing.assert_array_equal(flat(a), flat(b))


def test_the_zip_holds_json_and_msgpack_only(crossq):
    _, path = crossq
    with zipfile.ZipFile(path) as archive:
        assert sorted(archive.namelist()) == ["data", STATES]
        data = json.loads(archive.read("data"))
        states = archive.read(STATES)
    assert data["format"] == "perch_gym-sbx-1" and data["hyperparameters"]["batch_size"] == 32
    assert b"cloudpickle" not in states and b"\x80\x04\x95" not in states  # no pickle protocol-4 frame


def test_states_that_do_not_fit_the_hyperparameters_are_refused_by_name(crossq):
    _, path = crossq
    wider = {**SMALL, "policy_kwargs": "dict(net_arch=[64, 64])"}
    with pytest.raises(ValueError, match=r"crossq\.zip.*do not fit a sbx_crossq model.*shape"):
        load_model(path, hyperparams=wider)


@pytest.mark.slow  # two more JIT compilations (about 20 s)
def test_sbx_sac_and_tqc_round_trip_too(tmp_path):
    for algo in ("sbx_sac", "sbx_tqc"):
        model = build_sbx_model(algo, SMALL, seed=3)
        path = tmp_path / f"{algo}.zip"
        path.write_bytes(sbx_model_bytes(model, algo))
        np.testing.assert_array_equal(
            load_model(path, algorithm=algo).predict(observations(), deterministic=True)[0],
            model.predict(observations(), deterministic=True)[0],
        )
        with pytest.raises(ValueError, match="not SAC"):
            load_model(path, algorithm="sac")


@pytest.mark.slow
def test_perch_gym_train_runs_resumes_and_carries_a_card(tmp_path, make_env):
    import yaml

    hyperparams = tmp_path / "crossq.yml"
    hyperparams.write_text(yaml.safe_dump({"perch_gym/PerchCeiling-v0": {**SMALL, "normalize": True}}))
    out = tmp_path / "run"
    common = ["--out", str(out), "--checkpoint-every", "200", "--eval-every", "200", "--eval-episodes", "2",
              "--final-episodes", "2"]  # fmt: skip
    first = build_parser().parse_args(
        [
            "--algo",
            "sbx_crossq",
            "--hyperparams",
            str(hyperparams),
            "--n-envs",
            "2",
            "--timesteps",
            "400",
            "--threads",
            "1,1",
            *common,
        ]  # fmt: skip
    )
    card = train(first)
    assert card["algorithm"] == "sbx_crossq" and card["threads"] == {"learner": 1, "step": 1}
    card = train(build_parser().parse_args(["--resume", "--timesteps", "800", *common]))
    assert card["timesteps"] == 800
    policy = load_policy(out / "model.zip")
    obs, _ = make_env("perch_gym/PerchCeiling-v0", action_type="attitude").reset(seed=0)
    assert policy.make_env().action_space.contains(np.asarray(policy.predict(obs)[0], dtype=np.float32))
