"""The ``perch-gym`` command line (also ``python -m perch_gym``).

Subcommands: ``benchmark`` (the main job: every policy at every incline, with
statistics, figures and videos), ``reproduce`` (the paper's experiments with
the scripted pipeline), ``demo`` (hover and approach under a position
controller), ``calibrate`` (fit the vehicle's estimated constants to perching
measurements), ``design`` (the guard-gap design study: power saved and the
clearance left, per gap and incline), ``perf`` (throughput, planning and MPC solve times), ``plan``
(MINCO perching trajectories for the paper's example planes), ``scenes``
(pictures of the ceiling, wall and ground scenes), ``train`` (SB3 training
with checkpoints and resume), ``imitate`` (DAgger from the scripted pipeline
into a PPO policy), ``dataset`` (the scripted pipeline's episodes as a Minari
dataset), ``curves`` (learning curves of a training run),
``convert-normalisation`` (SB3's pickled observation statistics of the user's
own policies into the ``.npz`` that perch_gym reads).
This module only parses the arguments and calls each command's module
(``tools.demo``, ``tools.calibration``, ``tools.design``, ``tools.perf``, ``tools.scene_pictures``,
``baselines.benchmark.planning_report``, ``baselines.benchmark.runner``,
``baselines.benchmark.reproduce``, ``baselines.benchmark.dataset``, ``train``),
which writes its files under ``--out``.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering unless the user chose

from perch_gym.cli_checks import HelpFormatter, check_file, check_out, check_seed  # noqa: E402  (after MUJOCO_GL)
from perch_gym.envs.rendering import RenderingUnavailable  # noqa: E402
from perch_gym.util.validation import UsageError, check_option  # noqa: E402


def _progress(total: int, desc: str):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="step", disable=not sys.stderr.isatty())


def _check_size(args: argparse.Namespace) -> None:
    check_option("--width", args.width, 16, 4096, integer=True)
    check_option("--height", args.height, 16, 4096, integer=True)


def cmd_demo(args: argparse.Namespace) -> int:
    """Fly the demo and write its outputs (and a video)."""
    from perch_gym.tools import demo

    check_option("--incline", args.incline, 0.0, 180.0)
    check_option("--seconds", args.seconds, 0.1, 600.0)
    check_seed(args.seed)
    _check_size(args)
    video = Path(args.video) if args.video else None
    with _progress(demo.demo_steps(args.seconds), f"demo {args.incline:.0f} deg") as bar:
        result = demo.run_demo(
            args.incline,
            seconds=args.seconds,
            seed=args.seed,
            video=video,
            width=args.width,
            height=args.height,
            progress=bar,
        )
    paths = demo.write_demo_outputs(result, Path(args.out))
    print(demo.summary(result))
    for path in paths + ([video] if video else []):
        print(f"wrote {path}")
    return 1 if result["crashed"] else 0


def cmd_perf(args: argparse.Namespace) -> int:
    """Measure throughput, MINCO planning and MPC solve times in one run."""
    from perch_gym.tools import perf

    check_option("--steps", args.steps, 1, 10_000_000, integer=True)
    check_option("--repeats", args.repeats, 1, 1000, integer=True)
    check_option("--plan-repeats", args.plan_repeats, 1, 10_000, integer=True)
    with _progress(perf.PROGRESS_TICKS, "perf") as bar:
        results = perf.run(n_steps=args.steps, repeats=args.repeats, progress=bar)
    from perch_gym.baselines.scripted.planning_report import mpc_timings, planning_timings

    results["planning_ms"] = planning_timings(repeats=args.plan_repeats)
    results["mpc_ms"] = mpc_timings()
    if args.training:
        from perch_gym.tools import perf_training

        with _progress(perf_training.PROGRESS_TICKS, "perf --training") as bar:
            results["training"] = perf_training.run(progress=bar)
    paths = perf.write_perf_outputs(results, Path(args.out))
    print(perf.perf_table(results))
    print(f"wrote {', '.join(str(path) for path in paths)}")
    return 0


def cmd_plan(args: argparse.Namespace) -> int:
    """Plot MINCO plans for the paper's three example planes."""
    from perch_gym.baselines.scripted.planning_report import write_case_plots

    for path in write_case_plots(Path(args.out)):
        print(f"wrote {path}")
    return 0


def cmd_scenes(args: argparse.Namespace) -> int:
    """Render the ceiling, wall and ground scenes."""
    from perch_gym.tools.scene_pictures import write_scene_pictures

    _check_size(args)
    for path in write_scene_pictures(Path(args.out), width=args.width, height=args.height):
        print(f"wrote {path}")
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    """Fit the vehicle's estimates to the paper's (or a CSV's) perching measurements."""
    import numpy as np

    from perch_gym.tools import calibration

    if args.gap_mm is not None:
        check_option("--gap-mm", args.gap_mm, 5.0, 50.0)  # the vehicle's guard_gap_m range, in mm
    check_option("--curve-step", args.curve_step, 0.0, 180.0)
    targets = calibration.read_targets(args.data) if args.data else calibration.PAPER_TARGETS
    fixed_gap = None if args.gap_mm is None else args.gap_mm / 1000.0
    with _progress(calibration.PROGRESS_TICKS, "calibrate") as bar:
        fit = calibration.calibrate(targets, fixed_gap_m=fixed_gap, progress=bar)
        if args.curve_step > 0:
            inclines = np.arange(0.0, 180.0 + 1e-9, args.curve_step)
            curve = calibration.curve(calibration.fitted_params(fit), inclines)
        else:
            curve = fit.searches
    print(calibration.summary(fit, targets))
    for path in calibration.write_outputs(fit, targets, Path(args.out), curve):
        print(f"wrote {path}")
    return 0


def cmd_design(args: argparse.Namespace) -> int:
    """The guard-gap design study: throttle search and touch test per gap and incline."""
    from perch_gym.tools import design

    args.gaps_mm = args.gaps_mm or list(design.DEFAULT_GAPS_MM)
    args.inclines = args.inclines or list(design.DEFAULT_INCLINES)
    args.touch_speed = design.DEFAULT_TOUCH_SPEED if args.touch_speed is None else args.touch_speed
    for gap in args.gaps_mm:
        check_option("--gaps-mm", gap, *design.GAP_RANGE_MM)
    for incline in args.inclines:
        check_option("--inclines", incline, 0.0, 180.0)
    check_option("--touch-speed", args.touch_speed, *design.TOUCH_SPEED_RANGE)
    with _progress(len(args.gaps_mm) * len(args.inclines), "design") as bar:
        points = design.study(args.gaps_mm, args.inclines, args.touch_speed, progress=bar)
    print(design.table(points))
    for path in design.write_outputs(points, Path(args.out), args.touch_speed):
        print(f"wrote {path}")
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    """Train (or resume) one SB3 run."""
    from perch_gym.train.cli import main as train_main

    return train_main(args=args)


def cmd_imitate(args: argparse.Namespace) -> int:
    """Imitate the scripted pipeline (or resume)."""
    from perch_gym.train.imitation import main as imitate_main

    return imitate_main(args=args)


def cmd_benchmark(args: argparse.Namespace) -> int:
    """Evaluate the policies at every incline and condition (exit 2 if a policy file failed)."""
    from perch_gym.baselines.benchmark.runner import main as benchmark_main

    return benchmark_main(args)


def cmd_reproduce(args: argparse.Namespace) -> int:
    """Run the paper's experiments with the scripted pipeline."""
    from perch_gym.baselines.benchmark.reproduce import main as reproduce_main

    return reproduce_main(args)


def cmd_dataset(args: argparse.Namespace) -> int:
    """Fly the scripted pipeline into a Minari dataset (exit 2 on a bad argument)."""
    from perch_gym.baselines.dataset import main as dataset_main

    return dataset_main(args)


def cmd_curves(args: argparse.Namespace) -> int:
    """Plot the learning curves of training runs."""
    from perch_gym.train.curves import plot_curves

    for run in args.runs:
        if not (Path(run) / "progress.csv").is_file():
            raise UsageError(f"{run} holds no progress.csv: not a perch-gym train or imitate run folder")
    path = plot_curves([Path(r) for r in args.runs], Path(args.out) / "curves.png")
    print(f"wrote {path}")
    return 0


def cmd_convert_normalisation(args: argparse.Namespace) -> int:
    """Write ``<stem>.vecnormalize.npz`` beside each ``.vecnormalize.pkl`` (unpickling them)."""
    from perch_gym.sb3.normalisation import convert_pickle

    for pkl in args.files:
        check_file("convert-normalisation", pkl)
    for pkl in args.files:
        print(f"wrote {convert_pickle(pkl)} (the same numbers as {pkl})")
    return 0


def _add_train_arguments(parser: argparse.ArgumentParser) -> None:
    """``perch-gym train``'s arguments, defined once in the training package."""
    from perch_gym.train.cli import build_parser as build_train_parser

    build_train_parser(parser)


def _add_benchmark_arguments(parser: argparse.ArgumentParser) -> None:
    """``perch-gym benchmark``'s arguments, defined once beside the benchmark."""
    from perch_gym.baselines.benchmark.runner import add_arguments

    add_arguments(parser)


def _plain(text: str) -> str:
    """A docstring's text for the terminal: without its reStructuredText markup."""
    import re

    return re.sub(r":\w+:`~?([^`]+)`", r"\1", text).replace("``", "")


def _command(sub: Any, name: str, **kwargs: Any) -> argparse.ArgumentParser:
    """A subcommand's parser, whose ``--help`` shows each option's default."""
    return sub.add_parser(name, formatter_class=HelpFormatter, **kwargs)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``perch-gym``."""
    parser = argparse.ArgumentParser(prog="perch-gym", description=_plain(__doc__.split("\n\n")[0]))
    sub = parser.add_subparsers(dest="command", required=True)
    _add_evaluation_commands(sub)
    _add_tool_commands(sub)
    _add_training_commands(sub)
    return parser


def _add_evaluation_commands(sub) -> None:
    """benchmark, reproduce, dataset: flying the policies and recording what happened."""
    benchmark = _command(
        sub, "benchmark", help="scripted and SB3 policies at every incline, nominal and under the gust"
    )
    _add_benchmark_arguments(benchmark)
    benchmark.set_defaults(func=cmd_benchmark)

    reproduce = _command(
        sub,
        "reproduce",
        help="the paper's experiments (Figs. 5, 6, 8, 9, 11 and its numbers) with the scripted pipeline",
    )
    from perch_gym.baselines.benchmark.reproduce import add_arguments as add_reproduce_arguments

    add_reproduce_arguments(reproduce)
    reproduce.set_defaults(func=cmd_reproduce)

    dataset = _command(sub, "dataset", help="the scripted pipeline's perches as a Minari dataset")
    from perch_gym.baselines.dataset import add_arguments as add_dataset_arguments

    add_dataset_arguments(dataset)
    dataset.set_defaults(func=cmd_dataset)


def _add_tool_commands(sub) -> None:
    """demo, perf, plan, calibrate, design, scenes: the simulator's tools."""
    demo = _command(sub, "demo", help="fly the hover/approach demo, optionally to a video")
    demo.add_argument(
        "--incline", type=float, default=0.0, help="board incline, deg (0 ceiling .. 180 ground)"
    )
    demo.add_argument("--seconds", type=float, default=6.0, help="how long to fly, s")
    demo.add_argument("--seed", type=int, default=0, help="reset seed of the episode")
    demo.add_argument("--video", default=None, help="write an MP4 here (e.g. out.mp4)")
    demo.add_argument("--width", type=int, default=640, help="video width, px")
    demo.add_argument("--height", type=int, default=480, help="video height, px")
    demo.add_argument("--out", default="out/demo", help="folder for demo.json/.md/.png")
    demo.set_defaults(func=cmd_demo)

    perf = _command(sub, "perf", help="env/sim/raw-physics throughput and MINCO planning times")
    perf.add_argument("--steps", type=int, default=5000, help="timed steps per measurement")
    perf.add_argument("--repeats", type=int, default=3, help="best of this many timings")
    perf.add_argument("--plan-repeats", type=int, default=20, help="MINCO planning repeats per case")
    perf.add_argument(
        "--training",
        action="store_true",
        help="also time training under each thread setting, idle and beside a busy core (about 6 min)",
    )
    perf.add_argument("--out", default="out/perf", help="folder for perf.json, perf.md and perf.png")
    perf.set_defaults(func=cmd_perf)

    plan = _command(sub, "plan", help="plot MINCO perching trajectories for the 90/45/135 deg planes")
    plan.add_argument("--out", default="out/plan", help="folder for the plans' plots")
    plan.set_defaults(func=cmd_plan)

    calibrate = _command(
        sub,
        "calibrate",
        help="fit ESC curve, guard gap/a0, no-load loss, pad friction to perching measurements",
    )
    calibrate.add_argument(
        "--data",
        default=None,
        help="CSV: incline_deg, perch_power_w [, t_min, t_perch, hover_throttle, hover_power_w] "
        "(default: the paper's measurements)",
    )
    calibrate.add_argument(
        "--gap-mm", type=float, default=None, help="measured guard gap h_g, mm: fit a0 instead of the gap"
    )
    calibrate.add_argument(
        "--curve-step",
        type=float,
        default=15.0,
        help="perched-power curve over 0..180 deg in these steps, deg (0: only the measured inclines)",
    )
    calibrate.add_argument("--out", default="out/calibrate", help="folder for calibration.json/.md/.png")
    calibrate.set_defaults(func=cmd_calibrate)

    design = _command(
        sub, "design", help="the guard-gap design study: power saved and clearance left, per gap and incline"
    )
    design.add_argument(
        "--gaps-mm",
        type=float,
        nargs="+",
        default=None,
        help="guard gaps h_g, mm, in [5, 50] (default: 6 to 25 mm, the calibrated 10.9 among them)",
    )
    design.add_argument(
        "--inclines",
        type=float,
        nargs="+",
        default=None,
        help="inclines, deg, in [0, 180] (default: 0 45 90 135 180)",
    )
    design.add_argument(
        "--touch-speed",
        type=float,
        default=None,
        help="normal speed of the touch test, m/s, in [0.1, 3] (default: 1.5, the env's crash limit)",
    )
    design.add_argument("--out", default="out/design", help="folder for design.json/.md/.png")
    design.set_defaults(func=cmd_design)

    scenes = _command(sub, "scenes", help="render the ceiling, wall and ground scenes to PNG")
    scenes.add_argument("--out", default="out/scenes", help="folder for the scene pictures")
    scenes.add_argument("--width", type=int, default=640, help="picture width, px")
    scenes.add_argument("--height", type=int, default=480, help="picture height, px")
    scenes.set_defaults(func=cmd_scenes)


def _add_training_commands(sub) -> None:
    """train, imitate, curves, convert-normalisation."""
    train = _command(sub, "train", help="train an SB3 policy on a perch_gym id (checkpoints, --resume)")
    _add_train_arguments(train)
    train.set_defaults(func=cmd_train)

    imitate = _command(sub, "imitate", help="DAgger from the scripted pipeline into a PPO policy (--resume)")
    from perch_gym.train.imitation import build_parser as build_imitation_parser

    build_imitation_parser(imitate)
    imitate.set_defaults(func=cmd_imitate)

    curves = _command(sub, "curves", help="plot success rate and return against steps and wall-clock")
    curves.add_argument("runs", nargs="+", help="training run folders (their progress.csv)")
    curves.add_argument("--out", default="out/curves", help="folder for curves.png")
    curves.set_defaults(func=cmd_curves)

    convert = _command(
        sub,
        "convert-normalisation",
        help="SB3 .vecnormalize.pkl files you made -> the .vecnormalize.npz perch_gym reads (unpickles them)",
    )
    convert.add_argument(
        "files", nargs="+", help="<stem>.vecnormalize.pkl files; only your own: this runs them"
    )
    convert.set_defaults(func=cmd_convert_normalisation)


EXIT_USAGE = 2  # as argparse exits on a bad argument


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``perch-gym`` console script.

    A value refused before the work starts (:class:`~perch_gym.util.validation.UsageError`)
    prints its message and exits with status 2, without a traceback; ``--out`` is
    checked for every subcommand before its work starts.
    """
    args = build_parser().parse_args(argv)
    try:
        if hasattr(args, "out"):
            check_out(args.out)  # before any work: a file, an empty path or no write access
        return args.func(args)
    except UsageError as error:
        print(f"perch-gym {args.command}: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    except RenderingUnavailable as error:  # a machine matter, not a bad argument: exit 1
        print(f"perch-gym {args.command}: error: {error}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
