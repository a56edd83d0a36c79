"""The arguments of ``perch-gym train``, defined once: the CLI parses them, a resumed run compares them.

:mod:`perch_gym.train.cli` builds its parser from here, and
:mod:`perch_gym.train.training` reads the defaults to tell an option given
with ``--resume`` from one left alone.
"""

from __future__ import annotations

import argparse

from perch_gym.cli_checks import HelpFormatter
from perch_gym.sb3.sb3_zip import ALGORITHMS

DESCRIPTION = "Stable-Baselines3 on the batched perching envs, with checkpoints and resume."


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    """The arguments of ``perch-gym train`` (also ``python -m perch_gym.train``)."""
    parser = parser or argparse.ArgumentParser(
        prog="perch-gym train",
        description=DESCRIPTION,
        formatter_class=HelpFormatter,
    )
    _add_run_arguments(parser)
    _add_start_arguments(parser)
    return parser


def _add_run_arguments(parser: argparse.ArgumentParser) -> None:
    """What to train, for how long, where, and how often to checkpoint and evaluate."""
    parser.add_argument("--algo", choices=ALGORITHMS, default="ppo", help="the learner (sbx_*: SBX, in JAX)")
    parser.add_argument("--env", default="perch_gym/PerchCeiling-v0", help="a perch_gym id")
    parser.add_argument("--env-kwargs", default=None, help='JSON, e.g. \'{"action_type": "rates"}\'')
    parser.add_argument(
        "--hyperparams", default=None, help="rl-zoo3-format YAML (default: hyperparams/<algo>.yml)"
    )
    parser.add_argument("--timesteps", type=float, default=None, help="total env steps (default: the YAML's)")
    parser.add_argument(
        "--n-envs", type=int, default=None, help="vehicles stepped together (default: the YAML's)"
    )
    parser.add_argument(
        "--seed", type=int, default=0, help="seed of the model and the vehicles (vehicle i: seed + i)"
    )
    parser.add_argument("--out", default="runs/train", help="the run's folder")
    parser.add_argument(
        "--resume", action="store_true", help="continue from the newest complete checkpoint in --out"
    )
    parser.add_argument("--checkpoint-every", type=int, default=200_000, help="env steps between checkpoints")
    parser.add_argument("--eval-every", type=int, default=200_000, help="env steps between evaluations")
    parser.add_argument(
        "--eval-episodes", type=int, default=50, help="episodes of each evaluation during training"
    )
    parser.add_argument("--final-episodes", type=int, default=50, help="episodes of the card's evaluation")
    parser.add_argument(
        "--history",
        type=int,
        default=1,
        help="observations the policy reads side by side, the newest last (SB3's VecFrameStack; "
        "1: the current one); recorded on the card, and the loaded policy keeps them itself",
    )
    parser.add_argument(
        "--residual",
        action="store_true",
        help="learn a bounded correction to the paper's pipeline instead of a whole policy: the network "
        "reads the observation and the pipeline's action, the vehicle flies their sum (see --residual-scale)",
    )
    parser.add_argument(
        "--residual-scale",
        type=float,
        default=0.2,
        help="with --residual: the largest change of each action component, in (0, 1]",
    )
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


def defaults() -> dict[str, object]:
    """Every option's default value, by its attribute name."""
    return vars(build_parser().parse_args([]))


__all__ = ["DESCRIPTION", "build_parser", "defaults"]
