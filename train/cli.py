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
from perch_gym.sb3_zip import ALGORITHMS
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


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    """The arguments of ``perch-gym train`` (also ``python -m perch_gym.train``)."""
    parser = parser or argparse.ArgumentParser(prog="perch-gym train", description=__doc__.split("\n\n")[0])
    _add_run_arguments(parser)
    _add_start_arguments(parser)
    return parser


def _add_run_arguments(parser: argparse.ArgumentParser) -> None:
    """What to train, for how long, where, and how often to checkpoint and evaluate."""
    parser.add_argument("--algo", choices=ALGORITHMS, default="ppo")
    parser.add_argument("--env", default="perch_gym/PerchCeiling-v0", help="a perch_gym id")
    parser.add_argument("--env-kwargs", default=None, help='JSON, e.g. \'{"action_type": "rates"}\'')
    parser.add_argument(
        "--hyperparams", default=None, help="rl-zoo3-format YAML (default: hyperparams/<algo>.yml)"
    )
    parser.add_argument("--timesteps", type=float, default=None, help="total env steps (default: the YAML's)")
    parser.add_argument(
        "--n-envs", type=int, default=None, help="vehicles stepped together (default: the YAML's)"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="runs/train", help="the run's folder")
    parser.add_argument(
        "--resume", action="store_true", help="continue from the newest complete checkpoint in --out"
    )
    parser.add_argument("--checkpoint-every", type=int, default=200_000, help="env steps between checkpoints")
    parser.add_argument("--eval-every", type=int, default=200_000, help="env steps between evaluations")
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--final-episodes", type=int, default=50, help="episodes of the card's evaluation")
    parser.add_argument(
        "--threads",
        default=None,
        help="threads for the learner (torch, JAX) and the compiled step: N for both, or LEARNER,STEP "
        "(default: 1,1, which holds its speed when the machine is shared); recorded on the card",
    )
    parser.add_argument(
        "--profile",
        action="store_true",
        help="write profile.json and profile.md: the wall-clock split into env step, forward passes, "
        "updates, evaluations, checkpoints",
    )


def _add_start_arguments(parser: argparse.ArgumentParser) -> None:
    """How the run starts and is steered: curriculum, warm start, critic warm-up, demonstrations."""
    parser.add_argument(
        "--curriculum",
        nargs="?",
        const="default",
        default=None,
        help="stage the start (incline, distance, attitude): a YAML schedule, 'default' for the id's "
        "in hyperparams/curriculum.yml, or 'none'; without the option, the algorithm's default for "
        "the id in hyperparams/curricula.yml (PPO on the wall and the ground: the reverse curriculum)",
    )
    parser.add_argument(
        "--freeze-normalisation",
        action="store_true",
        help="keep the observation statistics fixed (those of --init-from, else of the start)",
    )
    parser.add_argument(
        "--critic-warmup",
        type=int,
        default=0,
        help="env steps at the start in which only the value function learns (after --init-from)",
    )
    parser.add_argument(
        "--init-from",
        default=None,
        help="start from this policy's weights and normalisation (a shipped name or an SB3 zip)",
    )
    parser.add_argument(
        "--demonstrations",
        default=None,
        help="a perch-gym imitate run (folder or data.npz) whose labelled states keep the actor "
        "near the pipeline's actions (PPO only; see --demo-batches)",
    )
    parser.add_argument(
        "--demo-batches",
        type=int,
        default=32,
        help="Adam steps (512 states each) on the demonstrations after each PPO update",
    )
    parser.add_argument(
        "--demo-perched-weight",
        type=float,
        default=1.0,
        help="weight of the demonstrations' perched states (as perch-gym imitate --perched-weight)",
    )
    parser.add_argument(
        "--allow-pickle",
        action="store_true",
        help="let --init-from read a policy's pickled .vecnormalize.pkl "
        "(this runs code from the file: only your own files)",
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
