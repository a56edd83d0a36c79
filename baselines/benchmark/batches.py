"""A benchmark cell's tasks flown together: the tasks grouped into batches, each batch one fleet.

The episodes of a policy and condition differ only in their seeds and
inclines, so they fly side by side (:func:`batch_of`) on one
:class:`~.flights.Fleet`, through the condition's one loop in :mod:`.flights`.
:func:`run_batch` hands each episode's result over the moment it ends, so a
batch cut short has lost none that finished. One task alone
(:func:`run_task`) is a batch of one, and flies the same episode.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from perch_gym.baselines.benchmark import gust
from perch_gym.baselines.benchmark.flights import Fleet, fly_hover, fly_nominal, fly_perched_gust
from perch_gym.baselines.benchmark.metrics import Trace, decimated_path, episode_metrics, mission_metrics
from perch_gym.baselines.benchmark.pilots import Pilots, is_factory_source, one_thread
from perch_gym.baselines.benchmark.records import new_profile
from perch_gym.baselines.benchmark.tasks import (
    HOVER_REFERENCE,
    KINDS,
    VIDEO_FPS,
    VIDEO_SIZE,
    EpisodeTask,
    env_kwargs,
    perch_deadline,
)

BATCHED_KINDS = ("nominal", "mission", "gust", HOVER_REFERENCE)  # a video flies alone

Episode = tuple[EpisodeTask, "dict[str, Any] | None", "str | None"]


def batch_of(task: EpisodeTask) -> tuple:
    """What the episodes of one batch share: everything but the index, the seed and the stored path.

    A shared policy (SB3, the hovering reference) flies all its inclines in one
    batch, one ``predict`` a step for them all; a per-vehicle policy (the
    scripted pipeline), whose time is its own and not the batch's, one
    incline a batch, so that the workers share its long cells.
    """
    incline = task.incline_deg if is_factory_source(task.source) else None
    return (task.policy, task.source, task.action_type, incline, task.kind, task.randomize,
            task.episode_seconds, task.gust_seconds)  # fmt: skip


def group_batches(tasks: list[EpisodeTask], workers: int = 1) -> list[list[EpisodeTask]]:
    """The tasks in batches (:func:`batch_of`; a video alone), split until every worker has one.

    The scripted pipeline is batched too: a batch of its cells took the time
    of the same episodes one by one, its planning being most of either.
    """
    cells: dict[tuple, list[EpisodeTask]] = {}
    batches: list[list[EpisodeTask]] = []
    for task in tasks:
        if task.kind not in BATCHED_KINDS:
            batches.append([task])
        else:
            cells.setdefault(batch_of(task), []).append(task)
    batches += list(cells.values())  # the videos first: the longest tasks, started first, end first
    while len(batches) < workers and max(len(b) for b in batches) > 1:
        largest = max(batches, key=len)
        batches.remove(largest)
        half = len(largest) // 2
        batches += [largest[:half], largest[half:]]
    return batches


def _fleet(tasks: list[EpisodeTask], max_episode_seconds: float | None, profile: dict) -> Fleet:
    kwargs = env_kwargs(tasks[0], max_episode_seconds)
    del kwargs["incline_deg"]  # each vehicle its own task's
    return Fleet([t.seed for t in tasks], [t.incline_deg for t in tasks], profile, **kwargs)


def flight_result(task: EpisodeTask, trace: Trace, env: Any) -> dict[str, Any]:
    """A nominal or mission episode's result from its trace (``env``: the vehicle's env)."""
    config = env.unwrapped.config
    if task.kind == "mission":
        result = mission_metrics(trace, config.perch_tilt_deg, config.hold_seconds)
    else:
        result = episode_metrics(trace, config.perch_tilt_deg)
    if task.keep_path:
        result["path"] = decimated_path(trace)
    return result


def _with_compute_ms(result: dict[str, Any]) -> dict[str, Any]:
    compute = result.pop("compute_s")
    result["compute_ms_per_step"] = float(1000.0 * np.mean(compute)) if compute else None
    return result


def _nominal_batch(tasks: list[EpisodeTask], profile: dict) -> Iterator[Episode]:
    """Nominal or mission episodes (a mission's task carries its T as ``episode_seconds``)."""
    fleet = _fleet(tasks, tasks[0].episode_seconds, profile)
    for i, trace in fly_nominal(fleet, Pilots(tasks[0].source, fleet.vec)):
        yield tasks[i], flight_result(tasks[i], trace, fleet.vec.envs[i]), None
    fleet.close()


def _gust_batch(tasks: list[EpisodeTask], profile: dict) -> Iterator[Episode]:
    first = tasks[0]
    deadline = perch_deadline(first)
    fleet = _fleet(tasks, gust.gust_episode_seconds(first.gust_seconds, deadline), profile)
    for i, result in fly_perched_gust(fleet, Pilots(first.source, fleet.vec), first.gust_seconds, deadline):
        yield tasks[i], _with_compute_ms(result), None
    fleet.close()


def _hover_batch(tasks: list[EpisodeTask], profile: dict) -> Iterator[Episode]:
    fleet = _fleet(tasks, tasks[0].gust_seconds + 0.5, profile)
    for i, result in fly_hover(fleet, tasks[0].gust_seconds):
        yield tasks[i], _with_compute_ms(result), None
    fleet.close()


def _video_batch(tasks: list[EpisodeTask], profile: dict) -> Iterator[Episode]:
    """One nominal episode drawn into an MP4 (25 frames a second of flight, draft quality)."""
    import imageio.v2 as imageio

    from perch_gym.envs.rendering import EpisodeRenderer

    (task,) = tasks
    fleet = _fleet(tasks, task.episode_seconds, profile)
    renderer = EpisodeRenderer(fleet.vec.envs[0].sim, "rgb_array", *VIDEO_SIZE)
    renderer.draft = True  # frames several times faster: they were most of a --quick run
    frame_every = max(1, round(1.0 / (VIDEO_FPS * fleet.vec.envs[0].dt)))
    frames: list[np.ndarray] = []

    def draw(steps: int, ended: bool) -> None:  # after its last step the vehicle is already reset: not drawn
        if not ended and steps % frame_every == 1:
            start = time.perf_counter()
            frames.append(renderer.render())
            profile["video_s"] += time.perf_counter() - start

    ((_, trace),) = list(fly_nominal(fleet, Pilots(task.source, fleet.vec), draw))
    renderer.close()
    fleet.close()
    path = Path(task.video_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")  # imageio picks the format by suffix
    imageio.mimwrite(str(tmp), frames, fps=VIDEO_FPS, macro_block_size=8)
    os.replace(tmp, path)
    yield (
        task,
        {"video": str(path), "success": bool(trace.final_info["is_success"]), "frames": len(frames)},
        None,
    )


_FLIGHTS = {
    "nominal": _nominal_batch,
    "mission": _nominal_batch,  # a mission is a nominal flight T seconds long
    "gust": _gust_batch,
    HOVER_REFERENCE: _hover_batch,
    "video": _video_batch,
}


def run_batch(tasks: list[EpisodeTask], profile: dict[str, float] | None = None) -> Iterator[Episode]:
    """Fly one batch (tasks of one cell, or a video alone); yield ``(task, result, None)`` as each ends.

    ``profile`` (see :func:`.records.new_profile`) gets the batch's wall clock
    added, split into its parts; ``other_s`` is what the parts leave
    (building the envs and policies, the traces and metrics). Errors
    propagate: see :func:`perch_gym.baselines.benchmark.backends.safe_batch`.
    """
    kind = tasks[0].kind
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {', '.join(KINDS)}; got {kind!r}")
    profile = profile if profile is not None else new_profile()
    one_thread()
    start = time.perf_counter()
    before = sum(profile[part] for part in ("env_s", "predict_s", "video_s", "other_s"))
    try:
        yield from _FLIGHTS[kind](tasks, profile)
    finally:
        spent = sum(profile[part] for part in ("env_s", "predict_s", "video_s", "other_s")) - before
        profile["other_s"] += max(time.perf_counter() - start - spent, 0.0)


def run_task(task: EpisodeTask) -> dict[str, Any]:
    """One task alone (a batch of one) in this process: its JSON-able result."""
    ((_, result, _),) = list(run_batch([task]))
    return result


__all__ = ["BATCHED_KINDS", "Episode", "batch_of", "flight_result", "group_batches", "run_batch", "run_task"]
