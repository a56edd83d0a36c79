"""One benchmark episode, self-contained: what to run (:class:`EpisodeTask`) and running it.

A task names its policy by source (the path of an SB3 zip, or
``module:factory``, a callable that builds a policy from the env, as
``perch_gym.baselines.scripted:ScriptedPerchPolicy`` does), so that any
worker process — local or on a Ray cluster — can rebuild the policy and the
env from the task alone. :func:`run_task` returns plain
JSON-able results; the same task always gives the same results except for
the wall-clock fields (``compute_ms_per_step``).
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from perch_gym.baselines.benchmark import gust
from perch_gym.baselines.benchmark.metrics import Trace, decimated_path, episode_metrics, mission_metrics
from perch_gym.policies import import_factory
from perch_gym.residual import PIPELINE

SCRIPTED = "scripted"
SCRIPTED_SOURCE = PIPELINE
CONDITIONS = ("nominal", "gust")
HOVER_REFERENCE = "hover"  # the pseudo-policy of the hovering gust reference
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
        kind: ``nominal`` (one full episode), ``gust`` (the perched gust test),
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


_POLICIES: dict[str, Any] = {}  # per process: an SB3 policy is loaded once (its memory is kept apart)
PREDICT_ROWS = 16  # an SB3 policy always predicts blocks of this many observations (see BlockPredictor)


class BlockPredictor:
    """An SB3 policy that predicts in blocks of :data:`PREDICT_ROWS` rows, one observation or many.

    torch rounds a matrix product differently for different numbers of rows
    (one observation against a batch: actions apart by ~1e-7, which a
    perching flight can grow into another outcome). In blocks of a fixed
    size, padded with zeros, an observation gets the same action bit for bit
    wherever it lies in the block and whatever the other rows hold (checked
    for every shipped policy), so a batch of vehicles flies exactly the
    episodes that each would fly alone.
    """

    def __init__(self, policy: Any) -> None:
        self.policy = policy

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """SB3's ``predict`` for ``(32,)`` or ``(n, 32)``: actions ``(4,)`` or ``(n, 4)``, and the state.

        A recurrent policy's ``state`` (vehicles on axis 1, :mod:`perch_gym.memory`)
        is padded and split into the same blocks as the observations.
        """
        obs = np.asarray(observation, dtype=np.float32)
        rows = obs.reshape(-1, obs.shape[-1])
        padded = np.zeros((-(-len(rows) // PREDICT_ROWS) * PREDICT_ROWS, rows.shape[1]), dtype=np.float32)
        padded[: len(rows)] = rows
        starts = np.zeros(len(padded), dtype=bool)
        if episode_start is not None:
            starts[: len(rows)] = np.asarray(episode_start, dtype=bool).reshape(-1)
        states = _padded_state(state, len(padded))
        blocks = [slice(k, k + PREDICT_ROWS) for k in range(0, len(padded), PREDICT_ROWS)]
        results = [
            self.policy.predict(
                padded[b],
                None if states is None else tuple(s[:, b] for s in states),
                starts[b],
                deterministic,
            )
            for b in blocks
        ]
        actions = np.concatenate([action for action, _ in results])[: len(rows)]
        if states is not None:
            state = tuple(
                np.concatenate(parts, axis=1)[:, : len(rows)] for parts in zip(*(s for _, s in results))
            )
        return (actions if obs.ndim == 2 else actions[0]), state


def _padded_state(state: Any, rows: int) -> tuple[np.ndarray, ...] | None:
    """A recurrent state (vehicles on axis 1) padded with zeros to ``rows`` vehicles; None stays None."""
    if state is None:
        return None
    padded = []
    for part in state:
        part = np.asarray(part, dtype=np.float32)
        full = np.zeros((part.shape[0], rows, *part.shape[2:]), dtype=np.float32)
        full[:, : part.shape[1]] = part
        padded.append(full)
    return tuple(padded)


def is_factory_source(source: str) -> bool:
    """``module:factory`` rather than a file path."""
    return ":" in source and not source.endswith(".zip") and not Path(source).exists()


def shared_policy(source: str) -> BlockPredictor:
    """The SB3 policy of a file ``source``, loaded once per process."""
    if source not in _POLICIES:
        from perch_gym.policies import load_policy

        _POLICIES[source] = BlockPredictor(load_policy(source))
    return _POLICIES[source]


def policy_factory(source: str):
    """A function env -> policy for a task's ``source`` (factories build one policy per env).

    A loaded policy is shared by every env; a recurrent one gets a fresh memory
    per env (:class:`perch_gym.memory.VehicleMemory`), and a residual one its own
    base, as a scripted policy is built afresh.
    """
    if is_factory_source(source):
        return import_factory(source)
    from perch_gym.memory import VehicleMemory, is_recurrent

    loaded = shared_policy(source)
    if loaded.policy.residual is not None:  # its base (the pipeline) is built for each env
        return loaded.policy.for_env
    if is_recurrent(loaded):
        return lambda env: VehicleMemory(loaded)
    return lambda env: loaded


def one_thread() -> None:
    """One torch thread: parallel workers each own a core, and torch's own pool would oversubscribe it."""
    import torch

    if torch.get_num_threads() != 1:
        torch.set_num_threads(1)


def perch_deadline(task: EpisodeTask) -> float:
    """The time by which the gust test's policy must have perched, s."""
    return task.episode_seconds if task.episode_seconds is not None else gust.PERCH_DEADLINE_S


def env_kwargs(task: EpisodeTask, max_episode_seconds: float | None) -> dict[str, Any]:
    """The ``PerchEnv`` arguments of ``task``'s env (a single env's and a batch's alike)."""
    kwargs: dict[str, Any] = {
        "incline_deg": task.incline_deg,
        "randomize": task.randomize,
        "action_type": task.action_type,
    }
    if max_episode_seconds is not None:
        kwargs["max_episode_seconds"] = max_episode_seconds
    return kwargs


def make_env(task: EpisodeTask, max_episode_seconds: float | None, render: bool = False) -> gym.Env:
    """The benchmark's env for ``task``: ``perch_gym/Perch-v0`` at its incline and action type."""
    kwargs = env_kwargs(task, max_episode_seconds)
    if render:
        kwargs.update(render_mode="rgb_array", width=VIDEO_SIZE[0], height=VIDEO_SIZE[1])
    return gym.make("perch_gym/Perch-v0", **kwargs)


def run_nominal(env: gym.Env, policy: Any, seed: int, frames: list | None = None) -> Trace:
    """One full episode from ``reset(seed)``; every ``frame_every``-th frame into ``frames`` if given."""
    trace = Trace()
    obs, info = env.reset(seed=seed)
    trace.record(obs, info)
    frame_every = max(1, round(1.0 / (VIDEO_FPS * env.unwrapped.dt)))
    terminated = truncated = False
    while not (terminated or truncated):
        action, wall = gust.act(policy, obs, not trace.compute_s)
        trace.compute_s.append(wall)
        obs, _, terminated, truncated, info = env.step(action)
        trace.record(obs, info)
        if frames is not None and len(trace.compute_s) % frame_every == 1:
            frames.append(env.render())
    return trace


def flight_result(task: EpisodeTask, trace: Trace, env: Any) -> dict[str, Any]:
    """A nominal or mission episode's result from its trace (``env``: its env, alone or a batch's vehicle)."""
    config = env.unwrapped.config
    if task.kind == "mission":
        result = mission_metrics(trace, config.perch_tilt_deg, config.hold_seconds)
    else:
        result = episode_metrics(trace, config.perch_tilt_deg)
    if task.keep_path:
        result["path"] = decimated_path(trace)
    return result


def _nominal_result(task: EpisodeTask) -> dict[str, Any]:
    """A nominal or a mission episode (a mission's task carries its T as ``episode_seconds``)."""
    env = make_env(task, task.episode_seconds)
    trace = run_nominal(env, policy_factory(task.source)(env), task.seed)
    result = flight_result(task, trace, env)
    env.close()
    return result


def _gust_result(task: EpisodeTask) -> dict[str, Any]:
    deadline = perch_deadline(task)
    if task.kind == "gust":
        env = make_env(task, gust.gust_episode_seconds(task.gust_seconds, deadline))
        result = gust.perched_gust_test(
            env, policy_factory(task.source), task.seed, seconds=task.gust_seconds, perch_deadline_s=deadline
        )
    else:
        env = make_env(task, task.gust_seconds + 0.5)
        result = gust.hover_gust_test(env, task.seed, seconds=task.gust_seconds)
    env.close()
    compute = result.pop("compute_s")
    result["compute_ms_per_step"] = float(1000.0 * np.mean(compute)) if compute else None
    return result


def _video_result(task: EpisodeTask) -> dict[str, Any]:
    import imageio.v2 as imageio

    env = make_env(task, task.episode_seconds, render=True)
    env.unwrapped.renderer.draft = True  # frames several times faster: they were most of a --quick run
    frames: list[np.ndarray] = []
    trace = run_nominal(env, policy_factory(task.source)(env), task.seed, frames)
    env.close()
    path = Path(task.video_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")  # imageio picks the format by suffix
    imageio.mimwrite(str(tmp), frames, fps=VIDEO_FPS, macro_block_size=8)
    os.replace(tmp, path)
    return {"video": str(path), "success": bool(trace.final_info["is_success"]), "frames": len(frames)}


def run_task(task: EpisodeTask) -> dict[str, Any]:
    """Run one task in this process and return its JSON-able result."""
    one_thread()
    if task.kind in ("nominal", "mission"):
        return _nominal_result(task)
    if task.kind in ("gust", HOVER_REFERENCE):
        return _gust_result(task)
    if task.kind == "video":
        return _video_result(task)
    raise ValueError(f"kind must be one of nominal, mission, gust, hover, video; got {task.kind!r}")
