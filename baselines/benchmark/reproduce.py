"""``perch-gym reproduce``: the paper's experiments with the scripted pipeline, figure by figure.

Each experiment is the simulated counterpart of one of the paper's (Zou et
al., "Perch a quadrotor on planes by the ceiling effect", Sec. IV-V):

- Fig. 5: perching trajectories to the 90, 45 and 135 deg planes;
- Fig. 6: the roll command and its feedback while perching on the wall;
- Fig. 8: position, throttle and power during the throttle search on the ceiling;
- Fig. 9: power per state (hovering, perched at 0/45/90 deg, rotors off beyond);
- Fig. 11: position error under the 5 m/s gust, hovering against perched;

plus a table of the paper's numbers beside the simulated ones. Every episode
is one nominal demonstration (no domain randomisation, seed ``--seed``), as
the paper shows one flight per figure; success rates over randomised
episodes are the benchmark's job (``perch-gym benchmark --policies scripted``).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from perch_gym.baselines.benchmark import gust
from perch_gym.baselines.benchmark.flights import hover_gust_episode, nominal_episode, perched_gust_episode
from perch_gym.baselines.benchmark.metrics import perched_power_w, tilt_time_s, time_to_perch_s
from perch_gym.baselines.benchmark.tasks import SCRIPTED_SOURCE
from perch_gym.cli_checks import check_seed
from perch_gym.control.cascade import plane_roll_pitch
from perch_gym.envs.episode_wind import INTENSITY_RANGE, LENGTH_RANGE_M
from perch_gym.params import TurbulenceParams
from perch_gym.util.atomic_files import (
    markdown_table,
    save_figure_atomic,
    write_json_atomic,
    write_text_atomic,
)
from perch_gym.util.validation import UsageError, check_option

INCLINES_DEG = (0.0, 45.0, 90.0, 135.0, 180.0)
# The paper's figures (Sec. V; docs/physics.md, "The paper's numbers the model is held to").
PAPER = {
    "hover_power_w": 517.0,
    "perch_power_w": {0.0: 340.0, 45.0: 394.0, 90.0: 348.0},
    "saving": {0.0: 0.35, 45.0: 0.24, 90.0: 0.33},
    "rotors_off_deg": (135.0, 180.0),
    "t_min_ceiling": 0.29,
    "t_perch_ceiling": 0.34,
    "tilt_time_s": 2.0,
    "gust_rmse_m": {"hovering": 0.06, "perched": 0.003},
}


def demonstration(incline_deg: float, seed: int) -> dict[str, Any]:
    """One nominal scripted episode at ``incline_deg``: its trace and its figures of merit."""
    trace, policy, env = nominal_episode(SCRIPTED_SOURCE, seed, incline_deg)
    info = trace.final_info
    a = {name: series[1:] for name, series in trace.arrays().items() if name != "compute_s"}  # the steps
    rows = [
        {
            "time_s": float(a["time_s"][k]),
            "position": a["position"][k],
            "body_z": a["body_z"][k],
            "roll_feedback_rad": plane_roll_pitch(a["body_z"][k])[0],
            "roll_command_rad": d.get("roll_command_rad", math.nan),
            "power_w": float(a["power_w"][k]),
            "perched": bool(a["perched"][k]),
            "phase": d["phase"],
            "throttle": d.get("throttle", math.nan),
        }
        for k, d in enumerate(policy.diagnostics)
    ]
    t, perched, power = a["time_s"], a["perched"], a["power_w"]
    return {
        "incline_deg": incline_deg,
        "success": bool(info["is_success"]),
        "crashed": bool(info["crashed"]),
        "hover_power_w": float(info["hover_power_w"]),
        "holding_power_w": perched_power_w(t, power, perched),
        "time_to_perch_s": time_to_perch_s(t, perched),
        "tilt_time_s": tilt_time_s(t, a["body_z"], env.config.perch_tilt_deg),
        "t_min": policy.throttle.t_min,
        "t_perch": policy.throttle.t_perch,
        "throttle_phase": policy.throttle.phase,
        "rows": rows,
    }


def gust_experiment(
    seed: int, seconds: float, turbulence: TurbulenceParams | None = gust.FAN_TURBULENCE
) -> dict[str, Any]:
    """The paper's fan on the ceiling perch and on the hovering vehicle (Fig. 11); None: a steady gust."""
    perched = perched_gust_episode(SCRIPTED_SOURCE, seed, seconds, turbulence=turbulence)
    hovering = hover_gust_episode(seed, seconds, turbulence=turbulence)
    for result in (perched, hovering):
        result.pop("compute_s")
    described = None
    if turbulence is not None:
        source = "fan jet at 1 m" if turbulence == gust.FAN_TURBULENCE else "Dryden"
        described = {"source": source, "intensity": turbulence.intensity, "length_m": turbulence.length_m}
    return {"perched": perched, "hovering": hovering, "seconds": seconds, "turbulence": described}


def paper_table(demos: dict[float, dict[str, Any]], gusts: dict[str, Any]) -> list[list[Any]]:
    """Rows (experiment, paper, simulated) of the comparison table."""

    def watts(value: float | None) -> str:
        return "-" if value is None else f"{value:.0f} W"

    rows: list[list[Any]] = []
    hover = demos[0.0]["hover_power_w"]
    rows.append(["free-air hover power", f"{PAPER['hover_power_w']:.0f} W", watts(hover)])
    for incline in (0.0, 45.0, 90.0):
        d = demos[incline]
        held = d["holding_power_w"]
        saving = "-" if held is None else f"{1.0 - held / d['hover_power_w']:.0%}"
        rows.append(
            [
                f"perch power at {incline:.0f} deg (saving)",
                f"{PAPER['perch_power_w'][incline]:.0f} W ({PAPER['saving'][incline]:.0%})",
                f"{watts(held)} ({saving})" + ("" if d["success"] else ", not perched"),
            ]
        )
    for incline in PAPER["rotors_off_deg"]:
        d = demos[incline]
        state = "rotors off" if d["throttle_phase"] == "rotors_off" else f"held at T = {d['t_perch']}"
        rows.append(
            [f"perch at {incline:.0f} deg", "rotors off, ~0 W", f"{state}, {watts(d['holding_power_w'])}"]
        )
    ceiling = demos[0.0]
    t_min = "-" if ceiling["t_min"] is None else f"{ceiling['t_min']:.3f}"
    t_perch = "-" if ceiling["t_perch"] is None else f"{ceiling['t_perch']:.3f}"
    rows.append(
        [
            "throttle search at 0 deg: T_min, T_perch",
            f"{PAPER['t_min_ceiling']}, {PAPER['t_perch_ceiling']}",
            f"{t_min}, {t_perch}",
        ]
    )
    tilts = [d["tilt_time_s"] for d in demos.values() if d["tilt_time_s"] is not None]
    rows.append(["tilt to the target angle", "< 2 s", f"{max(tilts):.2f} s at most" if tilts else "-"])

    def mm(result: dict[str, Any]) -> str:
        return "-" if result["rmse_m"] is None else f"{1000 * result['rmse_m']:.3g} mm"

    turbulence = gusts.get("turbulence")
    with_turbulence = (
        f" ({turbulence.get('source', 'Dryden')}: sigma_u/V {turbulence['intensity']:.3g}, "
        f"L_u {turbulence['length_m']:.3g} m)"
        if turbulence
        else " steady"
    )
    rows.append(
        [
            f"gust 5 m/s{with_turbulence} for {gusts['seconds']:.0f} s: RMSE hovering, perched",
            "60 mm, 3 mm",
            f"{mm(gusts['hovering'])}, {mm(gusts['perched'])}",
        ]
    )
    return rows


def _figures(demos: dict[float, dict[str, Any]], gusts: dict[str, Any], out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    # Fig. 5: plane-frame paths, with body +z drawn every 0.2 s.
    fig, axes = plt.subplots(1, 3, figsize=(12, 4))
    for ax, incline in zip(axes, (90.0, 45.0, 135.0)):
        rows = demos[incline]["rows"]
        p = np.array([r["position"] for r in rows])
        z = np.array([r["body_z"] for r in rows])
        ax.plot(p[:, 1], p[:, 2], lw=1.5)
        for k in range(0, len(rows), 20):
            ax.arrow(p[k, 1], p[k, 2], 0.06 * z[k, 1], 0.06 * z[k, 2], head_width=0.01, color="C1")
        ax.axhline(0.0, color="k", lw=2)
        ax.set(title=f"{incline:.0f} deg", xlabel="plane y (m, down the slope)", ylabel="plane z (m)")
        ax.set_aspect("equal")
    fig.suptitle("Fig. 5 (simulated): perching trajectories, body +z in orange")
    fig.tight_layout()
    written.append(save_figure_atomic(fig, out / "fig5_trajectories.png"))
    plt.close(fig)
    # Fig. 6: roll command and feedback on the wall.
    rows = demos[90.0]["rows"]
    t = np.array([r["time_s"] for r in rows])
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(t, np.degrees([r["roll_command_rad"] for r in rows]), label="command")
    ax.plot(t, np.degrees([r["roll_feedback_rad"] for r in rows]), label="feedback")
    ax.set(
        xlabel="time (s)", ylabel="roll to the plane (deg)", title="Fig. 6 (simulated): perching on the wall"
    )
    ax.legend()
    fig.tight_layout()
    written.append(save_figure_atomic(fig, out / "fig6_wall_roll.png"))
    plt.close(fig)
    # Fig. 8: the throttle search on the ceiling, from the first touch.
    rows = [r for r in demos[0.0]["rows"] if r["phase"] == "throttle"]
    t = np.array([r["time_s"] for r in rows])
    held_z = rows[-1]["position"][2]
    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    axes[0].plot(t, 1000 * (np.array([r["position"][2] for r in rows]) - held_z))
    axes[0].set_ylabel("plane z from the hold (mm)")
    axes[1].plot(t, [r["throttle"] for r in rows])
    axes[1].set_ylabel("throttle")
    axes[2].plot(t, [r["power_w"] for r in rows])
    axes[2].set(ylabel="power (W)", xlabel="time (s)")
    axes[0].set_title("Fig. 8 (simulated): throttle search on the ceiling")
    fig.tight_layout()
    written.append(save_figure_atomic(fig, out / "fig8_throttle_search.png"))
    plt.close(fig)
    # Fig. 9: power per state, beside the paper's.
    labels = ["hover"] + [f"{a:.0f} deg" for a in INCLINES_DEG]
    sim = [demos[0.0]["hover_power_w"]] + [demos[a]["holding_power_w"] or 0.0 for a in INCLINES_DEG]
    paper = [PAPER["hover_power_w"]] + [PAPER["perch_power_w"].get(a, 0.0) for a in INCLINES_DEG]
    x = np.arange(len(labels))
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.bar(x - 0.2, paper, 0.4, label="paper")
    ax.bar(x + 0.2, sim, 0.4, label="simulated")
    ax.set_xticks(x, labels)
    ax.set(ylabel="power (W)", title="Fig. 9 (simulated): power per state")
    ax.legend()
    fig.tight_layout()
    written.append(save_figure_atomic(fig, out / "fig9_power.png"))
    plt.close(fig)
    # Fig. 11: gust position error.
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for name in ("hovering", "perched"):
        result = gusts[name]
        error = 1000 * np.array(result["error_m"])
        ax.plot(np.arange(error.size) * result["error_dt_s"], error, label=name)
    ax.set(xlabel="time in the gust (s)", ylabel="position error (mm)", yscale="symlog")
    ax.set_title("Fig. 11 (simulated): 5 m/s gust")
    ax.legend()
    fig.tight_layout()
    written.append(save_figure_atomic(fig, out / "fig11_gust.png"))
    plt.close(fig)
    return written


def run(
    out: Path,
    seed: int = 0,
    gust_seconds: float = gust.GUST_SECONDS,
    gust_turbulence: TurbulenceParams | None = gust.FAN_TURBULENCE,
) -> dict[str, Any]:
    """Run every experiment, write reproduce.json/.md and the figures under ``out``; the results.

    ``gust_turbulence``: the Dryden turbulence about the gust's mean (the fan jet's at 1 m by
    default; None: a steady gust).
    """
    began = time.perf_counter()
    demos = {incline: demonstration(incline, seed) for incline in INCLINES_DEG}
    gusts = gust_experiment(seed, gust_seconds, gust_turbulence)
    table = paper_table(demos, gusts)
    out.mkdir(parents=True, exist_ok=True)
    figures = _figures(demos, gusts, out)
    summary = {
        "seed": seed,
        "wall_clock_s": time.perf_counter() - began,
        "paper": {
            k: (v if not isinstance(v, dict) else {str(a): b for a, b in v.items()}) for k, v in PAPER.items()
        },
        "demonstrations": {f"{a:.0f}": {k: v for k, v in d.items() if k != "rows"} for a, d in demos.items()},
        "gust": gusts,
        "table": table,
    }
    write_json_atomic(out / "reproduce.json", summary)
    lines = [
        "# The paper's experiments, simulated",
        "",
        f"Scripted pipeline, one nominal episode per incline (seed {seed}); "
        f"{summary['wall_clock_s']:.0f} s wall clock.",
        "",
        markdown_table(["experiment", "paper", "simulated"], table),
    ]
    lines += [f"![{p.stem}]({p.name})" for p in figures]
    write_text_atomic(out / "reproduce.md", "\n".join(lines) + "\n")
    summary["files"] = [str(out / "reproduce.json"), str(out / "reproduce.md")] + [str(p) for p in figures]
    return summary


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``perch-gym reproduce``'s arguments."""
    parser.add_argument(
        "--out", default="out/reproduce", help="folder for reproduce.json/.md and the figures"
    )
    parser.add_argument("--seed", type=int, default=0, help="reset seed of every demonstration")
    parser.add_argument(
        "--gust-seconds", type=float, default=gust.GUST_SECONDS, help="gust window, s (paper: 25)"
    )
    parser.add_argument(
        "--gust-turbulence",
        type=float,
        nargs=2,
        metavar=("INTENSITY", "LENGTH_M"),
        default=None,
        help="Dryden turbulence about the gust: sigma_u / 5 m/s in [0, 1] and L_u in [0.1, 1000] m "
        "(default: the fan jet's at 1 m)",
    )
    parser.add_argument(
        "--steady-gust",
        action="store_true",
        help="a steady, uniform gust instead of the fan jet's turbulence",
    )


def main(args: argparse.Namespace) -> int:
    """Entry point of ``perch-gym reproduce``."""
    check_seed(args.seed)
    check_option("--gust-seconds", args.gust_seconds, 1.0, 120.0)
    if args.steady_gust and args.gust_turbulence is not None:
        raise UsageError("--steady-gust and --gust-turbulence exclude each other: give one")
    turbulence = None if args.steady_gust else gust.FAN_TURBULENCE
    if args.gust_turbulence is not None:
        intensity, length = args.gust_turbulence
        turbulence = dataclasses.replace(
            TurbulenceParams(),
            intensity=check_option("--gust-turbulence INTENSITY", intensity, *INTENSITY_RANGE),
            length_m=check_option("--gust-turbulence LENGTH_M", length, *LENGTH_RANGE_M),
        )
    summary = run(Path(args.out), args.seed, args.gust_seconds, turbulence)
    print(markdown_table(["experiment", "paper", "simulated"], summary["table"]))
    for path in summary["files"]:
        print(f"wrote {path}")
    return 0
