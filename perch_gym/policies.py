"""Load a perching policy by name or path: an SB3 zip with its observation normalisation.

:func:`load_policy` returns an object with SB3's ``predict(obs, state,
episode_start, deterministic)`` whatever the policy is, so that training, the
benchmark and users evaluate every policy alike. A shipped policy is named by
its file stem under ``perch_gym/train/policies`` (``ppo_PerchCeiling-v0``);
anything else is a path to an SB3 ``.zip``. A ``<stem>.vecnormalize.pkl``
beside the zip holds the observation statistics the policy was trained with;
a ``<stem>.json`` card its provenance.
"""

from __future__ import annotations

import json
import pickle
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from perch_gym.params import package_folder

POLICY_DIR = package_folder("train", "policies")
ALGORITHMS = ("ppo", "sac", "td3")


class LoadedPolicy:
    """An SB3 model and its observation normalisation, behind SB3's ``predict``.

    Attributes:
        model: the SB3 algorithm object.
        obs_mean, obs_var, clip_obs, epsilon: VecNormalize's statistics (None: raw observations).
        card: the policy's JSON card, if one lies beside it.

    """

    def __init__(self, model: Any, normalisation: Any | None, card: dict[str, Any] | None) -> None:
        self.model, self.card = model, card
        self.obs_mean = self.obs_var = None
        if normalisation is not None and getattr(normalisation, "norm_obs", False):
            rms = normalisation.obs_rms
            self.obs_mean, self.obs_var = rms.mean.copy(), rms.var.copy()
            self.clip_obs, self.epsilon = normalisation.clip_obs, normalisation.epsilon

    def normalise(self, obs: np.ndarray) -> np.ndarray:
        """The observation as the policy saw it in training."""
        if self.obs_mean is None:
            return obs
        scaled = (obs - self.obs_mean) / np.sqrt(self.obs_var + self.epsilon)
        return np.clip(scaled, -self.clip_obs, self.clip_obs).astype(np.float32)

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3's ``predict`` on raw env observations (one or a batch)."""
        return self.model.predict(
            self.normalise(np.asarray(observation)), state, episode_start, deterministic
        )


def policy_files(name_or_path: str | Path) -> Path:
    """The zip of a shipped policy name or a path; raise naming the file if it is missing."""
    path = Path(name_or_path)
    if path.suffix != ".zip":
        shipped = POLICY_DIR / f"{name_or_path}.zip"
        path = shipped if shipped.is_file() else path.with_suffix(".zip")
    if not path.is_file():
        shipped = sorted(p.stem for p in POLICY_DIR.glob("*.zip"))
        raise FileNotFoundError(f"no policy file {path} (shipped policies: {', '.join(shipped) or 'none'})")
    return path


def load_policy(name_or_path: str | Path, device: str = "cpu", algorithm: str | None = None) -> LoadedPolicy:
    """Load a shipped policy by name, or an SB3 zip by path, with its normalisation and card.

    The algorithm comes from ``algorithm``, else the card (its ``sb3_class``
    or ``algorithm``), else the file name's prefix (``ppo_...``), else each of
    :data:`ALGORITHMS` is tried.

    Raises:
        FileNotFoundError: the file does not exist (the message names it).
        ValueError: the file is not a loadable SB3 policy (the message names it).

    """
    import stable_baselines3 as sb3

    path = policy_files(name_or_path)
    card_path = path.with_suffix(".json")
    card = json.loads(card_path.read_text()) if card_path.is_file() else None
    algo = algorithm or _algorithm_in_card(card) or _algorithm_in_name(path)
    classes = [getattr(sb3, a.upper()) for a in ([algo] if algo else ALGORITHMS)]
    errors = []
    for cls in classes:
        try:
            model = cls.load(path, device=device)
            break
        except (
            zipfile.BadZipFile,
            KeyError,
            ValueError,
            RuntimeError,
            pickle.UnpicklingError,
            EOFError,
        ) as error:
            errors.append(f"{cls.__name__}: {error}")
    else:
        raise ValueError(f"{path} is not a loadable SB3 policy ({'; '.join(errors)})")
    normalisation = None
    stats = path.with_suffix(".vecnormalize.pkl")
    if stats.is_file():
        with stats.open("rb") as handle:
            normalisation = pickle.load(handle)
    return LoadedPolicy(model, normalisation, card)


def _algorithm_in_card(card: dict[str, Any] | None) -> str | None:
    """The SB3 class a card names: ``sb3_class`` (imitation cards), else its ``algorithm``."""
    algo = (card or {}).get("sb3_class") or (card or {}).get("algorithm")
    return algo if algo in ALGORITHMS else None


def _algorithm_in_name(path: Path) -> str | None:
    prefix = path.stem.split("_", 1)[0].lower()
    return prefix if prefix in ALGORITHMS else None
