"""A policy's memory, carried from step to step for one vehicle or many.

Policies with memory follow SB3's recurrent protocol (sb3-contrib's
``RecurrentPPO``): ``predict(obs, state, episode_start, deterministic)``
returns ``(actions, state)``, the state a tuple of arrays with the vehicles on
axis 1, and where ``episode_start`` is true the policy forgets that vehicle's
past before it acts. An LSTM's state is its hidden and cell states, each
``(layers, vehicles, hidden)``; a policy that reads the last few observations
(:class:`ObservationHistory`, a card's ``history``) keeps them as
``(1, vehicles, steps * 32)``. A feed-forward policy's state is None.

:class:`VehicleMemory` holds that state for a fixed set of vehicles, so that
whoever flies a policy (the benchmark's batches, whose finished vehicles stop
while the others fly on; one episode at a time; an evaluation) calls
``predict`` as for any policy and each vehicle keeps its own memory.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def _inner(policy: Any, name: str) -> Any:
    """``name`` of ``policy`` or of what it wraps (its ``model`` or ``policy`` attribute), else None."""
    for _ in range(8):  # wrappers of wrappers, never a cycle
        if policy is None:
            return None
        found = getattr(policy, name, None)
        if found is not None:
            return found
        inner = getattr(policy, "model", None)
        policy = getattr(policy, "policy", None) if inner is None else inner
    return None


def lstm_state_shape(policy: Any) -> tuple[int, ...] | None:
    """``(layers, 1, hidden)`` of an LSTM policy's state (an SB3 model or a wrapper of one), else None."""
    shape = _inner(policy, "lstm_hidden_state_shape")
    return None if shape is None else tuple(shape)


def lstm_zeros(model: Any, num_vehicles: int) -> tuple[np.ndarray, np.ndarray] | None:
    """An LSTM model's fresh state for ``num_vehicles`` vehicles (zeros), None for another model."""
    shape = lstm_state_shape(model)
    if shape is None:
        return None
    zeros = np.zeros((shape[0], num_vehicles, shape[2]), dtype=np.float32)
    return zeros, zeros.copy()


def initial_state(policy: Any, num_vehicles: int) -> tuple[np.ndarray, ...] | None:
    """A policy's fresh state for ``num_vehicles`` vehicles; None for a policy without memory.

    A loaded policy says (its ``initial_state``); a bare SB3 model has one if it is an LSTM's.
    """
    own = _inner(policy, "initial_state")
    return own(num_vehicles) if callable(own) else lstm_zeros(policy, num_vehicles)


def is_recurrent(policy: Any) -> bool:
    """True if ``policy``'s ``predict`` takes and returns a state it needs (see the module docstring)."""
    return initial_state(policy, 1) is not None


class ObservationHistory:
    """The last ``steps`` observations side by side, as SB3's ``VecFrameStack`` stacks them.

    Oldest first, the newest in the last ``obs_size`` entries; at an episode's
    start the earlier slots are zeros. A policy trained on a ``VecFrameStack``
    of ``steps`` flies the raw env through :meth:`stack`, its state the stack.
    """

    def __init__(self, steps: int, obs_size: int) -> None:
        if not (isinstance(steps, int) and 2 <= steps <= 1000):
            raise ValueError(f"history must be an integer in [2, 1000] observations, got {steps!r}")
        self.steps, self.obs_size = steps, obs_size

    def initial_state(self, num_vehicles: int) -> tuple[np.ndarray]:
        """Zeros for every slot of every vehicle: ``(1, vehicles, steps * obs_size)``."""
        return (np.zeros((1, num_vehicles, self.steps * self.obs_size), dtype=np.float32),)

    def stack(self, observation: np.ndarray, state: Any, episode_start: Any) -> tuple[np.ndarray, tuple]:
        """The stacked input for ``observation`` (one or a batch) and the state that holds it."""
        obs = np.asarray(observation, dtype=np.float32)
        rows = obs.reshape(-1, self.obs_size)
        previous = self.initial_state(len(rows))[0][0] if state is None else np.asarray(state[0][0])
        stacked = np.roll(previous, -self.obs_size, axis=1)
        if episode_start is not None:
            stacked[np.asarray(episode_start, dtype=bool).reshape(-1)] = 0.0
        stacked[:, -self.obs_size :] = rows
        return (stacked if obs.ndim == 2 else stacked[0]), (stacked[None],)

    def stack_episodes(self, observations: np.ndarray, lengths: list[int]) -> np.ndarray:
        """The stack :meth:`stack` builds in flight, for every state of recorded episodes at once.

        Args:
            observations: ``(sum(lengths), obs_size)``, the episodes one after another.
            lengths: each episode's number of states.

        """
        if sum(lengths) != len(observations):
            raise ValueError(f"episode lengths sum to {sum(lengths)}; there are {len(observations)} states")
        parts, start = [], 0
        for length in lengths:
            episode = np.asarray(observations[start : start + length], dtype=np.float32)
            padded = np.concatenate([np.zeros((self.steps - 1, self.obs_size), np.float32), episode])
            windows = np.lib.stride_tricks.sliding_window_view(padded, (self.steps, self.obs_size))
            parts.append(windows.reshape(length, self.steps * self.obs_size))
            start += length
        return np.concatenate(parts)  # float32: the episodes and the padding both are


class VehicleMemory:
    """``policy``'s state for each of ``num_vehicles`` vehicles, behind the usual ``predict``.

    Args:
        policy: a policy with memory (SB3's recurrent ``predict``: an LSTM, or a history).
        num_vehicles: how many vehicles it flies; ``predict``'s ``vehicles`` index them.

    """

    def __init__(self, policy: Any, num_vehicles: int = 1) -> None:
        if not (isinstance(num_vehicles, int) and num_vehicles >= 1):
            raise ValueError(f"num_vehicles must be an integer >= 1, got {num_vehicles!r}")
        state = initial_state(policy, num_vehicles)
        if state is None:
            raise ValueError(f"VehicleMemory needs a policy with memory, got {type(policy).__name__}")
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


__all__ = [
    "ObservationHistory",
    "VehicleMemory",
    "initial_state",
    "is_recurrent",
    "lstm_state_shape",
    "lstm_zeros",
]
