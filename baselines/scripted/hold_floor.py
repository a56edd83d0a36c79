"""Measure how far below the pipeline's hold the collective can go before the perch is lost.

The pipeline's throttle search lowers the thrust step by step once perched
and settles with a margin above the point where the pads begin to slip. This
study flies the pipeline on the nominal vehicle until ``--hold-from`` seconds
(its search done), keeps the collective it holds there, and then flies that
collective times each ``--fractions`` value with zero body rates for
``--test-seconds``. A fraction holds when the vehicle is still perched at the
end and was perched throughout the last ``--test-seconds - 2`` seconds; its
mean power over those seconds is the hold's power. The lowest fraction that
holds bounds how much a learned hold could save over the pipeline's.

Usage (from the repository root)::

    python baselines/scripted/hold_floor.py --inclines 0 45 90

Prints a Markdown table: each incline and fraction, the power, the share of
the measured seconds perched, and whether it held.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

import perch_gym  # noqa: F401  (registers the ids)
from perch_gym.baselines.scripted import ScriptedPerchPolicy
from perch_gym.cli_checks import check_seed
from perch_gym.util.validation import UsageError, check_option

SETTLE_S = 2.0  # s after the change of collective before the power is measured


@dataclass(frozen=True)
class Hold:
    """One flight's hold: the collective flown, its mean power, and whether the perch held."""

    collective: float
    power_w: float
    perched_share: float
    held: bool


def fly(incline_deg: float, fraction: float | None, hold_from: float, test_seconds: float, seed: int) -> Hold:
    """The pipeline to ``hold_from`` s, then ``fraction`` of its held collective (None: the pipeline on)."""
    env = gym.make(
        "perch_gym/Perch-v0",
        incline_deg=incline_deg,
        action_type="rates",
        randomize=False,
        max_episode_seconds=hold_from + test_seconds + 1.0,
    )
    pilot = ScriptedPerchPolicy(env)
    obs, _ = env.reset(seed=seed)
    dt = env.unwrapped.config.control_dt
    steps_before, steps_after, settle = round(hold_from / dt), round(test_seconds / dt), round(SETTLE_S / dt)
    held_action, powers, perched, info = None, [], [], {"perched": False}
    for step in range(steps_before + steps_after):
        action, _ = pilot.predict(obs)
        if step >= steps_before:
            held_action = np.asarray(action, dtype=np.float32) if held_action is None else held_action
            if fraction is not None:
                action = np.array([held_action[0] * fraction, 0.0, 0.0, 0.0], dtype=np.float32)
        obs, _, terminated, truncated, info = env.step(action)
        if step >= steps_before + settle:
            powers.append(float(info["power_w"]))
            perched.append(bool(info["perched"]))
        if terminated or truncated:
            break
    env.close()
    if held_action is None:
        raise RuntimeError(
            f"the pipeline's episode at {incline_deg:g} deg ended before --hold-from {hold_from:g} s"
        )
    flown = 1.0 if fraction is None else fraction
    complete = len(perched) == steps_after - settle
    share = float(np.mean(perched)) if perched else 0.0
    power = float(np.mean(powers)) if powers else float("nan")
    held = complete and share == 1.0 and bool(info["perched"])
    return Hold(float(held_action[0]) * flown, power, share, held)


def main(argv: list[str] | None = None) -> None:
    """Fly each incline's pipeline hold and each fraction of it; print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--inclines", type=float, nargs="+", default=[0.0, 45.0, 90.0], help="board inclines, deg"
    )
    parser.add_argument(
        "--fractions",
        type=float,
        nargs="+",
        default=[0.95, 0.9, 0.85, 0.8, 0.7],
        help="shares of the pipeline's held collective to fly",
    )
    parser.add_argument("--hold-from", type=float, default=12.0, help="s the pipeline flies first")
    parser.add_argument("--test-seconds", type=float, default=6.0, help="s each collective is flown")
    parser.add_argument("--seed", type=int, default=0, help="the episode's reset seed")
    args = parser.parse_args(argv)
    try:  # every value checked before the first flight
        for incline in args.inclines:
            check_option("--inclines", incline, 0.0, 180.0)
        for fraction in args.fractions:
            check_option("--fractions", fraction, 0.0, 1.5)
        check_option("--hold-from", args.hold_from, 5.0, 60.0)
        check_option("--test-seconds", args.test_seconds, SETTLE_S + 1.0, 60.0)
        check_seed(args.seed)
    except UsageError as error:
        parser.error(str(error))
    print("| incline (deg) | collective | of the pipeline's | power (W) | perched | held |")
    print("|---|---|---|---|---|---|")
    for incline in args.inclines:
        for fraction in [None, *args.fractions]:
            hold = fly(incline, fraction, args.hold_from, args.test_seconds, args.seed)
            label = "the pipeline" if fraction is None else f"{fraction:.2f}"
            power = "-" if np.isnan(hold.power_w) else f"{hold.power_w:.1f}"  # fell before the measure
            print(
                f"| {incline:g} | {hold.collective:.3f} | {label} | {power} | "
                f"{hold.perched_share:.0%} | {'yes' if hold.held else 'no'} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
