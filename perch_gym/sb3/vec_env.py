"""Stable-Baselines3 over the batched env: :class:`PerchVecEnv` and :func:`make_perch_vec_env`.

SB3's ``VecEnv`` contract on top of :class:`perch_gym.envs.vector.PerchVectorEnv`:
``dones`` = terminated or truncated, a list of per-vehicle info dicts with
``terminal_observation`` and ``TimeLimit.truncated`` where an episode ended
(the vector env autoresets in the same step), ``seed`` applied at the next
``reset``, and ``get_attr``/``set_attr``/``env_method`` on the vehicles'
``PerchEnv`` objects, which is what SB3's callbacks and ``VecNormalize`` use.
Requires stable-baselines3 (the ``train`` extra).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from perch_gym.envs.vector import PerchVectorEnv


class PerchVecEnv(VecEnv):
    """An SB3 ``VecEnv`` stepping all vehicles of a :class:`PerchVectorEnv` in one compiled call.

    Args:
        vector_env: the batched env to drive.

    """

    def __init__(self, vector_env: PerchVectorEnv) -> None:
        self.vector_env = vector_env
        super().__init__(
            vector_env.num_envs, vector_env.single_observation_space, vector_env.single_action_space
        )
        self._actions: np.ndarray | None = None

    # ------------------------------------------------------------ stepping
    def reset(self) -> np.ndarray:
        """Reset every vehicle (with the seeds given to :meth:`seed`, if any)."""
        obs, _ = self.vector_env.reset(seed=list(self._seeds))
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions for :meth:`step_wait`."""
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        """Step all vehicles; ended episodes carry their terminal observation in their info."""
        obs, rewards, terminated, truncated, info = self.vector_env.step(self._actions)
        dones = terminated | truncated
        infos = _per_vehicle(info, self.num_envs)
        for i in np.flatnonzero(dones):
            final = {k: v[i] for k, v in info["final_info"].items() if not k.startswith("_")}
            final["terminal_observation"] = info["final_obs"][i]
            final["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            infos[i] = final
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        """Close the batched env."""
        self.vector_env.close()

    # ------------------------------------------------------------ attributes
    def _vehicles(self, indices: VecEnvIndices) -> list[gym.Env]:
        return [self.vector_env.envs[i] for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """``attr_name`` of each selected vehicle's PerchEnv."""
        return [getattr(env, attr_name) for env in self._vehicles(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set ``attr_name`` on each selected vehicle's PerchEnv (it acts from the next reset)."""
        for env in self._vehicles(indices):
            setattr(env, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **kwargs: Any
    ) -> list:
        """Call ``method_name`` on each selected vehicle's PerchEnv."""
        return [getattr(env, method_name)(*method_args, **kwargs) for env in self._vehicles(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """The vehicles are bare PerchEnvs: never wrapped."""
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        """No rendering in the batched env."""
        return [None for _ in range(self.num_envs)]


def _per_vehicle(info: dict[str, Any], num_envs: int) -> list[dict[str, Any]]:
    """Gymnasium's dict of arrays as SB3's list of per-vehicle dicts (step keys only)."""
    keys = [k for k in info if not k.startswith("_") and k not in ("final_obs", "final_info")]
    # One pass per key, not one NumPy index per key and vehicle (a tenth of a 64-vehicle step):
    # flat arrays become Python numbers, others a row view each.
    columns = [info[k].tolist() if np.ndim(info[k]) == 1 else list(info[k]) for k in keys]
    rows = zip(*columns) if columns else ([] for _ in range(num_envs))
    return [dict(zip(keys, row)) for row in rows]


def make_perch_vec_env(
    env_id: str, n_envs: int = 8, seed: int | None = None, num_threads: int | None = None, **kwargs: Any
) -> PerchVecEnv:
    """An SB3 ``VecEnv`` of ``n_envs`` vehicles of a registered perch_gym id.

    Not SB3's ``make_vec_env`` (which builds one process or one ``gym.Env``
    per vehicle): every vehicle steps in one compiled call.

    Args:
        env_id: a perch_gym id (its registered kwargs, e.g. the incline, apply).
        n_envs: number of vehicles.
        seed: seeds vehicle i with ``seed + i`` at the first reset.
        num_threads: threads for the compiled step (default 1, as :class:`PerchVectorEnv`).
        **kwargs: PerchEnv arguments (override the id's).

    """
    spec = gym.spec(env_id)
    if spec.vector_entry_point is None or not str(spec.vector_entry_point).endswith(":PerchVectorEnv"):
        raise ValueError(f"env_id must be a perch_gym id, got {env_id!r}")
    vector_env = PerchVectorEnv(num_envs=n_envs, num_threads=num_threads, **{**spec.kwargs, **kwargs})
    venv = PerchVecEnv(vector_env)
    if seed is not None:
        venv.seed(seed)
    return venv


__all__ = ["PerchVecEnv", "make_perch_vec_env"]
