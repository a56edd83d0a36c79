"""Throughput benchmark: env steps/s per action type against the raw-physics limit, and its report.

Everything is measured in one run on one machine, so the ratios are the
figures to compare: env (through ``gymnasium.make``'s wrappers) and bare
``QuadSim.step`` against ``mj_step(model, data, nstep=substeps)`` of the same
model (the physics limit: MuJoCo alone, no rotor/proximity/control work).
:func:`write_perf_outputs` writes the ``perch-gym perf`` table and plot.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from perch_gym.control import ACTION_RATES, ACTION_TYPES
from perch_gym.envs.task import TaskConfig
from perch_gym.params import GRAVITY
from perch_gym.util.atomic_files import (
    markdown_table,
    save_figure_atomic,
    write_json_atomic,
    write_text_atomic,
)

# Actions that keep the vehicle near hover under the ceiling for a long time,
# so the timing is of flight, not of resets.
_HOVER_ACTIONS = {
    "rates": np.array([0.4, 0.0, 0.0, 0.0], dtype=np.float32),
    "attitude": np.array([0.4, 0.0, 0.0, 0.0], dtype=np.float32),
    "motors": np.full(4, 0.5, dtype=np.float32),  # the hover throttle through the ESC curve
}
ENV_ID = "perch_gym/PerchCeiling-v0"
# The envs' default task timing (what ENV_ID runs at).
_TASK = TaskConfig()
# Open-loop hover drifts: start over every this many control steps (2 s).
_RESTART_STEPS = round(2.0 / _TASK.control_dt)
# Batch sizes and thread counts of the batched-env table.
BATCH_SIZES = (1, 4, 16, 64)
BATCH_THREADS = (1, 2)
# progress.update() calls of one run(): sim/raw, interpreted, one per action type, vector envs, SB3,
# one per batch size, PPO.
PROGRESS_TICKS = 5 + len(ACTION_TYPES) + len(BATCH_SIZES)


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
    """Env steps/s through ``gymnasium.make``, in 2 s episodes (the resets included)."""
    env = gym.make(ENV_ID, action_type=action_type)
    env.reset(seed=0)
    action = _HOVER_ACTIONS[action_type]

    counter = [0]

    def step() -> None:
        _, _, terminated, truncated, _ = env.step(action)
        counter[0] += 1
        if terminated or truncated or counter[0] % _RESTART_STEPS == 0:  # 2 s episodes
            env.reset()

    for _ in range(200):  # warm-up: numba cache load, allocator
        step()
    rate = _timed_steps(step, n_steps, repeats)
    env.close()
    return rate


def sim_and_raw_rates(n_steps: int, repeats: int) -> dict[str, float]:
    """QuadSim.step and raw mj_step(nstep=substeps) rates on one model, timed in turn.

    Both start from the same hover and are put back there every 2 s of
    simulated time, so both are timed in the same regime (free flight, no
    contacts) rather than wherever an open-loop drift takes them.
    """
    env = gym.make(ENV_ID, action_type="rates")
    env.reset(seed=0)
    sim = env.unwrapped.sim
    action, index = _HOVER_ACTIONS["rates"].astype(np.float64), ACTION_RATES
    position, quat = sim.data.qpos[:3].copy(), sim.data.qpos[3:7].copy()
    counter = [0]

    def restart_every_2_s() -> bool:
        counter[0] += 1
        return counter[0] % _RESTART_STEPS == 0

    def sim_step() -> None:
        sim.step(action, index)
        if restart_every_2_s():
            sim.reset(position, quat)

    def hover_raw() -> None:
        sim.reset(position, quat)
        sim.data.ctrl[:4] = sim.mass_kg * GRAVITY / 4  # rotor thrusts that hold it: hover
        sim.data.ctrl[4:] = 0.0

    def raw_step() -> None:
        mujoco.mj_step(sim.model, sim.data, sim.n_substeps)
        if restart_every_2_s():
            hover_raw()

    sim_step()
    sim_rate = raw_rate = 0.0
    for _ in range(repeats):  # alternate, so a busy moment hurts both alike
        sim.reset(position, quat)
        sim_rate = max(sim_rate, _timed_steps(sim_step, n_steps, 1))
        hover_raw()
        raw_rate = max(raw_rate, _timed_steps(raw_step, n_steps, 1))
    env.close()
    return {"sim_steps_per_s": sim_rate, "raw_mj_step_per_s": raw_rate, "substeps": sim.n_substeps}


_INTERPRETED_SCRIPT = """
import time, numpy as np
from perch_gym.sim import QuadSim
sim = QuadSim(); sim.set_plane(0.0); sim.reset(np.array([0.0, 0.0, 1.0]), np.array([1.0, 0, 0, 0]))
action = np.array([0.4, 0.0, 0.0, 0.0])
start = time.perf_counter()
for _ in range({n}):
    sim.step(action, {rates})
print({n} / (time.perf_counter() - start))
"""


def interpreted_sim_rate(n_steps: int) -> float:
    """QuadSim.step with numba switched off: the same inner loop run by the interpreter."""
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    script = _INTERPRETED_SCRIPT.format(n=n_steps, rates=ACTION_RATES)
    output = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True
    )
    return float(output.stdout.strip().splitlines()[-1])


def sb3_subproc_rate(num_envs: int, n_steps: int) -> float | None:
    """Total env steps/s of SB3's SubprocVecEnv (None when SB3 is not installed)."""
    try:
        from stable_baselines3.common.env_util import make_vec_env
        from stable_baselines3.common.vec_env import SubprocVecEnv
    except ImportError:
        return None
    # "module:id" makes each worker import perch_gym (and so register the ids) first.
    envs = make_vec_env(f"perch_gym:{ENV_ID}", n_envs=num_envs, vec_env_cls=SubprocVecEnv)
    envs.reset()
    return _vector_throughput(envs, num_envs, n_steps)


def vector_rate(num_envs: int, n_steps: int, mode: str = "async") -> float:
    """Total env steps/s of a Gymnasium vector env (``async``: one worker process per env)."""
    envs = gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode=mode)
    envs.reset(seed=0)
    return _vector_throughput(envs, num_envs, n_steps)


def _vector_throughput(envs: Any, num_envs: int, n_steps: int) -> float:
    """Total steps/s of a vector env (autoresetting) under hover actions; closes it."""
    actions = np.tile(_HOVER_ACTIONS["rates"], (num_envs, 1))
    for _ in range(100):
        envs.step(actions)
    start = time.perf_counter()
    for _ in range(n_steps):
        envs.step(actions)
    rate = num_envs * n_steps / (time.perf_counter() - start)
    envs.close()
    return rate


def batched_rate(
    num_envs: int, num_threads: int, n_steps: int, repeats: int, loop: str | None = None
) -> float:
    """Total env steps/s of :class:`perch_gym.envs.vector.PerchVectorEnv` in 2 s episodes (resets included).

    The same hover actions and the same 2 s restarts as the single env's
    figures, so that both are timed in free flight. ``loop``: the compiled
    loop to time (default: the env's own choice for ``num_threads``).
    """
    from perch_gym.envs.vector import PerchVectorEnv

    envs = PerchVectorEnv(
        num_envs=num_envs,
        num_threads=num_threads,
        incline_deg=0.0,
        action_type="rates",
        max_episode_seconds=2.0,
    )
    envs.loop = loop or envs.loop
    envs.reset(seed=0)
    actions = np.tile(_HOVER_ACTIONS["rates"], (num_envs, 1))
    steps = max(n_steps // num_envs, 2 * _RESTART_STEPS)  # at least two episodes per vehicle
    for _ in range(50):
        envs.step(actions)
    rate = num_envs * _timed_steps(lambda: envs.step(actions), steps, repeats)
    envs.close()
    return rate


def loop_rates(n_steps: int, repeats: int, sizes: tuple[int, ...] = (16, 64)) -> dict[str, dict[str, float]]:
    """One thread: the serial loop against numba's parallel loop, alternated twice, per batch size.

    ``{num_envs: {"serial", "parallel", "serial_over_parallel"}}`` (the best rate of each).
    """
    rates: dict[str, dict[str, float]] = {}
    for n in sizes:
        serial = parallel = 0.0
        for _ in range(2):  # alternated, so a change in the machine's speed hits both
            parallel = max(parallel, batched_rate(n, 1, n_steps, repeats, loop="parallel"))
            serial = max(serial, batched_rate(n, 1, n_steps, repeats, loop="serial"))
        rates[str(n)] = {"serial": serial, "parallel": parallel, "serial_over_parallel": serial / parallel}
    return rates


def batched_rates(n_steps: int, repeats: int, tick: Any = None) -> dict[str, dict[str, float]]:
    """``{threads: {num_envs: steps/s}}`` for every batch size and thread count."""
    import numba

    threads = [t for t in BATCH_THREADS if t <= numba.config.NUMBA_NUM_THREADS]
    rates: dict[str, dict[str, float]] = {str(t): {} for t in threads}
    for n in BATCH_SIZES:
        for t in threads:
            rates[str(t)][str(n)] = batched_rate(n, t, n_steps, repeats)
        if tick:
            tick()
    return rates


def ppo_rates(n_envs: int = 8, timesteps: int = 16384) -> dict[str, float] | None:
    """PPO training env steps/s (SB3 defaults, n_steps=256) on the batched SB3 env and on DummyVecEnv.

    The same hyperparameters, seed and env arguments for both; None when SB3
    is not installed.
    """
    try:
        from stable_baselines3 import PPO
        from stable_baselines3.common.vec_env import DummyVecEnv
    except ImportError:
        return None
    from perch_gym.sb3 import make_perch_vec_env

    kwargs = {"action_type": "attitude", "randomize": True}
    makers = {
        "batched": lambda: make_perch_vec_env(ENV_ID, n_envs=n_envs, seed=0, **kwargs),
        "dummy": lambda: DummyVecEnv([lambda: gym.make(ENV_ID, **kwargs) for _ in range(n_envs)]),
    }
    rates = {}
    for name, make in makers.items():
        venv = make()
        model = PPO("MlpPolicy", venv, n_steps=256, batch_size=256, seed=0, device="cpu")
        model.learn(total_timesteps=n_envs * 256)  # warm-up: compilation, first rollout
        start = time.perf_counter()
        model.learn(total_timesteps=timesteps, reset_num_timesteps=False)
        rates[name] = timesteps / (time.perf_counter() - start)
        venv.close()
    return rates


def run(n_steps: int = 5000, repeats: int = 3, progress: Any = None) -> dict[str, Any]:
    """All throughput figures of one run, with their ratios."""
    results: dict[str, Any] = {"env_id": ENV_ID, "n_steps": n_steps, "repeats": repeats}

    def tick() -> None:
        if progress:
            progress.update(1)

    results.update(sim_and_raw_rates(n_steps, repeats))
    raw = results["raw_mj_step_per_s"]
    results["sim_over_raw"] = results["sim_steps_per_s"] / raw
    tick()
    results["interpreted_sim_steps_per_s"] = interpreted_sim_rate(max(n_steps // 10, 200))
    results["interpreted_over_raw"] = results["interpreted_sim_steps_per_s"] / raw
    tick()
    results["env_steps_per_s"] = {}
    for action_type in ACTION_TYPES:
        results["env_steps_per_s"][action_type] = env_rate(action_type, n_steps, repeats)
        tick()
    results["env_over_raw"] = {k: v / raw for k, v in results["env_steps_per_s"].items()}
    vector_steps = max(n_steps // 2, 500)
    results["vector_async_2_workers_steps_per_s"] = vector_rate(2, vector_steps)
    results["vector_sync_2_envs_steps_per_s"] = vector_rate(2, vector_steps, mode="sync")
    tick()
    results["sb3_subproc_2_workers_steps_per_s"] = sb3_subproc_rate(2, vector_steps)
    tick()
    results["batched_steps_per_s"] = batched_rates(4 * n_steps, repeats, tick)
    results["batched_loop_one_thread"] = loop_rates(4 * n_steps, repeats)
    results["ppo_8_envs_steps_per_s"] = ppo_rates(8, timesteps=max(2048, 4 * n_steps))
    tick()
    return results


def _throughput_rows(results: dict[str, Any]) -> list[list[Any]]:
    """[what, steps/s, / raw physics] for every rate in ``results``."""
    raw = results["raw_mj_step_per_s"]
    rows = [
        [f"raw mj_step (nstep={results['substeps']})", raw, 1.0],
        ["QuadSim.step (compiled loop)", results["sim_steps_per_s"], results["sim_over_raw"]],
    ]
    interpreted = results["interpreted_sim_steps_per_s"]
    rows.append(["QuadSim.step, same loop interpreted", interpreted, interpreted / raw])
    for kind, rate in results["env_steps_per_s"].items():
        rows.append([f"env step, {kind}", rate, rate / raw])
    for label, key in (
        ("gymnasium async vector env, 2 workers", "vector_async_2_workers_steps_per_s"),
        ("gymnasium sync vector env, 2 envs", "vector_sync_2_envs_steps_per_s"),
        ("SB3 SubprocVecEnv, 2 workers", "sb3_subproc_2_workers_steps_per_s"),
    ):
        if results[key] is not None:
            rows.append([f"{label} (total)", results[key], results[key] / raw])
    return rows


def _batched_rows(results: dict[str, Any]) -> list[list[Any]]:
    """[N, steps/s 1 thread, / raw, steps/s 2 threads, / raw, 2 threads / 1] per batch size."""
    raw, rates = results["raw_mj_step_per_s"], results.get("batched_steps_per_s") or {}
    one, two = rates.get("1", {}), rates.get("2", {})
    rows = []
    for n, single in one.items():
        both = two.get(n)
        rows.append(
            [n, single, single / raw] + ([both, both / raw, both / single] if both else ["-", "-", "-"])
        )
    return rows


def perf_table(results: dict[str, Any]) -> str:
    """The Markdown report: throughput with its ratios, the batched env, then MINCO planning times."""
    # No peer column: a peer's rate from another day moves with that day's machine speed, and
    # gym-pybullet-drones does not install from PyPI here to be timed in the same run.
    headers = ["what", "steps/s", "/ raw physics"]
    table = markdown_table(headers, _throughput_rows(results))
    batched = _batched_rows(results)
    if batched:
        headers = [
            "vehicles N",
            "steps/s, 1 thread",
            "/ raw",
            "steps/s, 2 threads",
            "/ raw",
            "2 threads / 1",
        ]
        table += "\nPerchVectorEnv (one compiled call per step, total env steps/s)\n\n"
        table += markdown_table(headers, batched)
    loops = results.get("batched_loop_one_thread")
    if loops:
        rows = [[n, r["serial"], r["parallel"], r["serial_over_parallel"]] for n, r in loops.items()]
        table += "\nPerchVectorEnv on one thread: the serial loop against numba's parallel loop\n\n"
        table += markdown_table(
            ["vehicles N", "serial, steps/s", "parallel, steps/s", "serial / parallel"], rows
        )
    ppo = results.get("ppo_8_envs_steps_per_s")
    if ppo:
        rows = [
            [
                "perch_gym.sb3.make_perch_vec_env (batched)",
                ppo["batched"],
                ppo["batched"] / ppo["dummy"],
            ],
            ["SB3 DummyVecEnv of 8 PerchEnv", ppo["dummy"], 1.0],
        ]
        table += "\nPPO training, 8 envs, attitude actions, randomize=True (env steps/s)\n\n"
        table += markdown_table(["vec env", "steps/s", "/ DummyVecEnv"], rows)
    if isinstance(results["planning_ms"], dict):
        plan_rows = [
            [case, t["cold"]["median_ms"], t["cold"]["max_ms"], t["warm"]["median_ms"], t["warm"]["max_ms"]]
            for case, t in results["planning_ms"].items()
        ]
        headers = ["case", "cold median", "cold max", "warm median", "warm max"]
        table += "\nMINCO planning time (ms)\n\n" + markdown_table(headers, plan_rows)
    mpc = results.get("mpc_ms")
    if isinstance(mpc, dict):
        rows = [[mpc["cycles"], mpc["median_ms"], mpc["p99_ms"], mpc["max_ms"], mpc["infeasible_cycles"]]]
        headers = ["cycles", "median", "99th percentile", "max", "infeasible cycles"]
        table += "\nPerching MPC solve time per cycle, closed loop (ms)\n\n" + markdown_table(headers, rows)
    if results.get("training"):
        from perch_gym.tools.perf_training import training_table

        table += training_table(results["training"])
    return table


def _plot_perf(rows: list[list[Any]], path: Path) -> Path:
    """Horizontal bars of the throughput rows."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.barh([r[0] for r in rows], [r[1] for r in rows])
    control_hz, physics_hz = 1.0 / _TASK.control_dt, 1.0 / _TASK.physics_dt
    ax.set_xlabel(f"steps/s ({control_hz:.0f} Hz control, {physics_hz:.0f} Hz physics)")
    ax.invert_yaxis()
    fig.tight_layout()
    saved = save_figure_atomic(fig, path)
    plt.close(fig)
    return saved


def write_perf_outputs(results: dict[str, Any], out_dir: Path) -> list[Path]:
    """perf.json, the Markdown table (perf.md) and a PNG bar plot of ``results`` under ``out_dir``."""
    out_dir = Path(out_dir)
    return [
        write_json_atomic(out_dir / "perf.json", results),
        write_text_atomic(out_dir / "perf.md", perf_table(results)),
        _plot_perf(_throughput_rows(results), out_dir / "perf.png"),
    ]
