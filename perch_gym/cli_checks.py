"""What every subcommand's command line shares: help that shows the defaults, and value checks.

Each check raises :class:`~perch_gym.util.validation.UsageError`, which ``perch-gym``
prints as one line (the option and what it accepts) with exit status 2.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

from perch_gym.util.validation import UsageError, check_option

MAX_SEED = 2**31 - 1


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """``--help`` with each option's default, unless its help already says it or there is none."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if action.default is None or "default" in text:
            return text
        if isinstance(action.const, bool) and action.nargs == 0:
            # A plain flag (store_true, or store_false such as --no-video): its dest's
            # default would read "--no-video (default: True)"; what is default is the flag off.
            return f"{text} (default: off)"
        return super()._get_help_string(action)


def check_seed(value: Any, name: str = "--seed") -> int:
    """A reset seed: an integer in [0, 2**31 - 1]."""
    try:
        return int(check_option(name, value, 0, MAX_SEED, integer=True))
    except UsageError:
        raise UsageError(f"{name} must be an integer in [0, {MAX_SEED}], got {value!r}") from None


def check_out(value: Any) -> Path:
    """``--out``: a folder that exists or can be made, not a file and not the empty string.

    Nothing is created here; the command makes the folder when it writes.
    """
    if value is None or str(value).strip() == "":
        raise UsageError("--out must name a folder, got an empty path")
    path = Path(value)
    if path.exists() and not path.is_dir():
        raise UsageError(f"--out {value} is a file, not a folder")
    parent = path
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise UsageError(f"--out {value}: {parent} is a file, so the folder cannot be made there")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(f"--out {value}: {parent} is not writable")
    return path


def check_file(name: str, value: Any) -> Path:
    """An input file named on the command line: it must exist and be a file."""
    if value is None or str(value).strip() == "":
        raise UsageError(f"{name} must name a file, got an empty path")
    path = Path(value)
    if not path.is_file():
        raise UsageError(f"{name} {value}: no such file")
    return path


def perch_ids() -> list[str]:
    """The registered perch_gym ids."""
    import gymnasium as gym

    import perch_gym  # noqa: F401  (registers the ids)

    return sorted(name for name in gym.registry if name.startswith("perch_gym/"))


def check_env_id(value: Any, name: str = "--env") -> str:
    """A registered perch_gym id."""
    ids = perch_ids()
    if value not in ids:
        raise UsageError(f"{name} must be a perch_gym id ({', '.join(ids)}), got {value!r}")
    return str(value)


def parse_env_kwargs(text: Any, name: str = "--env-kwargs") -> dict[str, Any]:
    """A JSON object of env arguments (None or "" for none); its values are checked by :func:`check_env`."""
    if text is None or text == "":
        return {}
    if isinstance(text, dict):
        return dict(text)
    try:
        value = json.loads(text)
    except ValueError as error:
        raise UsageError(f"{name} must be a JSON object, got {text!r} ({error})") from None
    if not isinstance(value, dict):
        raise UsageError(f'{name} must be a JSON object such as {{"action_type": "rates"}}, got {text!r}')
    return value


def check_env(env_id: str, kwargs: dict[str, Any], name: str = "--env-kwargs") -> None:
    """Build the env once, so that an unknown or out-of-range argument is refused before any work."""
    import gymnasium as gym

    check_env_id(env_id)
    try:
        gym.make(env_id, **kwargs).close()
    except (TypeError, ValueError) as error:
        raise UsageError(f"{name} {json.dumps(kwargs)} for {env_id}: {error}") from None


__all__ = [
    "MAX_SEED",
    "HelpFormatter",
    "check_env",
    "check_env_id",
    "check_file",
    "check_out",
    "check_seed",
    "parse_env_kwargs",
    "perch_ids",
]
