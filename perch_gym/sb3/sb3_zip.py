"""Load an SB3 model zip without unpickling anything in it.

An SB3 zip holds ``data`` (JSON) and PyTorch state dicts (``*.pth``). SB3 2.3
and later read the ``.pth`` files with ``torch.load(weights_only=True)``,
which builds tensors and nothing else. But every entry of ``data`` that JSON
cannot hold (the policy class, the spaces, the schedules, the buffers' class,
``train_freq``, the last observation) is stored as a base64 cloudpickle under
``":serialized:"``, and ``load`` unpickles each one that its ``custom_objects``
does not replace. :func:`load_model` replaces every one of them with an object
built here, from what perch_gym knows (its spaces), the algorithm the zip's
plain entries show, and the run's hyperparameters; an entry it cannot
replace is refused by name. ``allow_pickle=True`` gives SB3's own loading,
for a user's own files.
"""

from __future__ import annotations

import json
import re
import zipfile
from pathlib import Path
from typing import Any

from perch_gym.sb3.hyperparams import perch_spaces
from perch_gym.sb3.sbx_zip import SBX_ALGORITHMS, is_sbx_zip, load_sbx_model, sbx_algorithm, sbx_class

# TQC and RecurrentPPO: sb3-contrib's; sbx_*: SBX's, in JAX (perch_gym.sb3.sbx_zip; the train
# extra installs both).
SB3_ALGORITHMS = ("ppo", "sac", "td3", "tqc", "recurrentppo")
ALGORITHMS = SB3_ALGORITHMS + tuple(SBX_ALGORITHMS)
SERIALIZED = ":serialized:"
# Where each algorithm's MlpPolicy class lives, and a data entry only that algorithm saves.
_POLICY_MODULE = {
    "ppo": "stable_baselines3.common.policies",
    "sac": "stable_baselines3.sac.policies",
    "td3": "stable_baselines3.td3.policies",
    "tqc": "sb3_contrib.tqc.policies",
    "recurrentppo": "sb3_contrib.common.recurrent.policies",
}
_OWN_ENTRY = {
    "ppo": "clip_range",
    "sac": "target_entropy",
    "td3": "policy_delay",
    "tqc": "top_quantiles_to_drop_per_net",
    "recurrentppo": "clip_range",
}
# The policy alias each algorithm's zips are rebuilt with (an LSTM in front of RecurrentPPO's MLP).
_POLICY_ALIAS = {"recurrentppo": "MlpLstmPolicy"}
_CONTRIB = {"tqc": "TQC", "recurrentppo": "RecurrentPPO"}
# Entries whose saved value only matters inside a learn() call that resets them, or that SB3 rebuilds.
_RESET_ON_LEARN = (
    "_last_obs",
    "_last_episode_starts",
    "_last_original_obs",
    "ep_info_buffer",
    "ep_success_buffer",
    "rollout_buffer_class",
    "replay_buffer_class",
)
_SCHEDULES = ("lr_schedule", "clip_range", "clip_range_vf", "learning_rate")
_CONSTANT = re.compile(r"ConstantSchedule\(val=([-+0-9.eE]+)\)")
# Largest uncompressed entries read from a zip: the shipped ``data`` entries are ~25 KB and
# their largest weights file ~1.5 MB; the limits leave room for far bigger networks.
DATA_ENTRY_LIMIT = 64 * 2**20
ENTRY_LIMIT = 512 * 2**20


def read_data(path: Path | str) -> dict[str, Any]:
    """The zip's ``data`` entry as JSON, nothing deserialised; ValueError naming the file otherwise.

    Every entry's declared size is checked first (:func:`check_entry_sizes`), so that
    neither this read nor SB3's later read of the weights can exhaust memory.
    """
    try:
        with zipfile.ZipFile(path) as archive:
            check_entry_sizes(path, archive)
            data = json.loads(archive.read("data").decode())
    except (zipfile.BadZipFile, KeyError, OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path} is not an SB3 model zip ({type(error).__name__}: {error})") from None
    except RecursionError:  # JSON nested deeper than Python's parser recurses
        raise ValueError(f"{path} is not an SB3 model zip (its data entry is nested too deeply)") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path} is not an SB3 model zip (its data entry is not a JSON object)")
    return data


def check_entry_sizes(path: Path | str, archive: zipfile.ZipFile) -> None:
    """Refuse a zip with an entry larger, once uncompressed, than its limit.

    The declared size (``ZipInfo.file_size``) is what :mod:`zipfile` decompresses at most,
    so checking it before reading bounds the memory a crafted zip can take.

    Args:
        path: the zip's path, for the message.
        archive: the open zip.

    Raises:
        ValueError: naming the file, the entry, its size and the limit.

    """
    for info in archive.infolist():
        limit = DATA_ENTRY_LIMIT if info.filename == "data" else ENTRY_LIMIT
        if info.file_size > limit:
            raise ValueError(
                f"{path}: its entry {info.filename!r} is {info.file_size} bytes uncompressed, "
                f"more than the {limit // 2**20} MiB perch_gym reads"
            )


def check_weights(path: Path | str) -> None:
    """Every ``*.pth`` in the zip must load as plain tensors (``torch.load(weights_only=True)``).

    Raises:
        ValueError: naming the file and the entry; torch's own message, which
            suggests ``weights_only=False`` (running the pickle), is not passed on.

    """
    import io
    import warnings

    import torch

    with zipfile.ZipFile(path) as archive:
        check_entry_sizes(path, archive)  # before any entry is read into memory
        for name in (n for n in archive.namelist() if n.endswith(".pth")):
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # torch warns before it refuses
                    torch.load(io.BytesIO(archive.read(name)), weights_only=True, map_location="cpu")
            except Exception as error:  # torch raises UnpicklingError, RuntimeError and others
                raise ValueError(
                    f"{path}: its {name} is not a plain PyTorch state dict ({type(error).__name__}); "
                    "perch_gym reads weights only and runs no pickle"
                ) from None


def algorithm_class(algo: str) -> type:
    """The class of ``algo`` (one of :data:`ALGORITHMS`): SB3's, or sb3-contrib's for TQC and RecurrentPPO."""
    if algo not in ALGORITHMS:
        raise ValueError(f"algorithm must be one of {', '.join(ALGORITHMS)}; got {algo!r}")
    if algo in SBX_ALGORITHMS:
        return sbx_class(algo)
    if algo in _CONTRIB:
        try:
            import sb3_contrib
        except ImportError:
            raise ValueError(f"{_CONTRIB[algo]} needs sb3-contrib: pip install 'perch_gym[train]'") from None
        return getattr(sb3_contrib, _CONTRIB[algo])
    import stable_baselines3 as sb3

    return getattr(sb3, algo.upper())


def algorithm_in_zip(path: Path | str, data: dict[str, Any] | None = None) -> str:
    """One of :data:`ALGORITHMS`, from the zip's own entries (its policy class's module, its settings)."""
    data = read_data(path) if data is None else data
    if is_sbx_zip(data):
        return sbx_algorithm(path, data)
    policy_class = data.get("policy_class")
    module = policy_class.get("__module__") if isinstance(policy_class, dict) else None
    for algo in SB3_ALGORITHMS:
        if module == _POLICY_MODULE[algo] and _OWN_ENTRY[algo] in data:
            return algo
    raise ValueError(
        f"{path} holds no model perch_gym loads (its policy class comes from {module!r}); "
        f"perch_gym loads {', '.join(a.upper() for a in ALGORITHMS)}"
    )


def _check_space(path: Path | str, key: str, saved: dict[str, Any], space: Any) -> None:
    """The zip's readable copy of a space (shape, dtype) must be perch_gym's."""
    shape, dtype = saved.get("_shape"), saved.get("dtype")
    if shape is None or tuple(shape) != space.shape or str(dtype) != str(space.dtype):
        raise ValueError(
            f"{path}: its {key} is {dtype} of shape {shape}, perch_gym's is {space.dtype} of shape "
            f"{space.shape}; it is not a perch_gym policy"
        )


def _schedule_value(path: Path | str, key: str, saved: dict[str, Any], hyperparams: dict[str, Any]) -> float:
    """A constant schedule's value: the run's hyperparameter, else the zip's readable copy of it."""
    name = "learning_rate" if key in ("lr_schedule", "learning_rate") else key
    value = hyperparams.get(name)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    match = _CONSTANT.search(str(saved.get("value_schedule", "")))
    if match:
        return float(match.group(1))
    raise ValueError(
        f"{path}: its {key} is not a constant schedule, and a schedule is code perch_gym does not unpickle "
        "(load it with allow_pickle=True if you made the file yourself)"
    )


def safe_objects(
    path: Path | str,
    algo: str,
    data: dict[str, Any],
    hyperparams: dict[str, Any] | None = None,
    history: int = 1,
    observation_space: Any = None,
) -> dict[str, Any]:
    """A replacement for every pickled entry of ``data``, so that SB3's ``load`` unpickles none.

    Raises:
        ValueError: naming the file and the entry that cannot be replaced.

    """
    from stable_baselines3.common.utils import FloatSchedule

    hyperparams = hyperparams or {}
    own_space, action_space = perch_spaces(history)
    observation_space = own_space if observation_space is None else observation_space
    objects: dict[str, Any] = {}
    for key, saved in data.items():
        if not (isinstance(saved, dict) and SERIALIZED in saved):
            continue
        if key == "policy_class":
            objects[key] = algorithm_class(algo).policy_aliases[_POLICY_ALIAS.get(algo, "MlpPolicy")]
        elif key in ("observation_space", "action_space"):
            space = observation_space if key == "observation_space" else action_space
            _check_space(path, key, saved, space)
            objects[key] = space
        elif key in _SCHEDULES:
            value = _schedule_value(path, key, saved, hyperparams)
            objects[key] = value if key in ("learning_rate", "clip_range_vf") else FloatSchedule(value)
        elif key in _RESET_ON_LEARN:
            objects[key] = None
        elif key in ("train_freq", "action_noise", "policy_kwargs"):
            objects[key] = _from_hyperparams(path, algo, hyperparams, key)
        elif key == "target_entropy":  # TQC keeps its "auto" target as a numpy float
            objects[key] = _target_entropy(path, hyperparams, action_space.shape[0])
        else:
            raise ValueError(
                f"{path}: its entry {key!r} is a pickle, which perch_gym does not run "
                "(load it with allow_pickle=True if you made the file yourself)"
            )
    return objects


def _target_entropy(path: Path | str, hyperparams: dict[str, Any], n_actions: int) -> float:
    """The entropy target as SAC/TQC set it: ``-n_actions`` for "auto", else the number given."""
    value = hyperparams.get("target_entropy", "auto")
    if value == "auto":
        return float(-n_actions)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    raise ValueError(
        f"{path}: its target_entropy is a pickle and the hyperparameters give {value!r}, not a number"
    )


def _from_hyperparams(path: Path | str, algo: str, hyperparams: dict[str, Any], key: str) -> Any:
    """``train_freq``, ``action_noise`` or ``policy_kwargs`` as the training CLI builds them."""
    from perch_gym.sb3.hyperparams import algorithm_kwargs

    if key == "train_freq":
        value = hyperparams.get("train_freq", 1)  # SB3's default for SAC and TD3
        return tuple(value) if isinstance(value, list) else value
    kwargs = algorithm_kwargs(algo, hyperparams, perch_spaces()[1].shape[0])
    if key == "action_noise":
        return kwargs.get("action_noise")  # None: the run had none
    if key not in kwargs:
        raise ValueError(
            f"{path}: its policy_kwargs are a pickle and no hyperparameters say what they were "
            "(load it with allow_pickle=True if you made the file yourself)"
        )
    return kwargs[key]


def load_model(
    path: Path | str,
    algorithm: str | None = None,
    env: Any = None,
    device: str = "cpu",
    hyperparams: dict[str, Any] | None = None,
    allow_pickle: bool = False,
    history: int = 1,
    observation_space: Any = None,
) -> Any:
    """The SB3 model in ``path``, its class read from the zip, nothing in it unpickled.

    Args:
        path: an SB3 ``.zip``, or perch_gym's zip of an SBX model (:mod:`perch_gym.sb3.sbx_zip`).
        algorithm: the algorithm the caller expects (one of :data:`ALGORITHMS`); the zip must hold it.
        env: SB3's ``env`` argument (to train on).
        device: torch device.
        hyperparams: the run's hyperparameters (rl-zoo3 format): the schedules' constants,
            ``train_freq`` and action noise that the zip keeps as pickles.
        allow_pickle: let SB3 unpickle the zip's entries (only for files the user made).
        history: observations the model reads side by side (its card's ``history``).
        observation_space: what the model reads, where it is not perch_gym's observation (a
            residual policy's correction network: :func:`perch_gym.sb3.residual.residual_observation_space`).

    Raises:
        ValueError: naming the file: not an SB3 zip, none of :data:`ALGORITHMS`, another algorithm than
            ``algorithm``, an entry that would need unpickling, or weights that do not fit.

    """
    data = read_data(path)
    algo = algorithm_in_zip(path, data)
    if algorithm is not None and algorithm.lower() != algo:
        raise ValueError(f"{path} holds a {algo.upper()} model, not {algorithm.upper()}")
    if is_sbx_zip(data):
        return load_sbx_model(path, algo, env=env, hyperparams=hyperparams)
    space = observation_space
    objects = None if allow_pickle else safe_objects(path, algo, data, hyperparams, history, space)
    try:
        return algorithm_class(algo).load(path, env=env, device=device, custom_objects=objects)
    except Exception as error:  # SB3 and torch raise many kinds for a file they cannot use
        raise ValueError(
            f"{path}: not a loadable {algo.upper()} model ({type(error).__name__}: {error})"
        ) from None


__all__ = [
    "ALGORITHMS",
    "SB3_ALGORITHMS",
    "algorithm_class",
    "algorithm_in_zip",
    "check_entry_sizes",
    "check_weights",
    "load_model",
    "perch_spaces",
    "read_data",
    "safe_objects",
]
