"""Training a residual policy: the batched env seen through a base policy per vehicle.

:class:`ResidualVecEnv` wraps perch_gym's SB3 ``VecEnv``
(:func:`perch_gym.sb3.vec_env.make_perch_vec_env`). Each vehicle gets its own base
policy, built for its env (the pipeline plans for that vehicle and board);
the learner sees :func:`perch_gym.sb3.residual.residual_input` (the observation
and the base's action for it) and its action is the correction, so the
vehicles fly :func:`perch_gym.sb3.residual.residual_action`. The base runs in
Python, one vehicle after another, beside the compiled step.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

from perch_gym.policies import import_factory
from perch_gym.sb3.residual import PIPELINE, residual_action, residual_input, residual_observation_space


class ResidualVecEnv(VecEnvWrapper):
    """perch_gym's SB3 ``VecEnv`` with a base policy per vehicle; the learner's action is the correction.

    Args:
        venv: :func:`perch_gym.sb3.vec_env.make_perch_vec_env`'s env (its vehicles: ``venv.vector_env.envs``).
        base: ``module:factory`` of the base policy, built once per vehicle from its env.
        scale: the largest change of each action component, in (0, 1].

    """

    def __init__(self, venv: Any, base: str, scale: float) -> None:
        super().__init__(venv, observation_space=residual_observation_space())
        make = import_factory(base)
        self.bases = [make(env) for env in venv.vector_env.envs]
        self.scale = float(scale)
        self._base_actions = np.zeros((venv.num_envs, 4), dtype=np.float32)

    def reset(self) -> np.ndarray:
        """Reset every vehicle; each base starts its episode on the first observation."""
        return self._with_base(self.venv.reset(), np.ones(self.num_envs, dtype=bool))

    def step_async(self, actions: np.ndarray) -> None:
        """Fly each vehicle's base action plus the scaled correction."""
        self.venv.step_async(residual_action(self._base_actions, actions, self.scale))

    def step_wait(self) -> tuple:
        """The step; an ended vehicle's terminal observation carries its last base action."""
        obs, rewards, dones, infos = self.venv.step_wait()
        for i in np.flatnonzero(dones):
            infos[i]["terminal_observation"] = residual_input(
                infos[i]["terminal_observation"], self._base_actions[i]
            )
        return self._with_base(obs, dones), rewards, dones, infos

    def _with_base(self, obs: np.ndarray, starts: np.ndarray) -> np.ndarray:
        """Each base's action for its vehicle's observation (a new episode where ``starts``), beside it."""
        for i, base in enumerate(self.bases):
            action, _ = base.predict(obs[i], None, np.array([starts[i]]), True)
            self._base_actions[i] = np.asarray(action, dtype=np.float32).reshape(4)
        return residual_input(obs, self._base_actions)


def start_at_zero(model: Any) -> None:
    """Make a new model's mean correction zero: its first policy flies the base exactly (noise aside)."""
    import torch

    with torch.no_grad():
        model.policy.action_net.weight.zero_()
        model.policy.action_net.bias.zero_()


__all__ = ["PIPELINE", "ResidualVecEnv", "start_at_zero"]
