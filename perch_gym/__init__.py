"""perch_gym: a MuJoCo quadrotor perching on planes of any incline by the ceiling effect.

Importing the package registers the Gymnasium ids::

    import gymnasium as gym
    import perch_gym  # noqa: F401
    env = gym.make("perch_gym/PerchWall-v0", action_type="attitude")
"""

from __future__ import annotations

import gymnasium

from perch_gym.envs.task import TaskConfig

__version__ = "0.1.0"

_ENTRY = "perch_gym.envs.perch:make_perch_env"
_VECTOR_ENTRY = "perch_gym.envs.vector:PerchVectorEnv"

ENV_IDS = {
    "perch_gym/PerchCeiling-v0": {"incline_deg": 0.0},
    "perch_gym/PerchWall-v0": {"incline_deg": 90.0},
    "perch_gym/PerchGround-v0": {"incline_deg": 180.0},
    "perch_gym/Perch-v0": {},
}

for _env_id, _kwargs in ENV_IDS.items():
    if _env_id not in gymnasium.registry:
        # No max_episode_steps: the env truncates itself after max_episode_seconds,
        # so that one kwarg alone sets the time limit.
        gymnasium.register(id=_env_id, entry_point=_ENTRY, vector_entry_point=_VECTOR_ENTRY, kwargs=_kwargs)


def __getattr__(name: str):
    """``perch_gym.PerchEnv`` and ``perch_gym.PerchVectorEnv``, imported on first use."""
    if name == "PerchEnv":
        from perch_gym.envs.perch import PerchEnv

        return PerchEnv
    if name == "PerchVectorEnv":
        from perch_gym.envs.vector import PerchVectorEnv

        return PerchVectorEnv
    raise AttributeError(f"module 'perch_gym' has no attribute {name!r}")


__all__ = ["ENV_IDS", "PerchEnv", "PerchVectorEnv", "TaskConfig", "__version__"]
