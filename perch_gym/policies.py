"""Load a perching policy by name or path: an SB3 zip with its observation normalisation.

:func:`load_policy` returns an object with SB3's ``predict(obs, state,
episode_start, deterministic)`` whatever the policy is, so that training, the
benchmark and users evaluate every policy alike. A shipped policy is named by
its file stem under ``perch_gym/train/policies`` (``ppo_PerchCeiling-v0``);
anything else is a path to an SB3 ``.zip``. Beside the zip, a
``<stem>.vecnormalize.npz`` holds the observation statistics the policy was
trained with (:mod:`perch_gym.sb3.normalisation`) and a ``<stem>.json`` card its
provenance. Nothing in these files is run: the zip is read by
:func:`perch_gym.sb3.sb3_zip.load_model`, the statistics are plain arrays, the
card is JSON. SB3's pickled ``<stem>.vecnormalize.pkl`` is read only with
``allow_pickle=True``, for the user's own files.
"""

from __future__ import annotations

import importlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from perch_gym.params import package_folder
from perch_gym.sb3.normalisation import Normalisation, legacy_path, load_pickle, stats_path
from perch_gym.sb3.sb3_zip import ALGORITHMS, algorithm_in_zip, load_model, perch_spaces

POLICY_DIR = package_folder("train", "policies")


class LoadedPolicy:
    """An SB3 model and its observation normalisation, behind SB3's ``predict``.

    Attributes:
        model: the SB3 algorithm object.
        normalisation: the statistics it was trained with (None: raw observations).
        obs_mean, obs_var: their observation mean and variance (None without normalisation).
        card: the policy's JSON card, if one lies beside it.

    Make the env it was trained on with :meth:`make_env`: a policy flown on
    another action type than its card's does not perch.

    A policy trained on the last few observations (its card's ``history``,
    ``perch-gym train --history``) keeps them itself (:class:`perch_gym.sb3.memory.ObservationHistory`):
    it reads the env's own observation and returns the stack as its state, as
    a recurrent policy returns its LSTM's.

    """

    def __init__(self, model: Any, normalisation: Normalisation | None, card: dict[str, Any] | None) -> None:
        from perch_gym.sb3.memory import ObservationHistory

        self.model, self.card = model, card
        self.normalisation = normalisation if normalisation is not None and normalisation.norm_obs else None
        self.obs_mean = self.obs_var = None
        if self.normalisation is not None:
            self.obs_mean, self.obs_var = self.normalisation.obs_mean, self.normalisation.obs_var
        steps = history_of(card)
        self.history = ObservationHistory(steps, perch_spaces()[0].shape[0]) if steps > 1 else None
        self.residual = (card or {}).get("residual")  # {"base": "module:factory", "scale": s}, or None

    def for_env(self, env: Any) -> Any:
        """The policy to fly ``env`` with: a residual one with its base built for ``env``, else itself."""
        if self.residual is None:
            return self
        from perch_gym.sb3.residual import ResidualPolicy

        return ResidualPolicy(
            import_factory(self.residual["base"])(env), _Correction(self), self.residual["scale"]
        )

    def initial_state(self, num_vehicles: int) -> tuple[np.ndarray, ...] | None:
        """The state of ``num_vehicles`` vehicles at their episodes' start; None without memory."""
        from perch_gym.sb3.memory import lstm_zeros

        if self.history is not None:
            return self.history.initial_state(num_vehicles)
        return lstm_zeros(self.model, num_vehicles)

    @property
    def env_id(self) -> str | None:
        """The id its card says it was trained on (None without a card)."""
        return (self.card or {}).get("env_id")

    @property
    def env_kwargs(self) -> dict[str, Any]:
        """The env kwargs its card says it was trained with (the action type among them)."""
        return dict((self.card or {}).get("env_kwargs") or {})

    def env_spec(self, env_id: str | None = None, **overrides: Any) -> tuple[str, dict[str, Any]]:
        """``(env_id, kwargs)`` of the env its card describes, ``overrides`` on top.

        Args:
            env_id: another id to fly it on (default: the card's).
            **overrides: env kwargs that replace the card's (``incline_deg=45.0``).

        Raises:
            ValueError: no ``env_id`` given and no card names one.

        """
        env_id = env_id or self.env_id
        if env_id is None:
            raise ValueError(
                "env_id: this policy has no card naming its env; pass env_id= "
                "(and action_type= if it was not trained on 'rates')"
            )
        return env_id, {**self.env_kwargs, **overrides}

    def make_env(self, env_id: str | None = None, **overrides: Any) -> Any:
        """``gym.make`` of the env its card describes (id, action type, randomisation), overrides on top."""
        import gymnasium as gym

        env_id, kwargs = self.env_spec(env_id, **overrides)
        return gym.make(env_id, **kwargs)

    def make_vector_env(self, num_envs: int, env_id: str | None = None, **overrides: Any) -> Any:
        """:class:`perch_gym.envs.vector.PerchVectorEnv` of ``num_envs`` vehicles on the card's env."""
        import gymnasium as gym

        env_id, kwargs = self.env_spec(env_id, **overrides)
        return gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)

    def normalise(self, obs: np.ndarray) -> np.ndarray:
        """The observation as the policy saw it in training."""
        return obs if self.normalisation is None else self.normalisation.normalise(obs)

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3's ``predict`` on raw env observations (one or a batch); ``state`` is its memory, if any."""
        if self.residual is not None:
            raise ValueError(
                "this is a residual policy: its base is built per env; fly policy.for_env(env) instead"
            )
        if self.history is not None:
            stacked, state = self.history.stack(observation, state, episode_start)
            actions, _ = self.model.predict(self.normalise(stacked), None, episode_start, deterministic)
            return actions, state
        return self.model.predict(
            self.normalise(np.asarray(observation)), state, episode_start, deterministic
        )


def import_factory(source: str) -> Any:
    """The callable ``env -> policy`` named by ``module:factory`` (ImportError/AttributeError if absent)."""
    module, _, name = source.partition(":")
    return getattr(importlib.import_module(module), name)


class _Correction:
    """A residual policy's correction network behind SB3's ``predict`` (its normalisation applied)."""

    def __init__(self, policy: LoadedPolicy) -> None:
        self.policy = policy

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """The correction for :func:`perch_gym.sb3.residual.residual_input` values."""
        model, normalised = self.policy.model, self.policy.normalise(np.asarray(observation))
        return model.predict(normalised, state, episode_start, deterministic)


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


def load_policy(
    name_or_path: str | Path,
    device: str = "cpu",
    algorithm: str | None = None,
    allow_pickle: bool = False,
    card: dict[str, Any] | None = None,
) -> LoadedPolicy:
    """Load a shipped policy by name, or an SB3 zip by path, with its normalisation and card.

    The algorithm is read from the zip itself; ``algorithm``, or the card's
    ``sb3_class`` (else its ``algorithm``), must agree with it. A card must name
    a registered env id, an action type the env has and one of :data:`ALGORITHMS`;
    the statistics must be of perch_gym's observation size.

    Args:
        name_or_path: a shipped policy's name or the path of an SB3 zip.
        device: torch device.
        algorithm: the algorithm the caller expects, if any.
        card: the card to use instead of the file beside the zip (a run's model before its
            card is written: its history and residual entries say what the model reads).
        allow_pickle: also unpickle: the zip's pickled entries (SB3's own loading) and a
            ``<stem>.vecnormalize.pkl`` where no ``.npz`` lies beside the zip. Loading a
            pickle runs code from it: only for files you made.

    Raises:
        FileNotFoundError: the file does not exist (the message names it).
        ValueError: the zip, its card or its statistics cannot be used (the message names the file).

    """
    path = policy_files(name_or_path)
    card_path = path.with_suffix(".json")
    if card is None:
        card = _read_card(card_path) if card_path.is_file() else None
    expected = algorithm or _algorithm_in_card(card, card_path)
    hyperparams = (card or {}).get("hyperparameters") or {}
    history = history_of(card, card_path)
    space = input_space(card, card_path)
    model = load_model(
        path,
        device=device,
        hyperparams=hyperparams,
        allow_pickle=allow_pickle,
        history=history,
        observation_space=space,
    )
    found = algorithm_in_zip(path)
    if expected is not None and expected != found:
        source = f"its card {card_path}" if algorithm is None else "the caller"
        raise ValueError(f"{path} holds a {found.upper()} model, but {source} says {expected.upper()}")
    return LoadedPolicy(model, normalisation_of(path, allow_pickle, history, space), card)


def input_space(card: dict[str, Any] | None, path: Path | None = None) -> Any:
    """What the card's model reads: the env's observation, its stack (``history``), or a residual's input."""
    from perch_gym.sb3.residual import check_residual, residual_observation_space

    if (card or {}).get("residual") is None:
        return perch_spaces(history_of(card, path))[0]
    check_residual(card["residual"], str(path or "the card"))
    if history_of(card, path) > 1:
        raise ValueError(f"{path or 'the card'}: a residual policy reads no history")
    return residual_observation_space()


def history_of(card: dict[str, Any] | None, path: Path | None = None) -> int:
    """How many observations the policy of ``card`` reads side by side (1: the current one only).

    Raises:
        ValueError: naming the card, if ``history`` is not an integer in [1, 1000].

    """
    steps = (card or {}).get("history", 1)
    if not (isinstance(steps, int) and not isinstance(steps, bool) and 1 <= steps <= 1000):
        raise ValueError(f"{path or 'the card'}: its history must be an integer in [1, 1000], got {steps!r}")
    return steps


def _read_card(path: Path) -> dict[str, Any]:
    try:
        card = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"{path} is not a readable policy card ({error})") from None
    if not isinstance(card, dict):
        raise ValueError(f"{path} is not a policy card (not a JSON object)")
    _check_card_env(path, card)
    for key in ("env_kwargs", "hyperparameters"):
        if not isinstance(card.get(key) or {}, dict):
            raise ValueError(f"{path}: its {key} must be a JSON object, got {card[key]!r}")
    return card


def _check_card_env(path: Path, card: dict[str, Any]) -> None:
    """The card's env id must be registered and its action type one the env has (else ValueError)."""
    import gymnasium as gym

    from perch_gym.control import ACTION_TYPES

    env_id = card.get("env_id")
    if env_id is not None:
        try:
            gym.spec(env_id)
        except (gym.error.Error, TypeError, AttributeError):  # NameNotFound, a malformed id, not a str
            raise ValueError(f"{path}: its env_id {env_id!r} is not a registered Gymnasium id") from None
    env_kwargs = card.get("env_kwargs")
    action_type = env_kwargs.get("action_type", "rates") if isinstance(env_kwargs, dict) else "rates"
    if action_type not in ACTION_TYPES:
        raise ValueError(f"{path}: its action_type must be one of {ACTION_TYPES}, got {action_type!r}")


def normalisation_of(
    path: Path, allow_pickle: bool = False, history: int = 1, space: Any = None
) -> Normalisation | None:
    """The statistics beside the zip: the ``.npz``; SB3's ``.pkl`` only if allowed; None if neither.

    Their size is that of what the model reads: ``space`` (default perch_gym's observation,
    times ``history`` for a policy that reads that many).
    """
    npz, pkl = stats_path(path), legacy_path(path)
    size = (perch_spaces(history)[0] if space is None else space).shape[0]
    if npz.is_file():
        return Normalisation.load(npz).check_size(npz, size)
    if pkl.is_file():
        if not allow_pickle:
            raise ValueError(
                f"{pkl} is a pickle, and loading a pickle runs code from it; perch_gym reads "
                f"{npz.name} instead. If you made the file yourself, convert it once with "
                f"`perch-gym convert-normalisation {pkl}` or load with allow_pickle=True (--allow-pickle)"
            )
        return load_pickle(pkl).check_size(pkl, size)
    return None


def _algorithm_in_card(card: dict[str, Any] | None, path: Path) -> str | None:
    """The SB3 class a card names: ``sb3_class`` (imitation cards), else its ``algorithm``.

    Raises:
        ValueError: naming the card, if that is not one of :data:`ALGORITHMS`.

    """
    key = "sb3_class" if (card or {}).get("sb3_class") else "algorithm"
    algo = (card or {}).get(key)
    if algo is None:
        return None
    if not (isinstance(algo, str) and algo.lower() in ALGORITHMS):
        raise ValueError(
            f"{path}: its {key} {algo!r} is not an algorithm perch_gym loads ({', '.join(ALGORITHMS)})"
        )
    return algo.lower()
