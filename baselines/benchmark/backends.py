"""Run benchmark episodes on local worker processes or a Ray cluster, in any order.

Each task carries its own seed, so the results do not depend on the backend,
the worker count or the order the tasks finish in. A task that raises gives
its error text instead of a result; the others go on.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from typing import Any

from perch_gym.baselines.benchmark.episodes import EpisodeTask, run_task

BACKENDS = ("local", "ray")
OnResult = Callable[[EpisodeTask, "dict[str, Any] | None", "str | None"], None]


def _safe_run(task: EpisodeTask) -> tuple[dict[str, Any] | None, str | None]:
    try:
        return run_task(task), None
    except Exception as error:  # a policy that raises must not take the other episodes down
        last = traceback.extract_tb(error.__traceback__)[-1]
        return None, f"{type(error).__name__}: {error} ({os.path.basename(last.filename)}:{last.lineno})"


PARENT_POLL_S = 0.5  # how often a worker looks whether the benchmark that started it is still alive


def _exit_with_parent(parent_pid: int) -> None:
    """End this worker as soon as its parent is gone (even killed with SIGKILL, which runs no clean-up).

    The pool's queues cannot tell: each worker holds a copy of both ends of
    its pipes, so none ever sees the end of the input. A daemon thread looks
    at the parent's pid instead; on Linux the kernel also sends SIGKILL
    (``PR_SET_PDEATHSIG``) the moment the parent dies. With the workers gone,
    multiprocessing's resource tracker sees its pipe close and ends too.
    """
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGKILL)  # 1 = PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass  # the thread below still does it, within PARENT_POLL_S

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(PARENT_POLL_S)
        os._exit(1)

    if os.getppid() != parent_pid:  # the parent died before we got here
        os._exit(1)
    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _worker_setup(parent_pid: int) -> None:
    os.environ.setdefault("MUJOCO_GL", "egl")
    _exit_with_parent(parent_pid)


def run_tasks(
    tasks: Iterable[EpisodeTask], on_result: OnResult, backend: str = "local", workers: int = 1
) -> None:
    """Run every task, calling ``on_result(task, result, error)`` as each one finishes.

    Args:
        tasks: the episodes to run.
        on_result: called in this process once per task (result None when it raised).
        backend: ``local`` (worker processes; ``workers == 1`` runs in this process) or ``ray``.
        workers: local worker processes (``ray``: CPUs of a local cluster that this call starts).

    """
    tasks = list(tasks)
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "ray":
        _run_ray(tasks, on_result, workers)
    elif workers == 1 or len(tasks) <= 1:
        for task in tasks:
            on_result(task, *_safe_run(task))
    else:
        # spawn, not fork: the parent may hold torch/OpenMP threads, which do not survive a fork.
        context = get_context("spawn")
        with ProcessPoolExecutor(
            workers, mp_context=context, initializer=_worker_setup, initargs=(os.getpid(),)
        ) as pool:
            futures = {pool.submit(_safe_run, task): task for task in tasks}
            for future in as_completed(futures):
                on_result(futures[future], *future.result())


def _run_ray(tasks: list[EpisodeTask], on_result: OnResult, workers: int) -> None:
    try:
        import ray
    except ImportError as error:
        raise RuntimeError("--backend ray needs Ray: pip install 'perch_gym[ray]'") from error
    if not ray.is_initialized():
        # RAY_ADDRESS (if set) makes this join an existing cluster instead of starting one.
        ray.init(num_cpus=None if os.environ.get("RAY_ADDRESS") else workers, log_to_driver=False)
    remote = ray.remote(num_cpus=1)(_safe_run).options(
        runtime_env={"env_vars": {"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}}
    )
    pending = {remote.remote(task): task for task in tasks}
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        for ref in done:
            on_result(pending.pop(ref), *ray.get(ref))
