"""The seam to Stable-Baselines3, used by the benchmark and ``train/`` alike (never the reverse).

- :mod:`.vec_env`: SB3's ``VecEnv`` over the batched env (:func:`make_perch_vec_env`);
- :mod:`.sb3_zip`, :mod:`.sbx_zip`: SB3 and SBX model zips read and written without unpickling;
- :mod:`.normalisation`: observation statistics in a plain ``.npz``;
- :mod:`.hyperparams`: rl-zoo3 hyperparameter files and the envs' spaces;
- :mod:`.memory`: recurrent and history state per vehicle;
- :mod:`.residual`: a correction flown on top of the scripted pipeline.

Nothing here imports SB3 until it is used, so loading the scripted pipeline
needs none of the training extras. ``from perch_gym.sb3 import
make_perch_vec_env`` reaches :mod:`.vec_env` on first use.
"""

from __future__ import annotations

import importlib
from typing import Any

_VEC_ENV_NAMES = ("PerchVecEnv", "make_perch_vec_env")


def __getattr__(name: str) -> Any:
    if name in _VEC_ENV_NAMES:  # SB3 is imported only when its VecEnv is asked for
        return getattr(importlib.import_module("perch_gym.sb3.vec_env"), name)
    raise AttributeError(f"module 'perch_gym.sb3' has no attribute {name!r}")


__all__ = list(_VEC_ENV_NAMES)
