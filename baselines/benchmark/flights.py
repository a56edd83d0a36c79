"""The benchmark's flight loops, one per condition, each flying a fleet of one vehicle or many.

A :class:`Fleet` is one :class:`~perch_gym.envs.vector.PerchVectorEnv`:
vehicle i is reset with its own seed at its own incline, and every control
step is one compiled call for all of them. Who acts is a
:class:`~perch_gym.baselines.benchmark.pilots.Pilots`. A vehicle whose episode
ended is parked (:meth:`~perch_gym.envs.vector.PerchVectorEnv.park`: no more
steps) while the others fly on, and each loop hands a vehicle's episode over
the moment it ends:

- :func:`fly_nominal`: full episodes (the nominal and mission conditions, the videos);
- :func:`fly_perched_gust`: perch, then the fan (:class:`~.gust.PerchedGust`);
- :func:`fly_hover`: the hovering reference holding its start point in the fan.

A vehicle of a fleet flies bit for bit the episode a single ``PerchEnv`` flies
from the same seed, so one episode alone is a fleet of one
(:func:`nominal_episode`, :func:`perched_gust_episode`, :func:`hover_gust_episode`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from perch_gym.baselines.benchmark import gust
from perch_gym.baselines.benchmark.metrics import Trace
from perch_gym.baselines.benchmark.pilots import Pilots, act
from perch_gym.baselines.benchmark.records import new_profile
from perch_gym.params import TurbulenceParams

# The keys of a step's info that the traces and the gust tests read.
ROW_KEYS = (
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


def _row(info: dict[str, np.ndarray], i: int) -> dict[str, Any]:
    return {key: info[key][i] for key in ROW_KEYS}


class Fleet:
    """Vehicles flown side by side, timed into ``profile["env_s"]``.

    Args:
        seeds: each vehicle's reset seed.
        inclines_deg: each vehicle's board incline, deg.
        profile: the wall-clock split the env's time is added to (a fresh one if None).
        **env_kwargs: the ``PerchEnv`` arguments every vehicle shares.

    """

    def __init__(
        self, seeds: list[int], inclines_deg: list[float], profile: dict | None = None, **env_kwargs: Any
    ) -> None:
        from perch_gym.envs.vector import PerchVectorEnv

        self.profile = profile if profile is not None else new_profile()
        self.vec = PerchVectorEnv(len(seeds), num_threads=1, inclines_deg=list(inclines_deg), **env_kwargs)
        self.seeds = list(seeds)

    def reset(self) -> tuple[np.ndarray, dict]:
        """Every vehicle reset with its seed, with no wind."""
        start = time.perf_counter()
        obs, info = self.vec.reset(seed=self.seeds)
        for i in range(self.vec.num_envs):
            self.vec.set_wind(i, np.zeros(3))
        self.profile["env_s"] += time.perf_counter() - start
        return obs, info

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, list, list[dict]]:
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
        """Close the vector env (its vehicles' envs stay readable)."""
        self.vec.close()


def fly_nominal(
    fleet: Fleet, pilots: Pilots, after_step: Callable[[int, bool], None] | None = None
) -> Iterator[tuple[int, Trace]]:
    """Every vehicle's full episode; yield ``(vehicle, trace)`` as each ends.

    ``after_step(steps, ended)`` is called after each step with vehicle 0's
    step count and whether its episode ended in that step (a video's frames).
    """
    obs, info = fleet.reset()
    traces = [Trace() for _ in fleet.seeds]
    for i, trace in enumerate(traces):
        trace.record(obs[i], _row(info, i))
    flying = np.ones(len(traces), dtype=bool)
    while flying.any():
        actions, walls = pilots.act(obs, flying, not traces[0].compute_s, fleet.profile)
        obs, ended, last_obs, rows = fleet.step(actions)
        for i in np.flatnonzero(flying):
            traces[i].compute_s.append(float(walls[i]))
            traces[i].record(last_obs[i], rows[i])
        if after_step is not None and flying[0]:
            after_step(len(traces[0].compute_s), bool(ended[0]))
        for i in np.flatnonzero(flying & ended):
            flying[i] = False
            fleet.vec.park(i)  # its episode is over: no more steps, no autoresets
            yield int(i), traces[i]


def fly_perched_gust(
    fleet: Fleet,
    pilots: Pilots,
    seconds: float,
    perch_deadline_s: float,
    turbulence: TurbulenceParams | None = gust.FAN_TURBULENCE,
) -> Iterator[tuple[int, dict[str, Any]]]:
    """Each vehicle perches without wind, then the fan blows ``seconds``; yield ``(vehicle, result)``.

    The result is :func:`.gust.gust_result`'s, with ``compute_s`` (predict wall times).
    """
    obs, _ = fleet.reset()
    tests = [
        gust.PerchedGust(env, seconds=seconds, perch_deadline_s=perch_deadline_s, turbulence=turbulence)
        for env in fleet.vec.envs
    ]
    compute: list[list[float]] = [[] for _ in tests]
    flying = np.ones(len(tests), dtype=bool)
    while flying.any():
        actions, walls = pilots.act(obs, flying, not compute[0], fleet.profile)
        for i in np.flatnonzero(flying):
            compute[i].append(float(walls[i]))
            wind = tests[i].wind()
            if wind is not None:
                fleet.vec.set_wind(i, wind)
        obs, ended, _, rows = fleet.step(actions)
        for i in np.flatnonzero(flying):
            if tests[i].observe(rows[i]) or ended[i]:
                flying[i] = False
                fleet.vec.park(i)
                yield int(i), tests[i].result(bool(rows[i]["crashed"]), compute[i])


def fly_hover(
    fleet: Fleet, seconds: float, turbulence: TurbulenceParams | None = gust.FAN_TURBULENCE
) -> Iterator[tuple[int, dict[str, Any]]]:
    """The hovering reference holds each vehicle's start point in the fan for ``seconds``.

    Yields ``(vehicle, result)`` as :func:`fly_perched_gust` does (``perched`` always True).
    """
    obs, info = fleet.reset()
    envs = fleet.vec.envs
    controllers = [gust.hover_reference(env, np.array(info["position"][i])) for i, env in enumerate(envs)]
    winds = [gust.gust_winds(env, gust.GUST_SPEED_M_S, turbulence) for env in envs]
    windows: list[list[np.ndarray]] = [[] for _ in envs]
    compute: list[list[float]] = [[] for _ in envs]
    steps = round(seconds / envs[0].dt)
    flying = np.ones(len(envs), dtype=bool)
    while flying.any():
        actions = np.zeros((len(envs), 4), dtype=np.float32)
        for i in np.flatnonzero(flying):
            actions[i], wall = act(controllers[i], obs[i], not compute[i])
            compute[i].append(wall)
            fleet.profile["predict_s"] += wall
            fleet.vec.set_wind(i, next(winds[i]))
        obs, ended, _, rows = fleet.step(actions)
        for i in np.flatnonzero(flying):
            windows[i].append(np.array(rows[i]["position"], dtype=float))
            if ended[i] or len(windows[i]) >= steps:
                flying[i] = False
                fleet.vec.park(i)
                held = not rows[i]["crashed"]  # the env ends an episode early only by a crash
                yield int(i), gust.gust_result(True, held, 0.0, windows[i], compute[i], envs[0].dt)


def nominal_episode(source: str, seed: int, incline_deg: float, **env_kwargs: Any) -> tuple[Trace, Any, Any]:
    """One full episode of policy ``source`` from ``seed``: its trace, the policy and the vehicle's env."""
    fleet = Fleet([seed], [incline_deg], **env_kwargs)
    pilots = Pilots(source, fleet.vec)
    ((_, trace),) = list(fly_nominal(fleet, pilots))
    fleet.close()
    return trace, pilots.policy_of(0), fleet.vec.envs[0]


def perched_gust_episode(
    source: str,
    seed: int,
    seconds: float = gust.GUST_SECONDS,
    perch_deadline_s: float = gust.PERCH_DEADLINE_S,
    turbulence: TurbulenceParams | None = gust.FAN_TURBULENCE,
    incline_deg: float = 0.0,
    **env_kwargs: Any,
) -> dict[str, Any]:
    """One vehicle's perched gust test (:func:`fly_perched_gust`) in an env long enough for it."""
    length = gust.gust_episode_seconds(seconds, perch_deadline_s)
    fleet = Fleet([seed], [incline_deg], max_episode_seconds=length, **env_kwargs)
    ((_, result),) = list(
        fly_perched_gust(fleet, Pilots(source, fleet.vec), seconds, perch_deadline_s, turbulence)
    )
    fleet.close()
    return result


def hover_gust_episode(
    seed: int,
    seconds: float = gust.GUST_SECONDS,
    turbulence: TurbulenceParams | None = gust.FAN_TURBULENCE,
    incline_deg: float = 0.0,
    **env_kwargs: Any,
) -> dict[str, Any]:
    """The hovering reference of one vehicle (:func:`fly_hover`)."""
    fleet = Fleet([seed], [incline_deg], max_episode_seconds=seconds + 0.5, action_type="rates", **env_kwargs)
    ((_, result),) = list(fly_hover(fleet, seconds, turbulence))
    fleet.close()
    return result


__all__ = [
    "Fleet",
    "fly_hover",
    "fly_nominal",
    "fly_perched_gust",
    "hover_gust_episode",
    "nominal_episode",
    "perched_gust_episode",
]
