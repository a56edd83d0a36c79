"""``perch-gym train``: Stable-Baselines3 on the batched perching envs, with checkpoints and resume.

One run lives in one folder (``--out``): ``checkpoints/step_<n>/`` (model,
normalisation and the run's histories, each checkpoint written whole or not
at all, see :mod:`perch_gym.train.checkpoints`), ``eval/evaluations.npz``
(SB3's EvalCallback: returns and ``is_success`` on a separate randomised env
with seeds not used in training), ``progress.csv`` (steps, wall-clock,
success rate, mean return at each evaluation), ``run.json`` (the arguments,
hyperparameters and the wall-clock so far) and, at the end, ``model.zip``,
``model.vecnormalize.npz`` and the card ``model.json``. ``--resume``
continues from the newest complete checkpoint: it trains to the step the
uninterrupted run would have reached and keeps every evaluation before the
checkpoint; the wall-clock counts all the time spent, the lost part too.
"""

from __future__ import annotations

import argparse

# The run itself is in training.py, what it shares with perch-gym imitate in
# run_files.py; the names below were importable from here and still are.
from perch_gym.sb3.sb3_zip import ALGORITHMS
from perch_gym.train.arguments import build_parser
from perch_gym.train.run_files import (
    CONSTANT_FEATURE_VAR,
    HYPERPARAMS_DIR,
    algorithm_kwargs,
    evaluation_markdown,
    evaluation_summary,
    jsonable,
    load_hyperparams,
    model_bytes,
    parse_policy_kwargs,
    run_command,
)
from perch_gym.train.training import (
    CURRICULUM_EVAL_SEED,
    RUN_KEYS,
    TrainingCallbacks,
    build_model,
    check_arguments,
    default_env_kwargs,
    init_source,
    read_inputs,
    restore_settings,
    train,
)


def main(argv: list[str] | None = None, args: argparse.Namespace | None = None) -> int:
    """Entry point of ``perch-gym train`` and ``python -m perch_gym.train``."""
    return run_command("train", train, args or build_parser().parse_args(argv))


__all__ = [
    "ALGORITHMS",
    "CONSTANT_FEATURE_VAR",
    "CURRICULUM_EVAL_SEED",
    "HYPERPARAMS_DIR",
    "RUN_KEYS",
    "TrainingCallbacks",
    "algorithm_kwargs",
    "build_model",
    "build_parser",
    "check_arguments",
    "default_env_kwargs",
    "evaluation_markdown",
    "evaluation_summary",
    "init_source",
    "jsonable",
    "load_hyperparams",
    "main",
    "model_bytes",
    "parse_policy_kwargs",
    "read_inputs",
    "restore_settings",
    "train",
]
