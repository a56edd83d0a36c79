"""A policy's observation statistics in a file that runs no code when read: ``<stem>.vecnormalize.npz``.

SB3's ``VecNormalize.save`` pickles the whole wrapper, and reading a pickle
runs whatever the file says. The statistics are a handful of numbers and two
arrays, so perch_gym keeps them in a NumPy ``.npz`` read with
``allow_pickle=False``: the observations' running mean, variance and count,
the same for the discounted return, and the wrapper's settings (clip values,
epsilon, gamma, which parts it normalises, whether it still learns).
:func:`convert_pickle` turns a ``.vecnormalize.pkl`` the user made into the
``.npz`` (it unpickles: only for the user's own files) and checks that every
number came through unchanged.
"""

from __future__ import annotations

import io
import math
import pickle
import zipfile
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from perch_gym.util.atomic_files import write_bytes_atomic
from perch_gym.util.validation import check_number

SUFFIX = ".vecnormalize.npz"
LEGACY_SUFFIX = ".vecnormalize.pkl"


def stats_path(model_zip: Path | str) -> Path:
    """Where the statistics of ``<stem>.zip`` live: ``<stem>.vecnormalize.npz``."""
    return Path(model_zip).with_suffix(SUFFIX)


def legacy_path(model_zip: Path | str) -> Path:
    """Where SB3's pickled statistics of ``<stem>.zip`` would be: ``<stem>.vecnormalize.pkl``."""
    return Path(model_zip).with_suffix(LEGACY_SUFFIX)


@dataclass(frozen=True)
class Normalisation:
    """Everything ``VecNormalize`` keeps across a save (its running statistics and settings)."""

    obs_mean: np.ndarray
    obs_var: np.ndarray
    obs_count: float
    ret_mean: np.ndarray
    ret_var: np.ndarray
    ret_count: float
    clip_obs: float
    clip_reward: float
    epsilon: float
    gamma: float
    norm_obs: bool
    norm_reward: bool
    training: bool

    @classmethod
    def of(cls, venv: Any) -> Normalisation:
        """The statistics of an SB3 ``VecNormalize`` (Box observations only)."""
        if getattr(venv, "norm_obs_keys", None) is not None:
            raise ValueError("only VecNormalize over Box observations is supported (norm_obs_keys is set)")
        obs, ret = venv.obs_rms, venv.ret_rms
        return cls(
            np.array(obs.mean), np.array(obs.var), float(obs.count),
            np.array(ret.mean), np.array(ret.var), float(ret.count),
            float(venv.clip_obs), float(venv.clip_reward), float(venv.epsilon), float(venv.gamma),
            bool(venv.norm_obs), bool(venv.norm_reward), bool(venv.training),
        )  # fmt: skip

    def to_bytes(self) -> bytes:
        """The content of the ``.npz`` file."""
        buffer = io.BytesIO()
        np.savez(buffer, **{f.name: np.asarray(getattr(self, f.name)) for f in fields(self)})
        return buffer.getvalue()

    def save(self, path: Path | str) -> Path:
        """Write the ``.npz`` atomically."""
        return write_bytes_atomic(path, self.to_bytes())

    @classmethod
    def load(cls, path: Path | str) -> Normalisation:
        """Read a ``.npz`` written by :meth:`save`.

        Raises:
            ValueError: naming the file: not a NumPy ``.npz`` (a ``.npy``, a truncated zip), a
                field missing or of the wrong shape, or a value that cannot normalise.

        """
        try:
            data = np.load(path, allow_pickle=False)
            if not isinstance(data, np.lib.npyio.NpzFile):  # a .npy renamed
                raise ValueError("a single NumPy array, not an .npz archive")
            with data:
                values = {f.name: data[f.name] for f in fields(cls)}
        except (OSError, ValueError, KeyError, EOFError, TypeError, zipfile.BadZipFile) as error:
            raise ValueError(f"{path} is not a perch_gym normalisation file ({error})") from None
        stats = cls(**{name: _field_value(path, name, value) for name, value in values.items()})
        stats._check(path)
        return stats

    def _check(self, path: Path | str) -> None:
        """Raise ValueError naming ``path`` unless these statistics can normalise observations."""
        arrays = (self.obs_mean, self.obs_var, self.ret_mean, self.ret_var)
        if self.obs_mean.ndim != 1 or self.obs_var.shape != self.obs_mean.shape:
            raise ValueError(f"{path}: obs_mean and obs_var must be vectors of one length")
        if not all(np.issubdtype(a.dtype, np.floating) and np.all(np.isfinite(a)) for a in arrays):
            raise ValueError(f"{path}: the means and variances must be finite floats")
        if np.any(self.obs_var < 0) or np.any(self.ret_var < 0):
            raise ValueError(f"{path}: variances must be >= 0")
        # (lo, hi) of each scalar; check_number also refuses NaN, which compares False with any bound
        for name, lo, hi in _SCALAR_RANGES:
            try:
                check_number(name, getattr(self, name), lo, hi)
            except ValueError as error:
                raise ValueError(f"{path}: {error}") from None
        if self.epsilon == 0:
            raise ValueError(f"{path}: epsilon must be > 0, got 0.0")
        for name in ("clip_obs", "clip_reward"):  # inf (no clipping) is allowed; NaN fails "> 0"
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and value > 0):
                raise ValueError(f"{path}: {name} must be > 0 (inf: no clipping), got {value!r}")

    def check_size(self, path: Path | str, size: int) -> Normalisation:
        """Return self if it is of ``size`` observations; else raise ValueError naming ``path``."""
        if self.obs_mean.shape != (size,):
            raise ValueError(
                f"{path}: the statistics are of {self.obs_mean.shape[0]} observations, "
                f"perch_gym's observation has {size}"
            )
        return self

    def wrap(self, venv: Any) -> Any:
        """An SB3 ``VecNormalize`` over ``venv`` holding these statistics (as ``VecNormalize.load`` would)."""
        from stable_baselines3.common.vec_env import VecNormalize

        wrapped = VecNormalize(
            venv,
            training=self.training,
            norm_obs=self.norm_obs,
            norm_reward=self.norm_reward,
            clip_obs=self.clip_obs,
            clip_reward=self.clip_reward,
            gamma=self.gamma,
            epsilon=self.epsilon,
        )
        if wrapped.obs_rms.mean.shape != self.obs_mean.shape:
            raise ValueError(
                f"the statistics are of {self.obs_mean.shape[0]} observations, the env has "
                f"{wrapped.obs_rms.mean.shape[0]}"
            )
        wrapped.obs_rms.mean, wrapped.obs_rms.var = self.obs_mean.copy(), self.obs_var.copy()
        wrapped.obs_rms.count = self.obs_count
        wrapped.ret_rms.mean, wrapped.ret_rms.var = self.ret_mean.copy(), self.ret_var.copy()
        wrapped.ret_rms.count = self.ret_count
        return wrapped

    def normalise(self, obs: np.ndarray) -> np.ndarray:
        """Observations as the policy saw them in training (VecNormalize's formula), float32."""
        if not self.norm_obs:
            return obs
        scaled = (obs - self.obs_mean) / np.sqrt(self.obs_var + self.epsilon)
        return np.clip(scaled, -self.clip_obs, self.clip_obs).astype(np.float32)

    def same_as(self, other: Normalisation) -> bool:
        """Every field equal, arrays bit for bit and of the same dtype and shape."""
        for f in fields(self):
            a, b = np.asarray(getattr(self, f.name)), np.asarray(getattr(other, f.name))
            if a.dtype != b.dtype or a.shape != b.shape or not np.array_equal(a, b):
                return False
        return True


# Allowed range of each count and setting but the clip values (epsilon also > 0, checked apart).
_SCALAR_RANGES = (
    ("obs_count", 0.0, math.inf),
    ("ret_count", 0.0, math.inf),
    ("epsilon", 0.0, 1.0),
    ("gamma", 0.0, 1.0),
)


_FLAGS = ("norm_obs", "norm_reward", "training")


def _field_value(path: Path | str, name: str, value: np.ndarray) -> Any:
    """A field as the dataclass holds it: the arrays as they are, every other field a scalar."""
    if name.endswith(("_mean", "_var")):
        return value
    if value.shape != ():
        raise ValueError(f"{path}: {name} must be a single value, got an array of shape {value.shape}")
    flag = name in _FLAGS
    if (value.dtype.kind == "b") != flag or value.dtype.kind not in "biuf":
        kind = "True or False" if flag else "a number"
        raise ValueError(f"{path}: {name} must be {kind}, got {value.item()!r}")
    return value.item()


def load_pickle(path: Path | str) -> Normalisation:
    """Unpickle SB3's ``.vecnormalize.pkl`` (this RUNS the file: only for files the user made)."""
    try:
        with open(path, "rb") as handle:
            venv = pickle.load(handle)  # noqa: S301 - the caller opted in to unpickling this file
        return Normalisation.of(venv)
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ValueError, ImportError) as error:
        raise ValueError(f"{path} is not a readable VecNormalize pickle ({error})") from None


def convert_pickle(path: Path | str) -> Path:
    """Write ``<stem>.vecnormalize.npz`` beside a ``.vecnormalize.pkl`` and check it holds the same numbers.

    Raises:
        ValueError: the pickle is not SB3's VecNormalize, or the new file reads back different.

    """
    path = Path(path)
    if not path.name.endswith(LEGACY_SUFFIX):
        raise ValueError(f"expected a file named <stem>{LEGACY_SUFFIX}, got {path}")
    stats = load_pickle(path)
    target = path.with_name(path.name[: -len(LEGACY_SUFFIX)] + SUFFIX)
    stats.save(target)
    if not Normalisation.load(target).same_as(stats):
        raise ValueError(f"{target} does not read back the numbers of {path}")
    return target


__all__ = ["Normalisation", "convert_pickle", "legacy_path", "load_pickle", "stats_path"]
