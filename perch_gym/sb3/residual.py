"""Residual policies: a base policy's action plus a bounded learned correction.

Residual reinforcement learning (Silver et al., 2018; Johannink et al.,
ICRA 2019) keeps what a controller does well and learns only where it
could do better. Here the base is the paper's pipeline (or any policy with
SB3's ``predict`` built per env) and the learned part, an SB3 network,
reads the observation and the base's action for it side by side
(:func:`residual_input`, 36 values) and answers a correction in
[-1, 1]^4. The vehicle flies ``clip(base + scale * correction, -1, 1)``
(:func:`residual_action`): at most ``scale`` away from the base in each
action component. A correction network that outputs zero flies the base
exactly.

A residual policy's card says so: ``"residual": {"base": "module:factory",
"scale": s}``; :func:`perch_gym.policies.load_policy` reads it, and
:meth:`~perch_gym.policies.LoadedPolicy.for_env` builds the base for one
env (the pipeline plans for that vehicle and board).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from perch_gym.envs.observation import OBS_LIMITS, OBS_SIZE

# The paper's pipeline as a ``module:factory``: the base a residual policy corrects, and the
# benchmark's scripted policy.
PIPELINE = "perch_gym.baselines.scripted:ScriptedPerchPolicy"
ACTION_SIZE = 4
RESIDUAL_INPUT_SIZE = OBS_SIZE + ACTION_SIZE


def residual_input(observation: np.ndarray, base_action: np.ndarray) -> np.ndarray:
    """The correction network's input: the observation and the base's action, side by side (float32)."""
    obs = np.asarray(observation, dtype=np.float32)
    base = np.clip(np.asarray(base_action, dtype=np.float32).reshape(obs.shape[:-1] + (ACTION_SIZE,)), -1, 1)
    return np.concatenate([obs, base], axis=-1)


def residual_action(base_action: np.ndarray, correction: np.ndarray, scale: float) -> np.ndarray:
    """What the vehicle flies: the base's action plus ``scale`` times the correction, within [-1, 1]."""
    correction = np.clip(np.asarray(correction, dtype=np.float32), -1.0, 1.0)
    return np.clip(np.asarray(base_action, dtype=np.float32) + np.float32(scale) * correction, -1.0, 1.0)


def residual_observation_space() -> Any:
    """The correction network's observation space: the env's observation, then an action in [-1, 1]^4."""
    import gymnasium as gym

    high = np.concatenate([OBS_LIMITS, np.ones(ACTION_SIZE, dtype=np.float32)]).astype(np.float32)
    return gym.spaces.Box(-high, high, dtype=np.float32)


def check_residual(spec: Any, where: str) -> dict[str, Any]:
    """A card's ``residual`` entry, checked: ``{"base": "module:factory", "scale": s in (0, 1]}``.

    Raises:
        ValueError: naming ``where`` (the card) and what is wrong.

    """
    if not isinstance(spec, dict) or set(spec) != {"base", "scale"}:
        shape = "{'base': 'module:factory', 'scale': s}"
        raise ValueError(f"{where}: its residual must be {shape}, got {spec!r}")
    base, scale = spec["base"], spec["scale"]
    if not (isinstance(base, str) and ":" in base and all(base.partition(":")[::2])):
        raise ValueError(f"{where}: its residual base must be 'module:factory', got {base!r}")
    if not (isinstance(scale, (int, float)) and not isinstance(scale, bool) and 0.0 < scale <= 1.0):
        raise ValueError(f"{where}: its residual scale must be in (0, 1], got {scale!r}")
    return {"base": base, "scale": float(scale)}


class ResidualPolicy:
    """One env's residual policy: its own base (built for the env) and the shared correction network.

    Args:
        base: the base policy for this env (SB3's ``predict``; the pipeline keeps its own phase).
        correction: the correction network (SB3's ``predict`` on :func:`residual_input`).
        scale: the largest change of each action component, in (0, 1].

    """

    def __init__(self, base: Any, correction: Any, scale: float) -> None:
        self.base, self.correction, self.scale = base, correction, float(scale)

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """The base's action for ``observation`` (one vehicle), corrected."""
        base_action, _ = self.base.predict(observation, None, episode_start, True)
        inputs = residual_input(observation, base_action)
        correction, state = self.correction.predict(inputs, state, episode_start, deterministic)
        return residual_action(base_action, correction, self.scale).reshape(np.shape(base_action)), state


__all__ = [
    "RESIDUAL_INPUT_SIZE",
    "ResidualPolicy",
    "PIPELINE",
    "check_residual",
    "residual_action",
    "residual_input",
    "residual_observation_space",
]
