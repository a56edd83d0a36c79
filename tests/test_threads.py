"""The thread policy (--threads, one thread each by default, on the card) and --profile's split."""

from __future__ import annotations

import json

import numba
import pytest

from perch_gym.envs.vector import PerchVectorEnv
from perch_gym.util.threads import DEFAULT, Threads, parse_threads
from perch_gym.util.validation import UsageError


def test_threads_default_to_one_each_and_parse_both_forms():
    assert parse_threads(None) == DEFAULT == Threads(1, 1)
    assert parse_threads("1") == Threads(1, 1)
    limit = numba.config.NUMBA_NUM_THREADS
    assert parse_threads(f"{limit},1") == Threads(limit, 1)


TOO_MANY = str(numba.config.NUMBA_NUM_THREADS + 1)


@pytest.mark.parametrize("text", ["0", "-1", "1,2,3", "a", "1.5", "", TOO_MANY, f"1,{TOO_MANY}"])
def test_bad_threads_name_the_option_and_the_range(text):
    with pytest.raises(UsageError, match=r"--threads must be N or LEARNER,STEP with integers in \[1, "):
        parse_threads(text)


def test_the_batched_env_steps_on_one_thread_unless_asked():
    assert PerchVectorEnv(2).num_threads == 1
    limit = numba.config.NUMBA_NUM_THREADS
    assert PerchVectorEnv(2, num_threads=limit).num_threads == limit


def test_a_profiled_run_accounts_for_its_wall_clock_and_records_its_threads(tmp_path):
    pytest.importorskip("stable_baselines3")
    from perch_gym.train.cli import build_parser, train
    from tests.test_train import small_hyperparams

    out = tmp_path / "run"
    args = build_parser().parse_args(
        [
            "--out",
            str(out),
            "--hyperparams",
            str(small_hyperparams(tmp_path, "ppo")),
            "--timesteps",
            "1024",
            "--n-envs",
            "2",
            "--checkpoint-every",
            "512",
            "--eval-every",
            "512",
            "--eval-episodes",
            "2",
            "--final-episodes",
            "1",
            "--profile",
            "--threads",
            "1,1",
        ]  # fmt: skip
    )
    card = train(args)
    assert card["threads"] == {"learner": 1, "step": 1}
    profile = json.loads((out / "profile.json").read_text())
    sections = profile["sections"]
    # 1,024 steps of 2 vehicles: 512 batched steps, each timed once as the step and once with its
    # wrappers; rollouts of 256 steps per vehicle (the small YAML), so 2 updates.
    assert profile["env_steps"] == 1024
    assert sections["env_step"]["calls"] == sections["env_wrappers"]["calls"] == 512
    assert sections["policy_forward"]["calls"] == 512 and sections["updates"]["calls"] == 2
    shares = sum(row["seconds"] for row in sections.values())
    assert shares == pytest.approx(profile["wall_clock_s"], rel=1e-3)
    assert all(row["seconds"] >= 0 for name, row in sections.items() if name != "other")
    assert sections["evaluation"]["seconds"] > 0 and sections["updates"]["seconds"] > 0
    assert "| updates |" in (out / "profile.md").read_text()


def test_the_compiled_step_leaves_torch_at_the_threads_it_was_given():
    # numba's OpenMP layer shares torch's libgomp and used to reset its thread count to every core.
    torch = pytest.importorskip("torch")
    import numpy as np

    before = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        vec = PerchVectorEnv(2, num_threads=numba.config.NUMBA_NUM_THREADS)
        vec.reset(seed=0)
        vec.step(np.zeros((2, 4), dtype=np.float32))
        assert torch.get_num_threads() == 1
        try:
            layer = numba.threading_layer()
        except ValueError:  # NUMBA_NUM_THREADS=1: the step ran serially and numba started no pool
            layer = None
        assert layer != "omp"
    finally:
        torch.set_num_threads(before)
