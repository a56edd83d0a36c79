"""What the benchmark flies: one episode as a plain record (:class:`EpisodeTask`), and its env's arguments.

A task names its policy by source (the path of an SB3 zip, or
``module:factory``, a callable that builds a policy from the env, as
``perch_gym.baselines.scripted:ScriptedPerchPolicy`` does), so that any
worker process, local or on a Ray cluster, can rebuild the policy and the
env from the task alone. Flown (:mod:`.batches`), a task gives plain JSON-able
results; the same task always gives the same results except for the
wall-clock field ``compute_ms_per_step``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from perch_gym.baselines.benchmark import gust
from perch_gym.sb3.residual import PIPELINE

SCRIPTED = "scripted"
SCRIPTED_SOURCE = PIPELINE
CONDITIONS = ("nominal", "gust")
HOVER_REFERENCE = "hover"  # the pseudo-policy of the hovering gust reference
KINDS = ("nominal", "mission", "gust", HOVER_REFERENCE, "video")
VIDEO_SIZE = (320, 240)  # px: small, the MP4s ship with every run
VIDEO_FPS = 25


@dataclass(frozen=True)
class EpisodeTask:
    """One episode to run.

    Attributes:
        policy: display name (``scripted``, a shipped name, a zip's stem, or ``hover``).
        source: the path of an SB3 zip, ``module:factory`` (env -> policy) or ``hover``.
        action_type: the env's action type for this policy.
        incline_deg: board incline, deg.
        kind: ``nominal`` (one full episode), ``mission`` (a nominal episode
            ``episode_seconds`` long), ``gust`` (the perched gust test),
            ``hover`` (the hovering gust reference) or ``video`` (a nominal episode to an MP4).
        index: episode index within its (policy, incline, condition) cell.
        seed: the reset seed.
        randomize: domain randomisation.
        episode_seconds: the env's ``max_episode_seconds`` for nominal episodes (and the
            perch deadline of the gust test); None: the env's default.
        gust_seconds: the gust window, s.
        keep_path: store the decimated y/z path (the trajectory figure's episodes).
        video_path: where a ``video`` task writes its MP4.

    """

    policy: str
    source: str
    action_type: str
    incline_deg: float
    kind: str
    index: int
    seed: int
    randomize: bool = True
    episode_seconds: float | None = None
    gust_seconds: float = gust.GUST_SECONDS
    keep_path: bool = False
    video_path: str | None = None

    def as_dict(self) -> dict[str, Any]:
        """The task as a plain dict (the cache file's header)."""
        return dataclasses.asdict(self)


def perch_deadline(task: EpisodeTask) -> float:
    """The time by which the gust test's policy must have perched, s."""
    return task.episode_seconds if task.episode_seconds is not None else gust.PERCH_DEADLINE_S


def env_kwargs(task: EpisodeTask, max_episode_seconds: float | None) -> dict[str, Any]:
    """The ``PerchEnv`` arguments of ``task``'s vehicle."""
    kwargs: dict[str, Any] = {
        "incline_deg": task.incline_deg,
        "randomize": task.randomize,
        "action_type": task.action_type,
    }
    if max_episode_seconds is not None:
        kwargs["max_episode_seconds"] = max_episode_seconds
    return kwargs


__all__ = [
    "CONDITIONS",
    "HOVER_REFERENCE",
    "KINDS",
    "SCRIPTED",
    "SCRIPTED_SOURCE",
    "EpisodeTask",
    "env_kwargs",
    "perch_deadline",
]
