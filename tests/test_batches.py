"""A cell's episodes flown together in one vector env: per-episode results, resume mid-batch, profile."""

from __future__ import annotations

import json

import numpy as np
import pytest

from perch_gym.baselines.benchmark import BenchmarkConfig, run_benchmark
from perch_gym.baselines.benchmark import runner as benchmark
from perch_gym.baselines.benchmark.batches import group_batches, run_batch, run_task
from perch_gym.baselines.benchmark.records import PROFILE_PARTS, new_profile
from perch_gym.baselines.benchmark.tasks import EpisodeTask
from perch_gym.policies import policy_files
from tests.oracles import alone

HOLD_START = "tests.test_benchmark:HoldStart"  # a per-vehicle policy (module:factory)
PPO = "ppo_PerchCeiling-v0"  # attitude actions, one batched predict per step


def cell(policy: str, source: str, action_type: str, incline: float, kind: str, n: int, **extra):
    """The tasks of one cell, seeded as the runner seeds them."""
    return [
        EpisodeTask(
            policy,
            source,
            action_type,
            incline,
            kind,
            i,
            benchmark.episode_seed(0, policy, incline, kind, i),
            keep_path=i == 0,
            **extra,
        )
        for i in range(n)
    ]


def without_wall_time(result: dict) -> dict:
    """A result minus ``compute_ms_per_step``, the one wall-clock figure (checked to be a time)."""
    result = dict(result)
    compute = result.pop("compute_ms_per_step")
    assert compute is None or compute > 0.0
    return result


def fly_both(tasks: list[EpisodeTask]) -> dict[str, float]:
    """One batch's results against each episode flown on its own gym env, bit for bit; the batch's profile."""
    profile = new_profile()
    batched = {task: result for task, result, error in run_batch(tasks, profile)}
    assert set(batched) == set(tasks)
    for task in tasks:
        assert without_wall_time(batched[task]) == without_wall_time(alone(task)), f"episode {task.index}"
        assert without_wall_time(run_task(task)) == without_wall_time(batched[task])  # a batch of one
    return profile


def test_a_batch_of_per_vehicle_policies_flies_the_per_episode_episodes():
    # Randomised starts and vehicles: every vehicle its own seed, its own policy instance.
    tasks = cell("HoldStart", HOLD_START, "rates", 45.0, "nominal", 3, episode_seconds=1.0)
    profile = fly_both(tasks)
    assert profile["env_s"] > 0.0 and profile["predict_s"] > 0.0 and profile["planning_s"] == 0.0


def test_the_gust_tests_batched_equal_the_per_episode_tests():
    extra = {"episode_seconds": 4.0, "gust_seconds": 0.5}
    perched = cell(PPO, str(policy_files(PPO)), "attitude", 0.0, "gust", 3, **extra)
    fly_both(perched)
    assert any(run_task(task)["held"] for task in perched)  # the gust blew on a perched vehicle
    fly_both(cell("hover", "hover", "rates", 90.0, "hover", 2, **extra))  # the hovering reference


def test_an_sb3_batch_is_one_predict_per_step_and_keeps_the_per_episode_results(monkeypatch):
    from perch_gym.baselines.benchmark import pilots

    ppo = (PPO, str(policy_files(PPO)), "attitude")
    tasks = cell(*ppo, 90.0, "nominal", 3, episode_seconds=0.5)
    tasks += cell(*ppo, 0.0, "nominal", 2, episode_seconds=0.5)
    assert len(group_batches(tasks)) == 1  # a shared policy flies its inclines together
    policy = pilots.policy_factory(tasks[0].source)(None)
    shapes = []
    predict = policy.predict
    monkeypatch.setattr(policy, "predict", lambda obs, *a: shapes.append(np.shape(obs)) or predict(obs, *a))
    batched = {task: result for task, result, _ in run_batch(tasks)}
    steps = max(r["steps"] for r in batched.values())
    assert len(shapes) == steps and shapes[0] == (5, 32)  # one call per control step, stacked
    assert [s[0] for s in shapes] == sorted((s[0] for s in shapes), reverse=True)  # only those flying
    monkeypatch.setattr(policy, "predict", predict)
    # Blocks of PREDICT_ROWS rows in both paths: the batch's actions are the single env's, bit for bit.
    for task in tasks:
        assert without_wall_time(batched[task]) == without_wall_time(alone(task)), f"episode {task.index}"


def test_batches_are_the_cells_split_over_the_workers_and_a_video_alone():
    tasks = cell("a", HOLD_START, "rates", 0.0, "nominal", 4) + cell("a", HOLD_START, "rates", 0.0, "gust", 2)
    tasks += cell("a", HOLD_START, "rates", 90.0, "video", 1)
    batches = group_batches(tasks)
    assert sorted(len(b) for b in batches) == [1, 2, 4]
    assert all(len({(t.kind, t.incline_deg) for t in b}) == 1 for b in batches)
    assert sorted(len(b) for b in group_batches(tasks, workers=4)) == [1, 2, 2, 2]  # one for each worker
    assert sorted(task.index for b in group_batches(tasks, workers=4) for task in b) == [0, 0, 0, 1, 1, 2, 3]


def config(out, **changes) -> BenchmarkConfig:
    base = {
        "policies": (PPO,),
        "inclines": (90.0,),
        "episodes": 4,
        "seed": 1,
        "episode_seconds": 1.0,
        "out": str(out),
        "workers": 1,
        "video": False,
    }
    return BenchmarkConfig(**{**base, **changes})


def test_resume_after_an_interruption_mid_batch_loses_no_finished_episode(tmp_path, monkeypatch):
    whole = run_benchmark(config(tmp_path / "whole"), progress=False)
    ended = sorted(e["result"]["steps"] for e in whole.episodes)
    assert ended[0] < ended[-1]  # the batch's episodes end at different steps (crashes at the wall)
    stored = []
    write = benchmark.write_json_atomic

    def interrupted(path, episode):
        if len(stored) == 2:
            raise KeyboardInterrupt  # Ctrl-C while the batch still flies
        stored.append(path)
        return write(path, episode)

    monkeypatch.setattr(benchmark, "write_json_atomic", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_benchmark(config(tmp_path / "cut"), progress=False)
    monkeypatch.setattr(benchmark, "write_json_atomic", write)
    assert sorted((tmp_path / "cut" / "episodes").glob("*.json")) == sorted(stored)
    resumed = run_benchmark(config(tmp_path / "cut", resume=True), progress=False)
    assert resumed.cached == 2 and resumed.computed == 2
    # The same episodes as the uninterrupted run's, though the resumed batch holds only the rest
    first = {json.dumps(e["task"]): without_wall_time(e["result"]) for e in whole.episodes}
    for episode in resumed.episodes:
        assert without_wall_time(episode["result"]) == first[json.dumps(episode["task"])]
    profile = resumed.results["profile"]
    assert set(profile) == {*PROFILE_PARTS, "report_s"}
    assert profile["env_s"] > 0.0 and profile["report_s"] > 0.0
