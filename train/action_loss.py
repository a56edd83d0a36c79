"""The least-squares loss on an SB3 actor's mean action, shared by DAgger and the demonstration loss.

``perch-gym imitate`` (:mod:`.imitation`) fits the actor to the scripted
pipeline's labels with it; PPO fine-tuning keeps the actor near those labels
with it (:mod:`.demonstrations`). Both weigh the perched states alike.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from perch_gym.envs.observation import OBS_SLICES


def on_four_pads(observations: np.ndarray) -> np.ndarray:
    """Which states ``(n, 32)`` have all four guard pads on the plane."""
    return observations[:, OBS_SLICES["guard_contacts"]].sum(axis=1) == 4


def perched_weights(observations: np.ndarray, perched_weight: float) -> np.ndarray:
    """The fit's weight of each state: ``perched_weight`` with all four pads on the plane, else 1."""
    return np.where(on_four_pads(observations), perched_weight, 1.0).astype(np.float32)


def actor_parameters(policy: Any) -> list[Any]:
    """The parameters of an SB3 actor-critic policy's mean action (policy net and action head)."""
    return list(policy.mlp_extractor.policy_net.parameters()) + list(policy.action_net.parameters())


def weighted_action_error(policy: Any, x: Any, y: Any, w: Any) -> Any:
    """Weighted mean over states of the squared error (mean over components) of the mean action."""
    import torch

    mean = policy.get_distribution(x).distribution.mean
    squared = torch.mean((mean - y) ** 2, dim=1)
    return torch.sum(w * squared) / torch.sum(w).clamp_min(1e-12)
