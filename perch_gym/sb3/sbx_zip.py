"""SBX (Stable-Baselines in JAX) models saved and loaded without pickling anything.

SBX's own ``save`` keeps the whole policy object, networks and optimiser
states with it, as a cloudpickle inside the zip's ``data``: loading it runs
code from the file. perch_gym writes its SBX models in a zip of its own
instead: ``data`` is JSON (the format, the algorithm, the step counters) and
``states.msgpack`` holds every train state (actor, critics with their target
and batch-norm statistics, the entropy coefficient, the random keys) as
flax's msgpack, which decodes to arrays and dicts only. Loading builds the
model from the run's hyperparameters, then copies the saved states into it;
a state whose structure differs from the rebuilt one is refused by name.
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

FORMAT = "perch_gym-sbx-1"
STATES = "states.msgpack"
# perch_gym's name of each SBX learner, and SBX's class name.
SBX_ALGORITHMS = {"sbx_sac": "SAC", "sbx_tqc": "TQC", "sbx_crossq": "CrossQ"}
# Step counters of the algorithm object that a resumed run goes on from.
_COUNTERS = ("num_timesteps", "_n_updates", "_episode_num")


def sbx_class(algo: str) -> type:
    """SBX's class for ``algo`` (a key of :data:`SBX_ALGORITHMS`); ValueError if SBX is missing."""
    if algo not in SBX_ALGORITHMS:
        raise ValueError(f"algorithm must be one of {', '.join(SBX_ALGORITHMS)}; got {algo!r}")
    try:
        import sbx
    except ImportError:
        raise ValueError(f"{algo} needs SBX and JAX: pip install 'perch_gym[train]'") from None
    return getattr(sbx, SBX_ALGORITHMS[algo])


def _policy_state_names(model: Any) -> list[str]:
    """The policy's train states: ``actor_state`` and the critics' (``qf_state``; TQC's ``qf1_state``...)."""
    from flax.training.train_state import TrainState

    policy = vars(model.policy)
    return sorted(k for k, v in policy.items() if k.endswith("_state") and isinstance(v, TrainState))


def _train_states(model: Any) -> dict[str, Any]:
    """Every train state the model learns with, by name (the policy's, and the entropy coefficient's)."""
    states = {name.removesuffix("_state"): getattr(model.policy, name) for name in _policy_state_names(model)}
    if getattr(model, "ent_coef_state", None) is not None:
        states["ent_coef"] = model.ent_coef_state
    return states


def _keys(model: Any) -> dict[str, np.ndarray]:
    return {"key": np.asarray(model.key), "policy_key": np.asarray(model.policy.key),
            "noise_key": np.asarray(model.policy.noise_key)}  # fmt: skip


def sbx_model_bytes(model: Any, algo: str) -> bytes:
    """The model as perch_gym's SBX zip, in memory (the caller writes it atomically)."""
    from flax import serialization

    states = {name: serialization.to_state_dict(state) for name, state in _train_states(model).items()}
    states["keys"] = _keys(model)
    data = {"format": FORMAT, "algorithm": algo, "hyperparameters": model.perch_hyperparams,
            **{k: int(getattr(model, k)) for k in _COUNTERS}}  # fmt: skip
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("data", json.dumps(data, indent=1))
        archive.writestr(STATES, serialization.msgpack_serialize(states))
    return buffer.getvalue()


def is_sbx_zip(data: dict[str, Any]) -> bool:
    """Whether a zip's ``data`` entry is that of perch_gym's SBX zip."""
    return data.get("format") == FORMAT


def sbx_algorithm(path: Path | str, data: dict[str, Any]) -> str:
    """The algorithm an SBX zip's ``data`` names (ValueError naming the file if it is not one)."""
    algo = data.get("algorithm")
    if algo not in SBX_ALGORITHMS:
        raise ValueError(f"{path}: its algorithm {algo!r} is not one of {', '.join(SBX_ALGORITHMS)}")
    return algo


def _spaces_only() -> Any:
    """A stand-in env with perch_gym's spaces, to build a model that is only to act."""
    import gymnasium as gym

    from perch_gym.sb3.hyperparams import perch_spaces

    class SpacesOnly(gym.Env):
        observation_space, action_space = perch_spaces()

    return SpacesOnly()


def build_sbx_model(algo: str, hyperparams: dict[str, Any], env: Any = None, seed: int | None = None) -> Any:
    """A new SBX model of ``algo`` with the run's hyperparameters (rl-zoo3 format) on ``env``."""
    from perch_gym.sb3.hyperparams import algorithm_kwargs

    env = env if env is not None else _spaces_only()
    kwargs = algorithm_kwargs(algo, hyperparams, env.action_space.shape[0])
    model = sbx_class(algo)(hyperparams.get("policy", "MlpPolicy"), env, seed=seed, **kwargs)
    model.perch_hyperparams = dict(hyperparams)  # saved in the zip, which rebuilds the model from them
    model.perch_algorithm = algo  # tells model_bytes to write this zip, not SBX's pickling one
    return model


def load_sbx_model(
    path: Path | str, algo: str, env: Any = None, hyperparams: dict[str, Any] | None = None
) -> Any:
    """The SBX model in perch_gym's zip ``path``, rebuilt from its hyperparameters and saved states.

    ``hyperparams`` replace the ones the zip keeps (a resumed run's, which may move its schedule).

    Raises:
        ValueError: naming the file: a state missing or of another shape than the hyperparameters build.

    """
    from flax import serialization

    with zipfile.ZipFile(path) as archive:
        data = json.loads(archive.read("data").decode())
        try:
            saved = serialization.msgpack_restore(archive.read(STATES))
        except (KeyError, ValueError, TypeError) as error:
            raise ValueError(f"{path}: no readable {STATES} ({type(error).__name__}: {error})") from None
    hyperparams = hyperparams or data.get("hyperparameters")
    if not isinstance(hyperparams, dict):
        raise ValueError(f"{path}: its data entry holds no hyperparameters to rebuild the model from")
    model = build_sbx_model(algo, hyperparams, env)
    try:
        _restore(model, saved)
    except (KeyError, ValueError, TypeError) as error:
        raise ValueError(
            f"{path}: its saved states do not fit a {algo} model built from its hyperparameters "
            f"({type(error).__name__}: {error})"
        ) from None
    for key in _COUNTERS:
        setattr(model, key, int(data.get(key, 0)))
    return model


def _restore(model: Any, saved: dict[str, Any]) -> None:
    """Copy the saved train states and keys into ``model``, checking every array's shape."""
    import jax.numpy as jnp
    from flax import serialization

    for name, state in _train_states(model).items():
        target = serialization.to_state_dict(state)
        _check_shapes(name, target, saved[name])
        restored = serialization.from_state_dict(state, saved[name])
        if name == "ent_coef":
            model.ent_coef_state = restored
        else:
            setattr(model.policy, f"{name}_state", restored)
    keys = saved["keys"]
    model.key = jnp.asarray(keys["key"])
    model.policy.key, model.policy.noise_key = jnp.asarray(keys["policy_key"]), jnp.asarray(keys["noise_key"])


def _check_shapes(where: str, target: Any, saved: Any) -> None:
    """Raise ValueError where ``saved`` has another structure or array shape than ``target``."""
    if isinstance(target, dict):
        if not isinstance(saved, dict) or set(saved) != set(target):
            raise ValueError(f"{where}: expected the entries {sorted(target)}")
        for key in target:
            _check_shapes(f"{where}/{key}", target[key], saved[key])
    elif hasattr(target, "shape"):
        if np.shape(saved) != tuple(target.shape):
            raise ValueError(f"{where}: shape {np.shape(saved)}, expected {tuple(target.shape)}")


__all__ = [
    "FORMAT",
    "SBX_ALGORITHMS",
    "build_sbx_model",
    "is_sbx_zip",
    "load_sbx_model",
    "sbx_algorithm",
    "sbx_class",
    "sbx_model_bytes",
]
