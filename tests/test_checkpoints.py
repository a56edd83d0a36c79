"""Checkpoints and resume: each checkpoint whole or not at all; resumed runs end where whole ones do.

The runs are tiny: PPO with 2 vehicles and 64 steps per vehicle per rollout
(128 env steps per update), 1 s episodes.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402

from perch_gym.sb3.normalisation import Normalisation  # noqa: E402
from perch_gym.train import cli as train_cli  # noqa: E402
from perch_gym.train.checkpoints import checkpoints, latest_checkpoint, write_checkpoint  # noqa: E402
from perch_gym.train.cli import build_parser, load_hyperparams, train  # noqa: E402

ROLLOUT = 128  # env steps per PPO update here


@pytest.fixture(autouse=True)
def one_torch_thread():
    """Tiny networks: torch's thread pool only costs time here (about 3x on 2 cores)."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def tiny_args(tmp_path, out, *extra):
    block = load_hyperparams("ppo", "perch_gym/PerchCeiling-v0")
    block.update({"n_steps": ROLLOUT // 2, "batch_size": 64, "n_epochs": 1})
    import yaml

    path = tmp_path / "tiny.yml"
    path.write_text(yaml.safe_dump({"perch_gym/PerchCeiling-v0": block}))
    return build_parser().parse_args(
        [
            "--out", str(out), "--hyperparams", str(path), "--n-envs", "2",
            "--env-kwargs", '{"max_episode_seconds": 1.0}',
            "--eval-episodes", "2", "--final-episodes", "2", *extra,
        ]
    )  # fmt: skip


class Killed(Exception):
    """Stands for the process being killed."""


class KillAt(BaseCallback):
    def __init__(self, steps):
        super().__init__()
        self.steps = steps

    def _on_step(self):
        if self.num_timesteps >= self.steps:
            raise Killed
        return True


def train_killed_at(monkeypatch, args, steps):
    """Run ``args`` until ``steps`` env steps, where the run dies (in the middle of a rollout)."""
    original = train_cli.TrainingCallbacks.callbacks

    def with_killer(self, model, venv, demonstrations):
        callbacks = original(self, model, venv, demonstrations)
        callbacks.callbacks.append(KillAt(steps))
        return callbacks

    monkeypatch.setattr(train_cli.TrainingCallbacks, "callbacks", with_killer)
    with pytest.raises(Killed):
        train(args)
    monkeypatch.setattr(train_cli.TrainingCallbacks, "callbacks", original)


def evaluation_steps(out):
    with np.load(out / "eval" / "evaluations.npz") as data:
        return data["timesteps"].tolist()


def progress_steps(out):
    lines = (out / "progress.csv").read_text().splitlines()[1:]
    return [int(float(line.split(",")[0])) for line in lines]


def test_a_resumed_run_trains_as_far_as_an_uninterrupted_one_and_keeps_every_evaluation(
    tmp_path, monkeypatch
):
    # 300 steps: SB3 updates until it has passed them, 3 updates of 128 = 384 steps.
    cadence = ["--timesteps", "300", "--checkpoint-every", "96", "--eval-every", "128"]
    whole = train(tiny_args(tmp_path, tmp_path / "whole", *cadence))
    assert whole["timesteps"] == 3 * ROLLOUT
    assert evaluation_steps(tmp_path / "whole") == [128, 256, 384]

    cut = tmp_path / "cut"
    train_killed_at(monkeypatch, tiny_args(tmp_path, cut, *cadence), steps=200)  # during the second rollout
    assert [s for s, _ in checkpoints(cut)] == [128]  # taken after the first update, not at 96 or 192
    assert evaluation_steps(cut) == [128]
    resumed = train(build_parser().parse_args(["--out", str(cut), "--resume"]))
    assert resumed["timesteps"] == whole["timesteps"]
    assert evaluation_steps(cut) == evaluation_steps(tmp_path / "whole")
    assert progress_steps(cut) == progress_steps(tmp_path / "whole") == [128, 256, 384]


def test_resume_skips_a_checkpoint_cut_short_and_keeps_the_statistics(tmp_path, capsys):
    out = tmp_path / "run"
    train(
        tiny_args(tmp_path, out, "--timesteps", "512", "--checkpoint-every", "128", "--eval-every", "10000")
    )
    assert [s for s, _ in checkpoints(out)] == [512, 384, 256, 128]
    last, before = out / "checkpoints" / "step_512", out / "checkpoints" / "step_384"
    data = (last / "model.zip").read_bytes()
    (last / "model.zip").write_bytes(data[: len(data) // 2])  # the latest zip truncated
    (before / "model.vecnormalize.npz").unlink()  # the one before: its zip without its statistics
    # a run killed while writing a checkpoint leaves only a hidden staging folder (its pid ended)
    abandoned = out / "checkpoints" / ".staging-999999999-xyz"
    abandoned.mkdir()
    (abandoned / "model.zip").write_bytes(data)
    assert latest_checkpoint(out).name == "step_256"
    reported = capsys.readouterr().err
    assert "step_512 is incomplete (model.zip is not the file that was written" in reported
    assert "step_384 is incomplete (model.vecnormalize.npz is missing)" in reported

    at_256 = Normalisation.load(out / "checkpoints" / "step_256" / "model.vecnormalize.npz")
    card = train(build_parser().parse_args(["--out", str(out), "--resume", "--timesteps", "640"]))
    assert card["timesteps"] == 640
    assert not abandoned.exists()  # removed at the next checkpoint; nothing else hidden is left
    assert [p.name for p in (out / "checkpoints").iterdir() if p.name.startswith(".")] == []
    final = Normalisation.load(out / "model.vecnormalize.npz")
    # Statistics carried on from step 256: 384 steps of 2 vehicles, plus the 2 observations of the reset.
    assert final.obs_count == pytest.approx(at_256.obs_count + 384 + 2, abs=1e-9)
    assert latest_checkpoint(out).name == "step_640"


def test_a_checkpoint_folder_appears_whole_or_not_at_all(tmp_path, monkeypatch):
    import perch_gym.train.checkpoints as module

    calls = []

    def fail_on_second(path, content):
        calls.append(path)
        if len(calls) == 2:
            raise OSError("disk full")
        return original(path, content)

    original = module.write_bytes_atomic
    monkeypatch.setattr(module, "write_bytes_atomic", fail_on_second)
    with pytest.raises(OSError, match="disk full"):
        write_checkpoint(tmp_path, 100, {"model.zip": b"zip", "state.json": b"{}"})
    assert checkpoints(tmp_path) == [] and list((tmp_path / "checkpoints").iterdir()) == []
    monkeypatch.setattr(module, "write_bytes_atomic", original)
    folder = write_checkpoint(tmp_path, 100, {"model.zip": b"zip", "state.json": b"{}"})
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["files"]["model.zip"]["bytes"] == 3 and latest_checkpoint(tmp_path) == folder


def test_resume_with_nothing_to_resume_exits_2_saying_so(tmp_path, capsys):
    from perch_gym.cli import main

    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["train", "--out", str(empty), "--resume"]) == 2
    err = capsys.readouterr().err
    assert "nothing to resume in" in err and str(empty) in err and "Traceback" not in err
    assert list(empty.iterdir()) == []  # nothing started


def test_an_off_policy_buffer_and_its_random_state_come_back_on_resume(tmp_path):
    import stable_baselines3 as sb3

    from perch_gym.sb3 import make_perch_vec_env
    from perch_gym.train.replay_files import load_replay_buffer, replay_path, save_replay_buffer

    def sac():
        venv = make_perch_vec_env("perch_gym/PerchCeiling-v0", n_envs=2, seed=0, action_type="attitude")
        return sb3.SAC("MlpPolicy", venv, learning_starts=50, batch_size=16, buffer_size=1000, seed=0)

    model = sac()
    model.learn(300)
    save_replay_buffer(tmp_path, 300, model, keep_from=0)
    expected_draws = np.random.randint(0, 10**9, size=5)  # what sampling would draw next
    fresh = sac()
    assert load_replay_buffer(tmp_path, 300, fresh)
    saved, loaded = model.replay_buffer, fresh.replay_buffer
    assert (loaded.pos, loaded.full) == (saved.pos, saved.full) == (150, False)
    np.testing.assert_array_equal(loaded.observations[:150], saved.observations[:150])
    np.testing.assert_array_equal(loaded.rewards[:150], saved.rewards[:150])
    np.testing.assert_array_equal(np.random.randint(0, 10**9, size=5), expected_draws)
    # A newer checkpoint's buffer replaces those before the previous complete checkpoint.
    save_replay_buffer(tmp_path, 600, model, keep_from=450)
    assert not replay_path(tmp_path, 300).exists() and replay_path(tmp_path, 600).is_file()
    assert not load_replay_buffer(tmp_path, 900, fresh)  # none for that step: it refills
