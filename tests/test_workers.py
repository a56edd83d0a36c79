"""The benchmark's workers (and multiprocessing's resource tracker) end when their parent is killed."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

PARENT = """
from perch_gym.baselines.benchmark.backends import run_tasks
from perch_gym.baselines.benchmark.tasks import EpisodeTask
tasks = [
    EpisodeTask("sleepy", "tests.helpers:SleepingPolicy", "rates", 0.0, "nominal", i, i, randomize=False)
    for i in range(4)
]
run_tasks(tasks, lambda task, result, error: None, workers=2)
"""


def _children(pid: int) -> dict[int, str]:
    """Live processes whose parent is ``pid``: pid -> command line."""
    found = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            command = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if int(fields[1]) == pid and fields[0] != "Z":
            found[int(entry.name)] = command
    return found


def _alive(pid: int) -> bool:
    try:
        state = (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"  # a zombie has ended; only its exit status waits to be collected


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_workers_and_the_resource_tracker_end_with_a_killed_parent():
    parent = subprocess.Popen(
        [sys.executable, "-c", PARENT], cwd=ROOT, env={**os.environ, "MUJOCO_GL": "egl"}
    )
    try:
        deadline = time.monotonic() + 300.0  # bounds only: a loaded machine starts workers slowly
        children: dict[int, str] = {}
        while time.monotonic() < deadline:
            children = _children(parent.pid)
            workers = [p for p, c in children.items() if "spawn_main" in c]
            if len(workers) == 2 and any("resource_tracker" in c for c in children.values()):
                break
            time.sleep(0.2)
        assert len([c for c in children.values() if "spawn_main" in c]) == 2, children
        time.sleep(3.0)  # the workers import perch_gym and start their (long) episodes
        assert all(_alive(pid) for pid in children)
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait()
        killed = time.monotonic()
        while any(_alive(pid) for pid in children) and time.monotonic() - killed < 60.0:
            time.sleep(0.1)
        left = {pid: children[pid] for pid in children if _alive(pid)}
        assert not left, (
            f"still running {time.monotonic() - killed:.1f} s after the parent was killed: {left}"
        )
    finally:
        for pid in children:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
        if parent.poll() is None:
            parent.kill()


@pytest.mark.parametrize("index", [0, 1])
def test_each_compile_group_compiles_its_kernels(index):
    # A worker's share of the first compile (baselines/benchmark/warm_up.py): group 0 is the
    # batched step, group 1 the single env's step and the MINCO planner's objective.
    from perch_gym.baselines.benchmark.warm_up import COMPILE_GROUPS, compile_group
    from perch_gym.baselines.scripted import planner_kernel
    from perch_gym.envs import vector
    from perch_gym.sim import kernel

    compile_group(index + len(COMPILE_GROUPS))  # the index wraps around the groups
    kernels = [vector._step_all_serial] if index == 0 else [kernel.control_step, planner_kernel.objective]
    for dispatcher in kernels:
        assert dispatcher.signatures, f"{dispatcher.py_func.__name__} has no compiled signature"
