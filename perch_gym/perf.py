"""Throughput benchmark: env steps/s per action type against the raw-physics limit.

Everything is measured in one run on one machine, so the ratios are the
figures to compare: env (through ``gymnasium.make``'s wrappers) and bare
``QuadSim.step`` against ``mj_step(model, data, nstep=substeps)`` of the same
model (the physics limit: MuJoCo alone, no rotor/proximity/control work).
"""

from __future__ import annotations

import time
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from perch_gym.control import ACTION_TYPES

# Actions that keep the vehicle near hover under the ceiling for a long time,
# so the timing is of flight, not of resets.
_HOVER_ACTIONS = {
    "rates": np.array([0.4, 0.0, 0.0, 0.0], dtype=np.float32),
    "attitude": np.array([0.4, 0.0, 0.0, 0.0], dtype=np.float32),
    "motors": np.full(4, 0.4, dtype=np.float32),
}
ENV_ID = "perch_gym/PerchCeiling-v0"
# gym-pybullet-drones HoverAviary, 500 Hz physics / 100 Hz control, on this
# machine class (figure given in issue 2): 1,540-1,810 env steps/s.
HOVER_AVIARY_STEPS_PER_S = 1810.0


def _timed_steps(step, n_steps: int, repeats: int) -> float:
    """Best-of-``repeats`` rate (calls/s) of ``step()`` over ``n_steps`` calls."""
    best = 0.0
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(n_steps):
            step()
        best = max(best, n_steps / (time.perf_counter() - start))
    return best


def env_rate(action_type: str, n_steps: int, repeats: int) -> float:
    """Env steps/s through ``gymnasium.make`` (resets on episode end included)."""
    env = gym.make(ENV_ID, action_type=action_type)
    env.reset(seed=0)
    action = _HOVER_ACTIONS[action_type]

    def step() -> None:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()

    for _ in range(200):  # warm-up: numba cache load, allocator
        step()
    rate = _timed_steps(step, n_steps, repeats)
    env.close()
    return rate


def sim_and_raw_rates(n_steps: int, repeats: int) -> dict[str, float]:
    """QuadSim.step and raw mj_step(nstep=substeps) rates on one model."""
    env = gym.make(ENV_ID, action_type="rates")
    env.reset(seed=0)
    sim = env.unwrapped.sim
    action, index = _HOVER_ACTIONS["rates"].astype(np.float64), ACTION_TYPES.index("rates")
    state = (sim.data.qpos.copy(), sim.data.qvel.copy())

    def sim_step() -> None:
        sim.step(action, index)

    def raw_step() -> None:
        mujoco.mj_step(sim.model, sim.data, sim.n_substeps)

    sim_step()
    sim_rate = _timed_steps(sim_step, n_steps, repeats)
    sim.data.qpos[:], sim.data.qvel[:] = state
    sim.data.ctrl[:4] = sim.mass_kg * 9.81 / 4  # hovering, so the same contacts (none) are timed
    sim.data.ctrl[4:] = 0.0
    sim.data.xfrc_applied[:] = 0.0
    raw_rate = _timed_steps(raw_step, n_steps, repeats)
    env.close()
    return {"sim_steps_per_s": sim_rate, "raw_mj_step_per_s": raw_rate, "substeps": sim.n_substeps}


def vector_rate(num_envs: int, n_steps: int) -> float:
    """Total env steps/s of an async vector env with ``num_envs`` worker processes."""
    envs = gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="async")
    envs.reset(seed=0)
    actions = np.tile(_HOVER_ACTIONS["rates"], (num_envs, 1))
    for _ in range(100):
        envs.step(actions)
    start = time.perf_counter()
    for _ in range(n_steps):
        envs.step(actions)
    rate = num_envs * n_steps / (time.perf_counter() - start)
    envs.close()
    return rate


def run(n_steps: int = 5000, repeats: int = 3, progress: Any = None) -> dict[str, Any]:
    """All throughput figures of one run, with their ratios."""
    results: dict[str, Any] = {"env_id": ENV_ID, "n_steps": n_steps, "repeats": repeats}
    results.update(sim_and_raw_rates(n_steps, repeats))
    raw = results["raw_mj_step_per_s"]
    results["sim_over_raw"] = results["sim_steps_per_s"] / raw
    if progress:
        progress.update(1)
    results["env_steps_per_s"] = {}
    for action_type in ACTION_TYPES:
        results["env_steps_per_s"][action_type] = env_rate(action_type, n_steps, repeats)
        if progress:
            progress.update(1)
    results["env_over_raw"] = {k: v / raw for k, v in results["env_steps_per_s"].items()}
    results["env_over_hover_aviary"] = {
        k: v / HOVER_AVIARY_STEPS_PER_S for k, v in results["env_steps_per_s"].items()
    }
    results["vector_async_2_workers_steps_per_s"] = vector_rate(2, max(n_steps // 2, 500))
    if progress:
        progress.update(1)
    return results
