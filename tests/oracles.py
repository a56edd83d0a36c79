"""Benchmark episodes flown the plain way, on one ``gym.make`` env: what the fleets must equal.

The benchmark flies every condition on a fleet of vehicles in one
``PerchVectorEnv`` (``perch_gym.baselines.benchmark.flights``). These loops
fly a task's episode on a single ``perch_gym/Perch-v0`` env, step by step,
as a user would with Gymnasium, so the tests can ask for the fleet's results
bit for bit.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from perch_gym.baselines.benchmark import gust
from perch_gym.baselines.benchmark.batches import flight_result
from perch_gym.baselines.benchmark.metrics import Trace
from perch_gym.baselines.benchmark.pilots import act, policy_factory
from perch_gym.baselines.benchmark.tasks import EpisodeTask, env_kwargs, perch_deadline


def _env(task: EpisodeTask, max_episode_seconds: float | None) -> gym.Env:
    return gym.make("perch_gym/Perch-v0", **env_kwargs(task, max_episode_seconds))


def _compute_ms(compute: list[float]) -> float | None:
    return float(1000.0 * np.mean(compute)) if compute else None


def nominal_alone(task: EpisodeTask) -> dict[str, Any]:
    """A nominal or mission task's result, flown on its own env."""
    env = _env(task, task.episode_seconds)
    policy = policy_factory(task.source)(env)
    trace = Trace()
    obs, info = env.reset(seed=task.seed)
    trace.record(obs, info)
    terminated = truncated = False
    while not (terminated or truncated):
        action, wall = act(policy, obs, not trace.compute_s)
        trace.compute_s.append(wall)
        obs, _, terminated, truncated, info = env.step(action)
        trace.record(obs, info)
    return flight_result(task, trace, env)


def perched_gust_alone(task: EpisodeTask) -> dict[str, Any]:
    """A gust task's result: perch without wind, then the fan, on its own env."""
    deadline = perch_deadline(task)
    env = _env(task, gust.gust_episode_seconds(task.gust_seconds, deadline))
    policy = policy_factory(task.source)(env)
    obs, info = env.reset(seed=task.seed)
    env.unwrapped.sim.set_wind(np.zeros(3))
    test = gust.PerchedGust(env, seconds=task.gust_seconds, perch_deadline_s=deadline)
    compute: list[float] = []
    terminated = truncated = False
    while not (terminated or truncated):
        action, wall = act(policy, obs, not compute)
        compute.append(wall)
        wind = test.wind()
        if wind is not None:
            env.unwrapped.sim.set_wind(wind)
        obs, _, terminated, truncated, info = env.step(action)
        if test.observe(info):
            break
    result = test.result(bool(info["crashed"]), compute)
    result["compute_ms_per_step"] = _compute_ms(result.pop("compute_s"))
    return result


def hover_alone(task: EpisodeTask) -> dict[str, Any]:
    """A hover task's result: the PX4 reference holds its start point in the fan, on its own env."""
    env = _env(task, task.gust_seconds + 0.5)
    obs, info = env.reset(seed=task.seed)
    controller = gust.hover_reference(env, np.array(info["position"]))
    wind = gust.gust_winds(env, gust.GUST_SPEED_M_S, gust.FAN_TURBULENCE)
    window, compute = [], []
    terminated = truncated = False
    while not (terminated or truncated) and len(window) < round(task.gust_seconds / env.unwrapped.dt):
        action, wall = act(controller, obs, not compute)
        compute.append(wall)
        env.unwrapped.sim.set_wind(next(wind))
        obs, _, terminated, truncated, info = env.step(action)
        window.append(np.array(info["position"], dtype=float))
    held = not info["crashed"] and not terminated
    result = gust.gust_result(True, held, 0.0, window, compute, env.unwrapped.dt)
    result["compute_ms_per_step"] = _compute_ms(result.pop("compute_s"))
    return result


def alone(task: EpisodeTask) -> dict[str, Any]:
    """``task``'s result flown on its own env, whatever its kind (not a video)."""
    if task.kind == "gust":
        return perched_gust_alone(task)
    if task.kind == "hover":
        return hover_alone(task)
    return nominal_alone(task)
