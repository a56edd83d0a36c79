"""Compile the numba kernels once, split over the local workers, before their batches.

On a machine with no numba cache yet (a fresh clone) every worker process
compiles each kernel it meets: the batched step (about 30 s of CPU), and
the single env's step (the videos) with the MINCO planner's objective (the
scripted pipeline), about 30 s together. Worker ``k`` compiles group ``k`` of
:data:`COMPILE_GROUPS` first; numba writes each to its on-disk cache, and a
worker that meets a kernel later loads it from there instead of compiling it
again. With a warm cache a group takes a fraction of a second.
"""

from __future__ import annotations

import numpy as np


def compile_batched() -> None:
    """The batched env's step (one compile serves every action type: it is an integer argument)."""
    from perch_gym.envs.vector import PerchVectorEnv

    vec = PerchVectorEnv(1, num_threads=1)
    vec.reset(seed=0)
    vec.step(np.zeros((1, 4)))
    vec.close()


def compile_single_and_planner() -> None:
    """A single env's step and the scripted pipeline's first plan."""
    import gymnasium as gym

    from perch_gym.baselines.scripted import ScriptedPerchPolicy

    env = gym.make("perch_gym/Perch-v0", incline_deg=90.0)
    obs, _ = env.reset(seed=0)
    action, _ = ScriptedPerchPolicy(env).predict(obs)  # plans: compiles the planner's objective
    env.step(action)
    env.close()


COMPILE_GROUPS = (compile_batched, compile_single_and_planner)


def compile_group(index: int) -> None:
    """Compile group ``index`` (modulo the number of groups) of :data:`COMPILE_GROUPS`."""
    COMPILE_GROUPS[index % len(COMPILE_GROUPS)]()
