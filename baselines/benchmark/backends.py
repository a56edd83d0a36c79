"""Run benchmark episodes in batches on local worker processes or a Ray cluster, in any order.

The tasks go in batches (:func:`perch_gym.baselines.benchmark.batches.group_batches`:
a cell's episodes in one vector env), spread over the workers. Each task
carries its own seed, so the results do not depend on the backend, the
worker count or the order the batches finish in. Local workers hand each
episode back the moment it ends, through a queue, so the caller caches it at
once; a Ray task is a batch and hands its episodes back when it ends. A
batch that raises gives its error text to each of its episodes not yet
finished; the other batches go on.
"""

from __future__ import annotations

import os
import queue
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from typing import Any

from perch_gym.baselines.benchmark.batches import Episode, group_batches, run_batch
from perch_gym.baselines.benchmark.records import BACKENDS, new_profile
from perch_gym.baselines.benchmark.tasks import EpisodeTask
from perch_gym.baselines.benchmark.warm_up import compile_group

OnResult = Callable[[EpisodeTask, "dict[str, Any] | None", "str | None"], None]
OnProfile = Callable[["dict[str, float]"], None]


def _error_text(error: BaseException) -> str:
    last = traceback.extract_tb(error.__traceback__)[-1] if error.__traceback__ else None
    where = f" ({os.path.basename(last.filename)}:{last.lineno})" if last else ""
    return f"{type(error).__name__}: {error}{where}"


def safe_batch(tasks: list[EpisodeTask], profile: dict[str, float]) -> Iterator[Episode]:
    """:func:`run_batch`, with an error for each unfinished episode instead of a raise."""
    done: set[EpisodeTask] = set()
    try:
        for task, result, error in run_batch(tasks, profile):
            done.add(task)
            yield task, result, error
    except Exception as error:  # a policy that raises must not take the other batches down
        text = _error_text(error)
        for task in tasks:
            if task not in done:
                yield task, None, text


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


_EPISODES: Any = None  # a worker's queue to the parent: one (task, result, error) per finished episode


def _worker_setup(parent_pid: int, episodes: Any, started: Any) -> None:
    global _EPISODES
    os.environ.setdefault("MUJOCO_GL", "egl")
    _EPISODES = episodes
    # A worker may end with episodes unsent only when the parent stopped reading (it raised):
    # then do not wait on the full pipe at exit. Otherwise the parent reads every episode first.
    episodes.cancel_join_thread()
    _exit_with_parent(parent_pid)
    with started.get_lock():  # this worker's number, to pick its share of the compiling
        index = started.value
        started.value += 1
    try:
        compile_group(index)
    except Exception:  # noqa: S110 - a batch meets the same error and reports it per episode
        pass


def _batch_in_worker(tasks: list[EpisodeTask]) -> dict[str, float]:
    """Run a batch in a worker, each episode to the parent as it ends; return the batch's profile."""
    profile = new_profile()
    for episode in safe_batch(tasks, profile):
        _EPISODES.put(episode)
    return profile


def run_tasks(
    tasks: Iterable[EpisodeTask],
    on_result: OnResult,
    backend: str = "local",
    workers: int = 1,
    on_profile: OnProfile | None = None,
) -> None:
    """Run every task, calling ``on_result(task, result, error)`` as each episode finishes.

    Args:
        tasks: the episodes to run.
        on_result: called in this process once per task (result None when it raised).
        backend: ``local`` (worker processes; ``workers == 1`` runs in this process) or ``ray``.
        workers: local worker processes (``ray``: CPUs of a local cluster that this call starts).
        on_profile: called with each batch's wall-clock split
            (:func:`perch_gym.baselines.benchmark.records.new_profile`) when it ends.

    """
    tasks = list(tasks)
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    batches = group_batches(tasks, workers) if tasks else []
    on_profile = on_profile or (lambda profile: None)
    if backend == "ray":
        _run_ray(batches, on_result, on_profile, workers)
    elif workers == 1 or len(batches) <= 1:
        for batch in batches:
            profile = new_profile()
            for episode in safe_batch(batch, profile):
                on_result(*episode)
            on_profile(profile)
    else:
        _run_pool(batches, on_result, on_profile, workers)


def _run_pool(batches: list[list[EpisodeTask]], on_result: OnResult, on_profile: OnProfile, workers: int):
    # spawn, not fork: the parent may hold torch/OpenMP threads, which do not survive a fork.
    context = get_context("spawn")
    episodes = context.Queue()
    started = context.Value("i", 0)
    waiting = {task for batch in batches for task in batch}
    with ProcessPoolExecutor(
        workers, mp_context=context, initializer=_worker_setup, initargs=(os.getpid(), episodes, started)
    ) as pool:
        futures = {pool.submit(_batch_in_worker, batch): batch for batch in batches}
        try:
            while waiting:
                try:
                    episode = episodes.get(timeout=PARENT_POLL_S)
                except queue.Empty:
                    _give_up_on_dead_batches(futures, waiting, episodes, on_result)
                    continue
                waiting.discard(episode[0])
                on_result(*episode)
        except BaseException:  # Ctrl-C or a failed write: start no more batches
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        for future in futures:
            if future.exception() is None:
                on_profile(future.result())


def _give_up_on_dead_batches(futures: dict, waiting: set, episodes: Any, on_result: OnResult) -> None:
    """Episodes of a batch whose worker died (the pool broke): an error each, once the queue is empty."""
    failed = [(f, batch) for f, batch in futures.items() if f.done() and f.exception() is not None]
    for future, batch in failed:
        lost = [task for task in batch if task in waiting]
        if not lost:
            continue
        try:  # what the worker sent before it died may still be on its way
            while True:
                episode = episodes.get(timeout=PARENT_POLL_S)
                waiting.discard(episode[0])
                on_result(*episode)
        except queue.Empty:
            pass
        for task in batch:
            if task in waiting:
                waiting.discard(task)
                on_result(task, None, _error_text(future.exception()))


def _batch_collected(tasks: list[EpisodeTask]) -> tuple[list[Episode], dict[str, float]]:
    """A whole batch's episodes and profile (a Ray task's return value)."""
    profile = new_profile()
    return list(safe_batch(tasks, profile)), profile


def _run_ray(batches: list[list[EpisodeTask]], on_result: OnResult, on_profile: OnProfile, workers: int):
    try:
        import ray
    except ImportError as error:
        raise RuntimeError("--backend ray needs Ray: pip install 'perch_gym[ray]'") from error
    if not ray.is_initialized():
        # RAY_ADDRESS (if set) makes this join an existing cluster instead of starting one.
        ray.init(num_cpus=None if os.environ.get("RAY_ADDRESS") else workers, log_to_driver=False)
    remote = ray.remote(num_cpus=1)(_batch_collected).options(
        runtime_env={"env_vars": {"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}}
    )
    pending = [remote.remote(batch) for batch in batches]
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        for ref in done:
            finished, profile = ray.get(ref)
            for episode in finished:
                on_result(*episode)
            on_profile(profile)
