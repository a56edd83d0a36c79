"""Episodes flown together: one ``PerchVectorEnv``, one batched ``predict`` per control step.

The episodes of a policy and condition differ only in their seeds and
inclines, so they fly side by side (:func:`batch_of`): vehicle i of a
:class:`~perch_gym.vector.PerchVectorEnv` is reset with episode i's seed
(the one the per-episode path of :mod:`.episodes` gives it), at its own incline, and every
control step is one compiled call for all of them. An SB3 policy is
stateless: one ``predict`` on the stacked observations of the vehicles still
flying. A ``module:factory`` policy (the scripted pipeline) keeps per-vehicle
state: one instance per vehicle, built from that vehicle's env. A vehicle
whose episode ended is parked (:meth:`~perch_gym.vector.PerchVectorEnv.park`:
no more steps) while the others fly on; :func:`run_batch` hands each episode over the moment
it ends, so a batch cut short has lost none that finished.

A video episode renders a single env: it stays on the per-episode path.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import numpy as np

from perch_gym.baselines.benchmark import gust
from perch_gym.baselines.benchmark.episodes import (
    HOVER_REFERENCE,
    EpisodeTask,
    env_kwargs,
    flight_result,
    is_factory_source,
    one_thread,
    perch_deadline,
    policy_factory,
    run_task,
    shared_policy,
)
from perch_gym.baselines.benchmark.metrics import Trace
from perch_gym.memory import VehicleMemory, is_recurrent

BATCHED_KINDS = ("nominal", "mission", "gust", HOVER_REFERENCE)
# The keys of a step's info that the traces and the gust tests read.
_ROW_KEYS = (
    "time_s",
    "position",
    "velocity",
    "power_w",
    "energy_j",
    "perched",
    "guard_contacts",
    "crashed",
    "impact_speed_m_s",
    "is_success",
    "hover_power_w",
)
# The parts of a run's wall clock (results.json's "profile"), seconds.
PROFILE_PARTS = ("env_s", "predict_s", "planning_s", "mpc_s", "video_s", "other_s")

Episode = tuple[EpisodeTask, "dict[str, Any] | None", "str | None"]


def new_profile() -> dict[str, float]:
    """An empty wall-clock split (every part of :data:`PROFILE_PARTS` at 0 s)."""
    return dict.fromkeys(PROFILE_PARTS, 0.0)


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
    of the same episodes one by one (docs/benchmark/index.md, "Batched
    episodes"), its planning being most of either.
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


class _Pilots:
    """Who flies a batch: one shared SB3 policy (one batched predict) or one policy per vehicle."""

    def __init__(self, source: str, vec: Any) -> None:
        self.shared = None if is_factory_source(source) else shared_policy(source)
        if self.shared is None or self.shared.policy.residual is not None:  # one policy per vehicle
            factory = policy_factory(source)
            self.shared = None
            self.each = [factory(env) for env in vec.envs]  # built before the reset, as per episode
        elif is_recurrent(self.shared):  # each vehicle its own memory, as each episode alone
            self.shared = VehicleMemory(self.shared, vec.num_envs)

    def act(self, obs: np.ndarray, flying: np.ndarray, first: bool, profile: dict[str, float]) -> tuple:
        """Actions for every vehicle (zeros for the parked) and each one's ``predict`` time, s.

        A shared policy's one call is shared out evenly over the vehicles it acted for.
        """
        actions = np.zeros((len(obs), 4), dtype=np.float32)
        walls = np.zeros(len(obs))
        rows = np.flatnonzero(flying)
        start = time.perf_counter()
        if self.shared is not None:
            starts = np.full(len(rows), first)
            batch, _ = self.shared.predict(obs[rows], None, starts, True, **self._rows(rows))
            actions[rows] = np.asarray(batch, dtype=np.float32).reshape(len(rows), 4)
            walls[rows] = (time.perf_counter() - start) / max(len(rows), 1)
        else:
            for i in rows:
                actions[i], walls[i] = gust.act(self.each[i], obs[i], first)
                _add_planning(self.each[i], profile)
        profile["predict_s"] += time.perf_counter() - start
        return actions, walls

    def _rows(self, rows: np.ndarray) -> dict[str, np.ndarray]:
        """Which vehicles the rows are: a recurrent policy's memory needs them (only those flying act)."""
        return {"vehicles": rows} if isinstance(self.shared, VehicleMemory) else {}


def _add_planning(policy: Any, profile: dict[str, float]) -> None:
    """The planning and MPC time a scripted policy reports for its last step (its diagnostics)."""
    diagnostics = getattr(policy, "diagnostics", None)
    if diagnostics:
        last = diagnostics[-1]
        profile["planning_s"] += last.get("plan_solve_time_s") or 0.0
        profile["mpc_s"] += last.get("mpc_solve_time_s") or 0.0


def _row(info: dict[str, np.ndarray], i: int) -> dict[str, Any]:
    return {key: info[key][i] for key in _ROW_KEYS}


class _Fleet:
    """The batch's vector env, timed: reset with the episodes' seeds, stepped, each step's end split."""

    def __init__(self, tasks: list[EpisodeTask], max_episode_seconds: float | None, profile: dict) -> None:
        from perch_gym.vector import PerchVectorEnv

        self.profile = profile
        kwargs = env_kwargs(tasks[0], max_episode_seconds)
        del kwargs["incline_deg"]  # each vehicle its own task's
        inclines = [task.incline_deg for task in tasks]
        self.vec = PerchVectorEnv(len(tasks), num_threads=1, inclines_deg=inclines, **kwargs)
        self.seeds = [task.seed for task in tasks]

    def reset(self) -> tuple[np.ndarray, dict]:
        start = time.perf_counter()
        obs, info = self.vec.reset(seed=self.seeds)
        for i in range(self.vec.num_envs):
            self.vec.set_wind(i, np.zeros(3))
        self.profile["env_s"] += time.perf_counter() - start
        return obs, info

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[dict], list[dict]]:
        """Step; return the obs, which vehicles' episodes ended, and each vehicle's last obs and info row."""
        start = time.perf_counter()
        obs, _, terminated, truncated, info = self.vec.step(actions)
        self.profile["env_s"] += time.perf_counter() - start
        ended = terminated | truncated
        last_obs, rows = list(obs), [_row(info, i) for i in range(len(obs))]
        for i in np.flatnonzero(ended):  # SAME_STEP autoreset: the episode's end is in final_*
            last_obs[i], rows[i] = info["final_obs"][i], _row(info["final_info"], i)
        return obs, ended, last_obs, rows

    def close(self) -> None:
        self.vec.close()


def _nominal_batch(tasks: list[EpisodeTask], profile: dict) -> Iterator[Episode]:
    fleet = _Fleet(tasks, tasks[0].episode_seconds, profile)
    pilots = _Pilots(tasks[0].source, fleet.vec)
    obs, info = fleet.reset()
    traces = [Trace() for _ in tasks]
    for i, trace in enumerate(traces):
        trace.record(obs[i], _row(info, i))
    flying = np.ones(len(tasks), dtype=bool)
    while flying.any():
        actions, walls = pilots.act(obs, flying, not traces[0].compute_s, profile)
        obs, ended, last_obs, rows = fleet.step(actions)
        for i in np.flatnonzero(flying):
            traces[i].compute_s.append(float(walls[i]))
            traces[i].record(last_obs[i], rows[i])
            if ended[i]:
                flying[i] = False
                fleet.vec.park(i)  # its episode is over: no more steps, no autoresets
                yield tasks[i], flight_result(tasks[i], traces[i], fleet.vec.envs[i]), None
    fleet.close()


def _gust_batch(tasks: list[EpisodeTask], profile: dict) -> Iterator[Episode]:
    first = tasks[0]
    deadline = perch_deadline(first)
    fleet = _Fleet(tasks, gust.gust_episode_seconds(first.gust_seconds, deadline), profile)
    pilots = _Pilots(first.source, fleet.vec)
    obs, _ = fleet.reset()
    tests = [
        gust.PerchedGust(env, seconds=first.gust_seconds, perch_deadline_s=deadline) for env in fleet.vec.envs
    ]
    compute: list[list[float]] = [[] for _ in tasks]
    flying = np.ones(len(tasks), dtype=bool)
    while flying.any():
        actions, walls = pilots.act(obs, flying, not compute[0], profile)
        for i in np.flatnonzero(flying):
            compute[i].append(float(walls[i]))
            wind = tests[i].wind()
            if wind is not None:
                fleet.vec.set_wind(i, wind)
        obs, ended, _, rows = fleet.step(actions)
        for i in np.flatnonzero(flying):
            if tests[i].observe(rows[i]) or ended[i]:
                flying[i] = False
                fleet.vec.park(i)  # its episode is over: no more steps, no autoresets
                yield tasks[i], _with_compute_ms(tests[i].result(bool(rows[i]["crashed"]), compute[i])), None
    fleet.close()


def _hover_batch(tasks: list[EpisodeTask], profile: dict) -> Iterator[Episode]:
    seconds = tasks[0].gust_seconds
    fleet = _Fleet(tasks, seconds + 0.5, profile)
    obs, info = fleet.reset()
    envs = fleet.vec.envs
    controllers = [gust.hover_reference(env, np.array(info["position"][i])) for i, env in enumerate(envs)]
    winds = [gust.gust_winds(env, gust.GUST_SPEED_M_S, gust.FAN_TURBULENCE) for env in envs]
    windows: list[list[np.ndarray]] = [[] for _ in tasks]
    compute: list[list[float]] = [[] for _ in tasks]
    steps = round(seconds / envs[0].dt)
    flying = np.ones(len(tasks), dtype=bool)
    while flying.any():
        actions = np.zeros((len(tasks), 4), dtype=np.float32)
        for i in np.flatnonzero(flying):
            actions[i], wall = gust.act(controllers[i], obs[i], not compute[i])
            compute[i].append(wall)
            profile["predict_s"] += wall
            fleet.vec.set_wind(i, next(winds[i]))
        obs, ended, _, rows = fleet.step(actions)
        for i in np.flatnonzero(flying):
            windows[i].append(np.array(rows[i]["position"], dtype=float))
            if ended[i] or len(windows[i]) >= steps:
                flying[i] = False
                fleet.vec.park(i)  # its episode is over: no more steps, no autoresets
                held = not rows[i]["crashed"]  # the env ends an episode early only by a crash
                result = gust.gust_result(True, held, 0.0, windows[i], compute[i], envs[0].dt)
                yield tasks[i], _with_compute_ms(result), None
    fleet.close()


def _with_compute_ms(result: dict[str, Any]) -> dict[str, Any]:
    compute = result.pop("compute_s")
    result["compute_ms_per_step"] = float(1000.0 * np.mean(compute)) if compute else None
    return result


def _flights(tasks: list[EpisodeTask], profile: dict) -> Iterator[Episode]:
    kind = tasks[0].kind
    if kind in ("nominal", "mission"):  # a mission is a nominal flight T seconds long
        return _nominal_batch(tasks, profile)
    if kind == "gust":
        return _gust_batch(tasks, profile)
    if kind == HOVER_REFERENCE:
        return _hover_batch(tasks, profile)
    return _one_by_one(tasks, profile)


def _one_by_one(tasks: list[EpisodeTask], profile: dict) -> Iterator[Episode]:
    for task in tasks:
        start = time.perf_counter()
        result = run_task(task)
        profile["video_s" if task.kind == "video" else "other_s"] += time.perf_counter() - start
        yield task, result, None


def run_batch(tasks: list[EpisodeTask], profile: dict[str, float] | None = None) -> Iterator[Episode]:
    """Fly one batch (tasks of one cell, or a video alone); yield ``(task, result, None)`` as each ends.

    ``profile`` (see :func:`new_profile`) gets the batch's wall clock added,
    split into its parts; ``other_s`` is what the parts leave (building the
    envs and policies, the traces and metrics). Errors propagate: see
    :func:`perch_gym.baselines.benchmark.backends.safe_batch`.
    """
    profile = profile if profile is not None else new_profile()
    one_thread()
    start = time.perf_counter()
    before = sum(profile[part] for part in ("env_s", "predict_s", "video_s", "other_s"))
    try:
        yield from _flights(tasks, profile)
    finally:
        spent = sum(profile[part] for part in ("env_s", "predict_s", "video_s", "other_s")) - before
        profile["other_s"] += max(time.perf_counter() - start - spent, 0.0)
