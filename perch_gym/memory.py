"""A recurrent policy's memory, carried from step to step for one vehicle or many.

Recurrent policies follow SB3's recurrent protocol (sb3-contrib's
``RecurrentPPO``): ``predict(obs, state, episode_start, deterministic)``
returns ``(actions, state)``, the state a tuple of arrays with the vehicles on
axis 1 (an LSTM's hidden and cell states, each ``(layers, vehicles,
hidden)``), and where ``episode_start`` is true the policy forgets that
vehicle's past before it acts. A feed-forward policy's state is None.

:class:`VehicleMemory` holds that state for a fixed set of vehicles, so that
whoever flies a policy (the benchmark's batches, whose finished vehicles stop
while the others fly on; one episode at a time; an evaluation) calls
``predict`` as for any policy and each vehicle keeps its own memory.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def lstm_state_shape(policy: Any) -> tuple[int, ...] | None:
    """``(layers, 1, hidden)`` of a recurrent policy's state, else None.

    ``policy``: an SB3 model, perch_gym's loaded policy, or a wrapper of either
    (anything whose ``model`` or ``policy`` attribute leads to one).
    """
    seen = 0
    while policy is not None and seen < 8:  # wrappers of wrappers, never a cycle
        shape = getattr(policy, "lstm_hidden_state_shape", None)
        if shape is not None:
            return tuple(shape)
        inner = getattr(policy, "model", None)
        policy = getattr(policy, "policy", None) if inner is None else inner
        seen += 1
    return None


def is_recurrent(policy: Any) -> bool:
    """True if ``policy``'s ``predict`` takes and returns a state it needs (see the module docstring)."""
    return lstm_state_shape(policy) is not None


def initial_state(policy: Any, num_vehicles: int) -> tuple[np.ndarray, np.ndarray] | None:
    """A recurrent policy's fresh state for ``num_vehicles`` vehicles (zeros), None for a feed-forward one."""
    shape = lstm_state_shape(policy)
    if shape is None:
        return None
    zeros = np.zeros((shape[0], num_vehicles, shape[2]), dtype=np.float32)
    return zeros, zeros.copy()


class VehicleMemory:
    """``policy``'s state for each of ``num_vehicles`` vehicles, behind the usual ``predict``.

    Args:
        policy: a recurrent policy (SB3's recurrent ``predict``).
        num_vehicles: how many vehicles it flies; ``predict``'s ``vehicles`` index them.

    """

    def __init__(self, policy: Any, num_vehicles: int = 1) -> None:
        if not (isinstance(num_vehicles, int) and num_vehicles >= 1):
            raise ValueError(f"num_vehicles must be an integer >= 1, got {num_vehicles!r}")
        state = initial_state(policy, num_vehicles)
        if state is None:
            raise ValueError(f"VehicleMemory needs a recurrent policy, got {type(policy).__name__}")
        self.policy, self.num_vehicles, self.state = policy, num_vehicles, state

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
        vehicles: np.ndarray | None = None,
    ) -> tuple[np.ndarray, None]:
        """Actions for ``vehicles`` (default: all, or the one), each from its own memory.

        Args:
            observation: ``(obs,)`` for one vehicle or ``(len(vehicles), obs)``.
            state: ignored: the memory is this object's (the argument keeps SB3's signature).
            episode_start: per row, true where a vehicle's episode begins (its memory is cleared).
            deterministic: the policy's mean action.
            vehicles: the vehicle index of each row.

        """
        obs = np.asarray(observation)
        rows = obs.reshape(-1, obs.shape[-1])
        vehicles = np.arange(len(rows)) if vehicles is None else np.asarray(vehicles, dtype=int)
        if len(vehicles) != len(rows) or (
            len(vehicles) and not 0 <= vehicles.min() <= vehicles.max() < self.num_vehicles
        ):
            raise ValueError(
                f"vehicles must give one index in [0, {self.num_vehicles - 1}] per observation row, "
                f"got {vehicles.tolist()} for {len(rows)} rows"
            )
        mine = tuple(part[:, vehicles] for part in self.state)
        actions, new = self.policy.predict(rows, mine, episode_start, deterministic)
        for part, updated in zip(self.state, new):
            part[:, vehicles] = updated
        actions = np.asarray(actions)
        return (actions if obs.ndim == 2 else actions[0]), None


__all__ = ["VehicleMemory", "initial_state", "is_recurrent", "lstm_state_shape"]
