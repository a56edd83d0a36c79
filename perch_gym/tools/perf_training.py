"""``perch-gym perf --training``: how fast training runs under each thread setting, idle and shared.

Every figure is taken in one run, each in a fresh process (thread pools are
set before torch, JAX and numba start), so that the ratios between them are
what to compare:

- the batched env alone (16 vehicles, ``attitude``, randomised, uniform
  random actions) on 1 and 2 compiled-step threads: the rate learning is
  bounded by;
- PPO with the ceiling's shipped settings (``train/hyperparams/ppo.yml``,
  16 vehicles, rollouts of 16,384 steps) at one thread each and at two each,
  alone and beside a busy loop on one core; and two one-thread runs side by
  side, whose sum is set against one run alone;
- ``PerchVectorEnv`` of 64 vehicles against one ``PerchEnv``, idle and loaded;
- the off-policy learners at the same settings (16 vehicles, batches of 256,
  two 256-unit layers, 2 gradient steps per vector step): SB3's SAC, SBX's
  SAC and CrossQ, one thread each.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from contextlib import contextmanager, nullcontext
from typing import Any

import numpy as np

ENV_ID = "perch_gym/PerchCeiling-v0"
ENV_KWARGS = {"action_type": "attitude", "randomize": True}
# The off-policy settings every learner is timed at (one update per 8 env steps).
OFF_POLICY = {"learning_rate": 3e-4, "buffer_size": 100_000, "batch_size": 256, "learning_starts": 1000,
              "train_freq": 1, "gradient_steps": 2, "policy_kwargs": "dict(net_arch=[256, 256])"}  # fmt: skip
OFF_POLICY_ALGOS = ("sac", "sbx_sac", "sbx_crossq")
PROGRESS_TICKS = 5  # progress.update() calls of one run()


def _thread_environment(learner: int) -> dict[str, str]:
    """Environment variables that hold torch's, BLAS's and XLA's pools to ``learner`` threads."""
    env = dict(os.environ, OMP_NUM_THREADS=str(learner), MKL_NUM_THREADS=str(learner))
    env["NUMBA_NUM_THREADS"] = str(os.cpu_count() or 1)  # the step's own count is set per measurement
    if learner == 1:
        env["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
    return env


def _worker(spec: dict[str, Any]) -> subprocess.Popen:
    """Start one measurement in a fresh process; its rate comes back as the last line it prints."""
    command = [sys.executable, "-m", "perch_gym.tools.perf_training", json.dumps(spec)]
    learner = int(spec.get("threads", [1, 1])[0])
    return subprocess.Popen(command, stdout=subprocess.PIPE, env=_thread_environment(learner), text=True)


def _result(process: subprocess.Popen) -> float:
    out, _ = process.communicate()
    if process.returncode != 0:
        raise RuntimeError(f"a perf --training measurement failed (exit {process.returncode})")
    return float(out.strip().splitlines()[-1])


def measure(spec: dict[str, Any]) -> float:
    """One measurement's rate (env steps/s), in a fresh process."""
    return _result(_worker(spec))


@contextmanager
def busy_core():
    """A busy loop on one core for the duration (another user's job, as the machine is shared)."""
    loop = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        time.sleep(0.5)
        yield
    finally:
        loop.kill()
        loop.wait()


def _env_rate(n_envs: int, step_threads: int, steps: int) -> float:
    from perch_gym.sb3 import make_perch_vec_env

    venv = make_perch_vec_env(ENV_ID, n_envs=n_envs, seed=0, num_threads=step_threads, **ENV_KWARGS)
    venv.reset()
    actions = np.random.default_rng(0).uniform(-1, 1, size=(steps // n_envs + 100, n_envs, 4))
    for action in actions[:100]:  # warm-up: compilation
        venv.step(action.astype(np.float32))
    start = time.perf_counter()
    for action in actions[100:]:
        venv.step(action.astype(np.float32))
    return (len(actions) - 100) * n_envs / (time.perf_counter() - start)


def _single_rate(steps: int) -> float:
    import gymnasium as gym

    import perch_gym  # noqa: F401  (registers the ids)

    env = gym.make(ENV_ID, **ENV_KWARGS)
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(steps + 100, 4)).astype(np.float32)
    start = None
    for i, action in enumerate(actions):
        if i == 100:
            start = time.perf_counter()
        if env.step(action)[2:4] != (False, False):
            env.reset()
    return steps / (time.perf_counter() - start)


def _learner_rate(algo: str, threads: list[int], steps: int) -> float:
    """Env steps/s of ``algo`` learning after a warm-up (PPO: one rollout; off-policy: 3,000 steps)."""
    import torch
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from perch_gym.sb3 import make_perch_vec_env
    from perch_gym.sb3.hyperparams import load_hyperparams

    torch.set_num_threads(threads[0])
    hyperparams = load_hyperparams("ppo", ENV_ID) if algo == "ppo" else dict(OFF_POLICY)
    venv = VecNormalize(VecMonitor(make_perch_vec_env(ENV_ID, 16, 0, num_threads=threads[1], **ENV_KWARGS)))
    model = _model(algo, hyperparams, venv)
    warm_up = 16 * int(hyperparams.get("n_steps", 0)) or 3000
    model.learn(warm_up)
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - start)


def _model(algo: str, hyperparams: dict[str, Any], venv: Any) -> Any:
    from perch_gym.sb3.hyperparams import algorithm_kwargs
    from perch_gym.sb3.sb3_zip import algorithm_class
    from perch_gym.sb3.sbx_zip import SBX_ALGORITHMS, build_sbx_model

    if algo in SBX_ALGORITHMS:
        return build_sbx_model(algo, hyperparams, venv, seed=0)
    kwargs = algorithm_kwargs(algo, hyperparams, 4)
    return algorithm_class(algo)("MlpPolicy", venv, seed=0, device="cpu", **kwargs)


def run_worker(spec: dict[str, Any]) -> float:
    """The measurement ``spec`` names, in this process."""
    kind, steps = spec["kind"], int(spec["steps"])
    if kind == "env":
        return _env_rate(int(spec["n_envs"]), int(spec["threads"][1]), steps)
    if kind == "single":
        return _single_rate(steps)
    return _learner_rate(kind, list(spec["threads"]), steps)


def _ppo_rows(ppo_steps: int, tick: Any) -> dict[str, Any]:
    """PPO alone and beside a busy core at (1, 1) and (2, 2) threads, and two runs side by side."""
    rows: dict[str, Any] = {}
    for threads in ([1, 1], [2, 2]):
        spec = {"kind": "ppo", "threads": threads, "steps": ppo_steps}
        key = f"{threads[0]},{threads[1]}"
        rows[f"ppo {key} idle"] = measure(spec)
        with busy_core():
            rows[f"ppo {key} beside a busy core"] = measure(spec)
        tick()
    pair = [_worker({"kind": "ppo", "threads": [1, 1], "steps": ppo_steps}) for _ in range(2)]
    rows["ppo 1,1 two side by side (each)"] = [_result(process) for process in pair]
    tick()
    return rows


def _env_rows(env_steps: int, tick: Any) -> dict[str, Any]:
    """The 16-vehicle VecEnv alone on 1 and 2 threads, and 64 vehicles against one env, idle and loaded."""
    rows: dict[str, Any] = {}
    for load in ("idle", "beside a busy core"):
        with busy_core() if load != "idle" else nullcontext():
            for threads in (1, 2):
                rows[f"vecenv 16, {threads} thread(s), {load}"] = measure(
                    {"kind": "env", "n_envs": 16, "threads": [1, threads], "steps": env_steps}
                )
            rows[f"vecenv 64, 1 thread, {load}"] = measure(
                {"kind": "env", "n_envs": 64, "threads": [1, 1], "steps": env_steps}
            )
            rows[f"one PerchEnv, {load}"] = measure({"kind": "single", "steps": env_steps // 4})
        tick()
    return rows


def run(ppo_steps: int = 32_768, env_steps: int = 80_000, off_policy_steps: int = 8_000,
        progress: Any = None) -> dict[str, Any]:  # fmt: skip
    """Every figure of ``perf --training``, with the ratios its targets are stated in."""

    def tick() -> None:
        if progress:
            progress.update(1)

    rates = {**_env_rows(env_steps, tick), **_ppo_rows(ppo_steps, tick)}
    for algo in OFF_POLICY_ALGOS:
        rates[f"{algo}, 1,1 idle"] = measure({"kind": algo, "threads": [1, 1], "steps": off_policy_steps})
    tick()
    return {"rates": rates, "ratios": ratios(rates)}


def ratios(rates: dict[str, Any]) -> dict[str, float]:
    """The ratios the training-speed targets are stated in."""
    env_one = rates["vecenv 16, 1 thread(s), idle"]
    pair, ppo = rates["ppo 1,1 two side by side (each)"], rates["ppo 1,1 idle"]
    return {
        "ppo default / env alone on one thread": ppo / env_one,
        "two runs side by side / one alone": sum(pair) / ppo,
        "ppo 1,1 beside a busy core / ppo 1,1 idle": rates["ppo 1,1 beside a busy core"] / ppo,
        "ppo 2,2 beside a busy core / ppo 1,1 beside a busy core": rates["ppo 2,2 beside a busy core"]
        / rates["ppo 1,1 beside a busy core"],
        "vecenv 64 / one PerchEnv, idle": rates["vecenv 64, 1 thread, idle"] / rates["one PerchEnv, idle"],
        "vecenv 64 / one PerchEnv, beside a busy core": rates["vecenv 64, 1 thread, beside a busy core"]
        / rates["one PerchEnv, beside a busy core"],
        "sbx_sac / sac": rates["sbx_sac, 1,1 idle"] / rates["sac, 1,1 idle"],
        "sbx_crossq / sac": rates["sbx_crossq, 1,1 idle"] / rates["sac, 1,1 idle"],
    }


def training_table(result: dict[str, Any]) -> str:
    """The Markdown section of ``perf --training``."""
    from perch_gym.util.atomic_files import markdown_table

    rows = [[name, ", ".join(f"{v:,.0f}" for v in rate) if isinstance(rate, list) else rate]
            for name, rate in result["rates"].items()]  # fmt: skip
    text = "\nTraining speed (env steps/s; threads: learner,step)\n\n"
    text += markdown_table(["what", "env steps/s"], rows)
    text += "\nTraining-speed ratios (measured in this run)\n\n"
    return text + markdown_table(["ratio", "value"], [[k, v] for k, v in result["ratios"].items()])


if __name__ == "__main__":
    import warnings

    warnings.filterwarnings("ignore")
    print(run_worker(json.loads(sys.argv[1])))
