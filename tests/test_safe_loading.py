"""Loading a policy runs nothing from its files; the shipped policies act exactly as before.

Each crafted file below carries a pickle whose unpickling creates a marker
file. The test that SB3's own loader (``allow_pickle=True``) does create it
shows the payload is live; the tests of the default loader then show it never
runs.
"""

from __future__ import annotations

import base64
import json
import pickle
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from perch_gym.policies import POLICY_DIR, load_policy  # noqa: E402
from perch_gym.sb3.normalisation import Normalisation, convert_pickle  # noqa: E402
from perch_gym.sb3.sb3_zip import algorithm_in_zip  # noqa: E402

RECORDED = Path(__file__).with_name("data") / "shipped_actions.npz"


class _Payload:
    """Unpickling this opens (creates) ``marker`` for writing."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return open, (str(self.marker), "w")


def _payload_b64(marker: Path) -> str:
    return base64.b64encode(pickle.dumps(_Payload(marker))).decode()


def _copy_policy(name: str, folder: Path, stem: str, stats: bool = True, card: bool = False) -> Path:
    """A shipped policy's zip (and, if asked, its statistics and card) under a new stem."""
    target = folder / f"{stem}.zip"
    shutil.copy(POLICY_DIR / f"{name}.zip", target)
    if stats:
        shutil.copy(POLICY_DIR / f"{name}.vecnormalize.npz", folder / f"{stem}.vecnormalize.npz")
    if card:
        shutil.copy(POLICY_DIR / f"{name}.json", folder / f"{stem}.json")
    return target


def _rewrite_data(path: Path, edit) -> None:
    """Rewrite the zip's ``data`` entry with ``edit(data)``; keep every other entry."""
    with zipfile.ZipFile(path) as archive:
        entries = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(entries["data"])
    edit(data)
    entries["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(path, "w") as archive:
        for name, content in entries.items():
            archive.writestr(name, content)


def _load_ignoring_errors(path: Path, **kwargs) -> None:
    """Load, where the payload's result (an open file) may well make the load fail afterwards."""
    try:
        load_policy(path, **kwargs)
    except ValueError:
        pass


def test_the_shipped_policies_act_exactly_as_they_did_with_the_pickles():
    recorded = np.load(RECORDED)
    names = sorted({key.split("/")[0] for key in recorded.files})
    assert names == sorted(p.stem for p in POLICY_DIR.glob("*.zip"))
    for name in names:
        policy = load_policy(name)
        observations = recorded[f"{name}/observations"]
        if policy.history is not None or policy.residual is not None:  # recorded: the network's input
            inputs = [policy.normalise(x) for x in observations]
            actions = np.array([policy.model.predict(x, deterministic=True)[0] for x in inputs])
        else:
            actions = np.array([policy.predict(obs)[0] for obs in observations])
        np.testing.assert_array_equal(actions, recorded[f"{name}/actions"], err_msg=name)


def test_the_shipped_statistics_files_hold_the_pickles_numbers(tmp_path):
    """The conversion reads back bit for bit (checked against a fresh pickle of known numbers)."""
    from stable_baselines3.common.vec_env import VecNormalize

    from perch_gym.sb3 import make_perch_vec_env

    venv = VecNormalize(make_perch_vec_env("perch_gym/PerchCeiling-v0", n_envs=2, seed=0, num_threads=1))
    rng = np.random.default_rng(0)
    venv.obs_rms.mean, venv.obs_rms.var, venv.obs_rms.count = rng.normal(size=32), rng.random(32), 123.25
    venv.ret_rms.mean, venv.ret_rms.var, venv.clip_obs = np.float64(-0.5), np.float64(2.5), 7.0
    venv.save(tmp_path / "m.vecnormalize.pkl")
    stats = Normalisation.load(convert_pickle(tmp_path / "m.vecnormalize.pkl"))
    np.testing.assert_array_equal(stats.obs_mean, venv.obs_rms.mean)
    np.testing.assert_array_equal(stats.obs_var, venv.obs_rms.var)
    assert (stats.obs_count, float(stats.ret_mean), float(stats.ret_var), stats.clip_obs) == (
        123.25, -0.5, 2.5, 7.0,
    )  # fmt: skip
    assert stats.gamma == venv.gamma and stats.epsilon == venv.epsilon and stats.training is True


def test_a_crafted_pickle_beside_a_zip_runs_nothing(tmp_path):
    marker = tmp_path / "pwned"
    zip_path = _copy_policy("ppo_PerchCeiling-v0", tmp_path, "ppo_mine", stats=False)
    (tmp_path / "ppo_mine.vecnormalize.pkl").write_bytes(pickle.dumps(_Payload(marker)))
    with pytest.raises(ValueError, match=r"ppo_mine\.vecnormalize\.pkl is a pickle.*allow_pickle"):
        load_policy(zip_path)
    assert not marker.exists()
    shutil.copy(POLICY_DIR / "ppo_PerchCeiling-v0.vecnormalize.npz", tmp_path / "ppo_mine.vecnormalize.npz")
    policy = load_policy(zip_path)  # the .npz is read; the pickle beside it is never opened
    assert policy.obs_mean is not None and not marker.exists()
    (tmp_path / "ppo_mine.vecnormalize.npz").unlink()
    _load_ignoring_errors(zip_path, allow_pickle=True)  # the opt-in does unpickle: the payload is live
    assert marker.exists()


@pytest.mark.parametrize("entry", ["observation_space", "lr_schedule", "policy_class", "_last_obs"])
def test_a_crafted_pickle_in_the_zip_runs_nothing(tmp_path, entry):
    marker = tmp_path / "pwned"
    zip_path = _copy_policy("ppo_PerchCeiling-v0", tmp_path, "ppo_mine")

    def plant(data):
        data[entry][":serialized:"] = _payload_b64(marker)

    _rewrite_data(zip_path, plant)
    policy = load_policy(zip_path)
    assert not marker.exists()
    obs = np.load(RECORDED)["ppo_PerchCeiling-v0/observations"][0]
    np.testing.assert_array_equal(policy.predict(obs)[0], load_policy("ppo_PerchCeiling-v0").predict(obs)[0])
    _load_ignoring_errors(zip_path, allow_pickle=True)  # SB3's own loading runs the payload
    assert marker.exists()


def test_an_unknown_pickled_entry_is_refused_by_name(tmp_path):
    marker = tmp_path / "pwned"
    zip_path = _copy_policy("ppo_PerchCeiling-v0", tmp_path, "ppo_mine")

    def plant(data):
        data["extra_state"] = {":type:": "<class 'object'>", ":serialized:": _payload_b64(marker)}

    _rewrite_data(zip_path, plant)
    with pytest.raises(ValueError, match=r"ppo_mine\.zip: its entry 'extra_state' is a pickle"):
        load_policy(zip_path)
    assert not marker.exists()


def test_the_algorithm_comes_from_the_zip_and_a_card_that_disagrees_is_named(tmp_path):
    sac_named_ppo = _copy_policy("sac_PerchCeiling-v0", tmp_path, "ppo_actually_sac")
    assert algorithm_in_zip(sac_named_ppo) == "sac"
    assert type(load_policy(sac_named_ppo).model).__name__ == "SAC"
    with_card = _copy_policy("sac_PerchCeiling-v0", tmp_path, "mislabelled", card=True)
    card = json.loads(with_card.with_suffix(".json").read_text())
    with_card.with_suffix(".json").write_text(json.dumps({**card, "algorithm": "ppo"}))
    with pytest.raises(
        ValueError, match=r"mislabelled\.zip holds a SAC model, but its card .*mislabelled\.json"
    ):
        load_policy(with_card)
    with pytest.raises(ValueError, match=r"holds a SAC model, not TD3"):
        from perch_gym.sb3.sb3_zip import load_model

        load_model(sac_named_ppo, "td3")


def test_a_corrupt_card_or_statistics_file_is_named(tmp_path):
    zip_path = _copy_policy("ppo_PerchCeiling-v0", tmp_path, "ppo_mine")
    zip_path.with_suffix(".json").write_text("{not json")
    with pytest.raises(ValueError, match=r"ppo_mine\.json is not a readable policy card"):
        load_policy(zip_path)
    zip_path.with_suffix(".json").unlink()
    (tmp_path / "ppo_mine.vecnormalize.npz").write_bytes(b"garbage")
    with pytest.raises(
        ValueError, match=r"ppo_mine\.vecnormalize\.npz is not a perch_gym normalisation file"
    ):
        load_policy(zip_path)


@pytest.mark.parametrize("use_sde", [False, True])
def test_a_tqc_model_loads_without_pickles_and_acts_as_sb3_loads_it(tmp_path, use_sde):
    # TQC (sb3-contrib) saves its "auto" entropy target as a pickled numpy float: the safe
    # loader rebuilds it (-4 for the four actions) and the model must act as the pickle's does.
    sb3_contrib = pytest.importorskip("sb3_contrib")
    from perch_gym.sb3 import make_perch_vec_env
    from perch_gym.sb3.sb3_zip import load_model

    hyperparams = {"policy_kwargs": "dict(net_arch=[32, 32], n_critics=2, n_quantiles=5)", "use_sde": use_sde}
    venv = make_perch_vec_env("perch_gym/PerchCeiling-v0", n_envs=2, seed=0)
    model = sb3_contrib.TQC(
        "MlpPolicy",
        venv,
        seed=0,
        device="cpu",
        use_sde=use_sde,
        policy_kwargs=dict(net_arch=[32, 32], n_critics=2, n_quantiles=5),
    )
    path = tmp_path / "tqc.zip"
    model.save(path)
    venv.close()
    assert algorithm_in_zip(path) == "tqc"
    safe = load_model(path, "tqc", hyperparams=hyperparams)
    pickled = load_model(path, "tqc", allow_pickle=True)
    assert safe.target_entropy == pytest.approx(-4.0)
    observations = np.random.default_rng(1).uniform(-1.0, 1.0, (64, safe.observation_space.shape[0]))
    np.testing.assert_array_equal(
        safe.predict(observations, deterministic=True)[0],
        pickled.predict(observations, deterministic=True)[0],
    )


def _edit_stats(path: Path, **changes) -> None:
    """Rewrite a statistics file with some fields replaced."""
    with np.load(path) as data:
        fields = {name: data[name] for name in data.files}
    np.savez(path, **{**fields, **{k: np.asarray(v) for k, v in changes.items()}})


def _nested_data(zip_path: Path) -> None:
    """400 KB of nested JSON lists as the zip's data entry (deeper than Python's parser recurses)."""
    with zipfile.ZipFile(zip_path) as archive:
        entries = {name: archive.read(name) for name in archive.namelist()}
    entries["data"] = b"[" * 200_000 + b"]" * 200_000
    with zipfile.ZipFile(zip_path, "w") as archive:
        for name, content in entries.items():
            archive.writestr(name, content)


def _npy_as_npz(zip_path: Path) -> None:
    """A plain ``.npy`` array under the statistics' name."""
    with open(zip_path.with_suffix(".vecnormalize.npz"), "wb") as handle:
        np.save(handle, np.zeros(32))


# Each: what is done to a copy of a shipped policy, and the error that must name the file.
BAD_FILES = {
    "npy_as_npz": (
        _npy_as_npz,
        r"ppo_mine\.vecnormalize\.npz is not a perch_gym normalisation file",
    ),
    "truncated_npz": (
        lambda z: z.with_suffix(".vecnormalize.npz").write_bytes(
            z.with_suffix(".vecnormalize.npz").read_bytes()[:1000]
        ),
        r"ppo_mine\.vecnormalize\.npz is not a perch_gym normalisation file",
    ),
    "unknown_env_id": (
        lambda z: z.with_suffix(".json").write_text(json.dumps({"env_id": "perch_gym/Nowhere-v0"})),
        r"ppo_mine\.json: its env_id 'perch_gym/Nowhere-v0' is not a registered Gymnasium id",
    ),
    "nested_json_data": (_nested_data, r"ppo_mine\.zip is not an SB3 model zip \(its data entry is nested"),
    "evil_action_type": (
        lambda z: z.with_suffix(".json").write_text(json.dumps({"env_kwargs": {"action_type": "evil"}})),
        r"ppo_mine\.json: its action_type must be one of \('rates', 'attitude', 'motors'\), got 'evil'",
    ),
    "dqn_card": (
        lambda z: z.with_suffix(".json").write_text(json.dumps({"algorithm": "dqn"})),
        r"ppo_mine\.json: its algorithm 'dqn' is not an algorithm perch_gym loads",
    ),
    "five_statistics": (
        lambda z: _edit_stats(z.with_suffix(".vecnormalize.npz"), obs_mean=np.zeros(5), obs_var=np.ones(5)),
        r"ppo_mine\.vecnormalize\.npz: the statistics are of 5 observations, perch_gym's observation has 32",
    ),
    "nan_epsilon": (
        lambda z: _edit_stats(z.with_suffix(".vecnormalize.npz"), epsilon=np.nan),
        r"ppo_mine\.vecnormalize\.npz: epsilon must be in \[0.0, 1.0\], got nan",
    ),
    "nan_clip_obs": (
        lambda z: _edit_stats(z.with_suffix(".vecnormalize.npz"), clip_obs=np.nan),
        r"ppo_mine\.vecnormalize\.npz: clip_obs must be > 0 \(inf: no clipping\), got nan",
    ),
    "array_count": (
        lambda z: _edit_stats(z.with_suffix(".vecnormalize.npz"), obs_count=np.ones(3)),
        r"ppo_mine\.vecnormalize\.npz: obs_count must be a single value, got an array of shape \(3,\)",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_a_file_that_cannot_load_or_cannot_fly_is_a_value_error_naming_it(tmp_path, case):
    """Each was a TypeError, BadZipFile, NameNotFound or RecursionError, or loaded and flew 0%."""
    spoil, message = BAD_FILES[case]
    zip_path = _copy_policy("ppo_PerchCeiling-v0", tmp_path, "ppo_mine")
    spoil(zip_path)
    with pytest.raises(ValueError, match=message):
        load_policy(zip_path)


def test_a_zip_entry_larger_than_its_limit_is_refused_before_it_is_read(tmp_path, monkeypatch):
    from perch_gym.sb3 import sb3_zip

    zip_path = _copy_policy("ppo_PerchCeiling-v0", tmp_path, "ppo_mine")
    huge = tmp_path / "ppo_huge.zip"  # 65 MiB of zeros, deflated to ~64 KB
    with zipfile.ZipFile(huge, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("data", b" " * (sb3_zip.DATA_ENTRY_LIMIT + 1))
    with pytest.raises(ValueError, match=r"ppo_huge\.zip: its entry 'data' is 67108865 bytes .* 64 MiB"):
        load_policy(huge)
    monkeypatch.setattr(sb3_zip, "ENTRY_LIMIT", 50_000)  # below policy.pth's 56,572 bytes
    with pytest.raises(ValueError, match=r"ppo_mine\.zip: its entry 'policy\.pth' is 56572 bytes"):
        load_policy(zip_path)
