"""`perch-gym train` stages PPO on the wall and the ground with the reverse curriculum unless told not to."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import pytest

from perch_gym.envs.task import TaskConfig
from perch_gym.train.cli import build_parser
from perch_gym.train.curriculum import load_curriculum
from perch_gym.train.training import check_arguments, restore_settings


def settled(argv: list[str], tmp_path: Path):
    """The run's arguments as a fresh run fills them in (nothing trained)."""
    args = build_parser().parse_args([*argv, "--out", str(tmp_path / "run")])
    check_arguments(args)
    restore_settings(args)
    return args


@pytest.mark.parametrize("env_id", ["perch_gym/PerchWall-v0", "perch_gym/PerchGround-v0"])
def test_ppo_on_the_wall_and_the_ground_gets_the_reverse_curriculum(tmp_path, env_id):
    args = settled(["--algo", "ppo", "--env", env_id, "--seed", "3"], tmp_path)
    assert Path(args.curriculum).name == "curriculum_reverse.yml" and Path(args.curriculum).is_file()
    curriculum = load_curriculum(env_id, Path(args.curriculum))
    first, last = curriculum.stages[0], {}
    for stage in curriculum.stages:  # a key a stage leaves out keeps the stage before's value
        last.update(stage)
    assert first["start_attitude"] == 1.0 and first["start_distance"] < last["start_distance"]
    # The last stage is the id's own task: level hover at the default distance, randomised.
    assert last["incline_deg"] == gym.spec(env_id).kwargs["incline_deg"]
    assert last["start_distance"] == TaskConfig.start_distance and last["start_attitude"] == 0.0
    assert last["reset_noise_scale"] == TaskConfig.reset_noise_scale and last["randomize"] is True


@pytest.mark.parametrize(
    "argv",
    [
        ["--algo", "ppo", "--env", "perch_gym/PerchWall-v0", "--curriculum", "none"],
        ["--algo", "ppo", "--env", "perch_gym/PerchCeiling-v0"],
        ["--algo", "sac", "--env", "perch_gym/PerchWall-v0"],
    ],
)
def test_no_curriculum_where_none_is_asked_for_or_set(tmp_path, argv):
    assert settled(argv, tmp_path).curriculum is None
