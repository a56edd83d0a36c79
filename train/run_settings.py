"""A training run's settings: the defaults of a new run, and what ``--resume`` restores and refuses.

A new run takes its env arguments from ``train/hyperparams/env.yml``, its
curriculum from ``curricula.yml`` and its sizes from the hyperparameter
block; a resumed run takes every setting from its ``run.json`` and refuses
an option given with ``--resume`` that says otherwise.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import yaml

from perch_gym.cli_checks import check_env, check_env_id, check_seed, parse_env_kwargs
from perch_gym.train.run_files import (
    HYPERPARAMS_DIR,
    load_hyperparams,
    read_saved_run,
    restore_arguments,
)
from perch_gym.util.validation import UsageError, check_option

# The arguments run.json keeps and --resume restores.
RUN_KEYS = (
    "algo",
    "env",
    "env_kwargs",
    "seed",
    "n_envs",
    "timesteps",
    "hyperparams_file",
    "curriculum",
    "init_from",
    "freeze_normalisation",
    "critic_warmup",
    "demonstrations",
    "demo_batches",
    "demo_perched_weight",
    "checkpoint_every",
    "eval_every",
    "eval_episodes",
    "final_episodes",
    "history",
    "residual",
    "residual_scale",
)
# Learners whose models load with a stacked observation (--history > 1).
HISTORY_ALGORITHMS = ("ppo", "sac", "td3", "tqc")


def default_env_kwargs(env_id: str) -> dict[str, Any]:
    """The env arguments the CLI trains with unless ``--env-kwargs`` says otherwise (env.yml)."""
    return dict(yaml.safe_load((HYPERPARAMS_DIR / "env.yml").read_text()).get(env_id, {}))


def default_curriculum(algo: str, env_id: str) -> str | None:
    """The schedule a run of ``algo`` on ``env_id`` is staged with unless --curriculum says otherwise."""
    defaults = yaml.safe_load((HYPERPARAMS_DIR / "curricula.yml").read_text()) or {}
    name = (defaults.get(algo) or {}).get(env_id)
    return None if name is None else str(HYPERPARAMS_DIR / name)


def check_arguments(args: argparse.Namespace) -> None:
    """Refuse a value out of range before anything starts (UsageError naming the option)."""
    if args.timesteps is not None:
        check_option("--timesteps", args.timesteps, 1, 1e12)
    if args.n_envs is not None:
        check_option("--n-envs", args.n_envs, 1, 1024, integer=True)
    check_seed(args.seed)
    for name in ("checkpoint_every", "eval_every", "eval_episodes", "final_episodes", "demo_batches"):
        check_option(f"--{name.replace('_', '-')}", getattr(args, name), 1, 1e12, integer=True)
    check_option("--critic-warmup", args.critic_warmup, 0, 1e12, integer=True)
    check_option("--demo-perched-weight", args.demo_perched_weight, 1e-3, 1.0)
    check_option("--history", args.history, 1, 1000, integer=True)
    check_option("--residual-scale", args.residual_scale, 1e-3, 1.0)
    if args.residual:
        _check_residual_run(args)
    if args.history > 1 and args.algo not in HISTORY_ALGORITHMS:
        raise UsageError(
            f"--history works with --algo {', '.join(HISTORY_ALGORITHMS)} (a recurrent or SBX model "
            f"keeps no stacked observations), got --algo {args.algo}"
        )
    if not args.resume:
        check_env_id(args.env)
        parse_env_kwargs(args.env_kwargs)
    if args.curriculum is not None and not str(args.curriculum).strip():
        raise UsageError("--curriculum must be a YAML schedule, 'default' or 'none', got an empty value")


def _check_residual_run(args: argparse.Namespace) -> None:
    """--residual corrects the pipeline: refuse the options that would start it anywhere else."""
    if args.algo != "ppo":  # its correction starts at zero through PPO's action head
        raise UsageError(f"--residual works with --algo ppo, got --algo {args.algo}")
    for option, value in (
        ("--history", args.history > 1),
        ("--init-from", args.init_from),
        ("--demonstrations", args.demonstrations),
        ("--curriculum", args.curriculum not in (None, "none")),
    ):
        if value:
            raise UsageError(f"{option} does not go with --residual (the pipeline starts every episode)")


def restore_settings(args: argparse.Namespace) -> tuple[dict[str, Any], float, Path | None]:
    """Fill ``args`` from --resume's run.json, or from the defaults and the YAML.

    Returns the hyperparameters, the wall-clock so far and the checkpoint to
    resume from (None: start at step 0).

    Raises:
        UsageError: --resume with no run in ``--out``, or only old-format checkpoints there.

    """
    if not args.resume:
        return _fresh_settings(args), 0.0, None
    from perch_gym.train.checkpoints import latest_checkpoint, legacy_checkpoints

    out = Path(args.out)
    saved = read_saved_run(out, "run.json", "start a run")
    if not ({"args", "hyperparams", "wall_clock_s"} <= set(saved) and isinstance(saved["hyperparams"], dict)):
        raise UsageError(f"--resume: {out / 'run.json'} is not a perch-gym train run (args, hyperparams)")
    _refuse_conflicts(args, saved["args"])
    extend_to = args.timesteps  # --timesteps on resume moves the goal (at or below done: finish now)
    restore_arguments(args, saved["args"], RUN_KEYS, missing=None)
    if extend_to is not None:
        args.timesteps = int(extend_to)
    checkpoint = latest_checkpoint(out)
    if checkpoint is None and legacy_checkpoints(out):
        raise UsageError(
            f"--resume: {out / 'checkpoints'} holds only checkpoints of an older perch_gym "
            "(model_<n>_steps.zip with a pickled .pkl), which this one does not read"
        )
    if checkpoint is None:
        print(
            f"no complete checkpoint in {out}: the run starts again at step 0, with its settings",
            file=sys.stderr,
        )
    return saved["hyperparams"], float(saved["wall_clock_s"]), checkpoint


def _refuse_conflicts(args: argparse.Namespace, saved: dict[str, Any]) -> None:
    """--resume goes on with the saved run's settings: refuse an option given now that says otherwise.

    ``--timesteps`` is the exception: it moves the goal. An option left at its
    default is not a conflict (the saved value is used).
    """
    from perch_gym.train.arguments import defaults as option_defaults

    defaults = option_defaults()
    given = {key: getattr(args, key, None) for key in RUN_KEYS if key not in ("timesteps", "env_kwargs")}
    given["hyperparams_file"] = args.hyperparams  # the option is --hyperparams
    if args.env_kwargs is not None:
        own = default_env_kwargs(str(saved.get("env", "")))
        given["env_kwargs"] = {**own, **parse_env_kwargs(args.env_kwargs)}
    conflicts = [
        key for key, value in given.items()
        if value is not None and value != defaults.get(key) and key in saved and value != saved[key]
    ]  # fmt: skip
    if conflicts:
        said = ", ".join(f"--{k.replace('_', '-')} {given[k]!r} (saved: {saved[k]!r})" for k in conflicts)
        raise UsageError(
            f"--resume: {args.out} is a run with other settings: {said}; leave these options out to "
            "resume it, or give a new --out to start another run"
        )


def _fresh_settings(args: argparse.Namespace) -> dict[str, Any]:
    """A new run's env kwargs, hyperparameter file, n_envs and timesteps; return the hyperparameters."""
    if isinstance(args.env_kwargs, str) or args.env_kwargs is None:
        args.env_kwargs = {**default_env_kwargs(args.env), **parse_env_kwargs(args.env_kwargs)}
    check_env(args.env, args.env_kwargs)
    args.hyperparams_file = str(args.hyperparams or HYPERPARAMS_DIR / f"{args.algo}.yml")
    if args.curriculum is None and not args.residual:
        args.curriculum = default_curriculum(args.algo, args.env)
    elif args.curriculum == "none":
        args.curriculum = None
    hyperparams = load_hyperparams(args.algo, args.env, Path(args.hyperparams_file))
    args.n_envs = int(args.n_envs or hyperparams.get("n_envs", 8))
    args.timesteps = int(args.timesteps or hyperparams.get("n_timesteps", 1e6))
    return hyperparams


__all__ = [
    "RUN_KEYS",
    "check_arguments",
    "default_curriculum",
    "default_env_kwargs",
    "restore_settings",
]
