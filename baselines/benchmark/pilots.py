"""Who flies the benchmark's vehicles: a policy's source made into a policy, once per process.

An SB3 policy (a zip) is loaded once per process and predicts for every
vehicle of a batch in one call, in fixed blocks (:class:`BlockPredictor`), so
that a vehicle flies the same episode in any batch; a recurrent one keeps
each vehicle's memory apart. A ``module:factory`` policy (the scripted
pipeline) and a residual one (the pipeline inside it) are built once per
vehicle from that vehicle's env. :class:`Pilots` is the choice made for one
batch.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from perch_gym.policies import import_factory
from perch_gym.sb3.memory import VehicleMemory, is_recurrent

_POLICIES: dict[str, Any] = {}  # per process: an SB3 policy is loaded once (its memory is kept apart)
PREDICT_ROWS = 16  # an SB3 policy always predicts blocks of this many observations (see BlockPredictor)


class BlockPredictor:
    """An SB3 policy that predicts in blocks of :data:`PREDICT_ROWS` rows, one observation or many.

    torch rounds a matrix product differently for different numbers of rows
    (one observation against a batch: actions apart by ~1e-7, which a
    perching flight can grow into another outcome). In blocks of a fixed
    size, padded with zeros, an observation gets the same action bit for bit
    wherever it lies in the block and whatever the other rows hold (checked
    for every shipped policy), so a batch of vehicles flies exactly the
    episodes that each would fly alone.
    """

    def __init__(self, policy: Any) -> None:
        self.policy = policy

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """SB3's ``predict`` for ``(32,)`` or ``(n, 32)``: actions ``(4,)`` or ``(n, 4)``, and the state.

        A recurrent policy's ``state`` (vehicles on axis 1, :mod:`perch_gym.sb3.memory`)
        is padded and split into the same blocks as the observations.
        """
        obs = np.asarray(observation, dtype=np.float32)
        rows = obs.reshape(-1, obs.shape[-1])
        padded = np.zeros((-(-len(rows) // PREDICT_ROWS) * PREDICT_ROWS, rows.shape[1]), dtype=np.float32)
        padded[: len(rows)] = rows
        starts = np.zeros(len(padded), dtype=bool)
        if episode_start is not None:
            starts[: len(rows)] = np.asarray(episode_start, dtype=bool).reshape(-1)
        states = _padded_state(state, len(padded))
        blocks = [slice(k, k + PREDICT_ROWS) for k in range(0, len(padded), PREDICT_ROWS)]
        results = [
            self.policy.predict(
                padded[b],
                None if states is None else tuple(s[:, b] for s in states),
                starts[b],
                deterministic,
            )
            for b in blocks
        ]
        actions = np.concatenate([action for action, _ in results])[: len(rows)]
        if states is not None:
            state = tuple(
                np.concatenate(parts, axis=1)[:, : len(rows)] for parts in zip(*(s for _, s in results))
            )
        return (actions if obs.ndim == 2 else actions[0]), state


def _padded_state(state: Any, rows: int) -> tuple[np.ndarray, ...] | None:
    """A recurrent state (vehicles on axis 1) padded with zeros to ``rows`` vehicles; None stays None."""
    if state is None:
        return None
    padded = []
    for part in state:
        part = np.asarray(part, dtype=np.float32)
        full = np.zeros((part.shape[0], rows, *part.shape[2:]), dtype=np.float32)
        full[:, : part.shape[1]] = part
        padded.append(full)
    return tuple(padded)


def is_factory_source(source: str) -> bool:
    """``module:factory`` rather than a file path."""
    return ":" in source and not source.endswith(".zip") and not Path(source).exists()


def shared_policy(source: str) -> BlockPredictor:
    """The SB3 policy of a file ``source``, loaded once per process."""
    if source not in _POLICIES:
        from perch_gym.policies import load_policy

        _POLICIES[source] = BlockPredictor(load_policy(source))
    return _POLICIES[source]


def policy_factory(source: str):
    """A function env -> policy for a task's ``source`` (factories build one policy per env).

    A loaded policy is shared by every env; a recurrent one gets a fresh memory
    per env (:class:`perch_gym.sb3.memory.VehicleMemory`), and a residual one its own
    base, as a scripted policy is built afresh.
    """
    if is_factory_source(source):
        return import_factory(source)
    loaded = shared_policy(source)
    if loaded.policy.residual is not None:  # its base (the pipeline) is built for each env
        return loaded.policy.for_env
    if is_recurrent(loaded):
        return lambda env: VehicleMemory(loaded)
    return lambda env: loaded


def one_thread() -> None:
    """One torch thread: parallel workers each own a core, and torch's own pool would oversubscribe it."""
    import torch

    if torch.get_num_threads() != 1:
        torch.set_num_threads(1)


def act(policy: Any, obs: np.ndarray, first: bool) -> tuple[np.ndarray, float]:
    """One deterministic ``predict`` (``episode_start`` on an episode's first step) and its wall time, s."""
    start = time.perf_counter()
    action, _ = policy.predict(obs, None, np.array([first]), True)
    return np.asarray(action, dtype=np.float32).reshape(4), time.perf_counter() - start


class Pilots:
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
                actions[i], walls[i] = act(self.each[i], obs[i], first)
                _add_planning(self.each[i], profile)
        profile["predict_s"] += time.perf_counter() - start
        return actions, walls

    def policy_of(self, vehicle: int) -> Any:
        """The policy that flies ``vehicle`` (its own, or the one shared by all)."""
        return self.each[vehicle] if self.shared is None else self.shared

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


__all__ = [
    "PREDICT_ROWS",
    "BlockPredictor",
    "Pilots",
    "act",
    "is_factory_source",
    "one_thread",
    "policy_factory",
    "shared_policy",
]
