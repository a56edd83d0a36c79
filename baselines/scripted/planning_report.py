"""Plots and a timing benchmark for the perching-trajectory planner.

The three cases are the paper's examples (Fig. 3): a 90 deg wall (case a), a
45 deg slope (case b) and a 135 deg slope (case c), each from a hover 1 m in
front of the plane. Used by the ``perch-gym plan`` and ``perch-gym perf``
commands.
"""

from __future__ import annotations

import pathlib
import statistics
import time
from typing import Any

import numpy as np

from perch_gym.baselines.scripted import flatness
from perch_gym.baselines.scripted.perch_planner import PerchPlan, PerchPlanner, PlannerConfig
from perch_gym.baselines.scripted.perch_problem import PerchProblem

PAPER_INCLINES_DEG = (90.0, 45.0, 135.0)
# Size of the start perturbation for warm-started re-plans, m (per axis).
_WARM_PERTURBATION_M = 0.02


def paper_problems(mass_kg: float | None = None) -> dict[str, PerchProblem]:
    """Return the paper's three example problems, keyed ``"wall_90"``, ``"slope_45"``, ``"slope_135"``.

    Args:
        mass_kg: vehicle mass, kg; None = the MJCF's nominal mass.

    """
    names = ("wall_90", "slope_45", "slope_135")
    return {
        name: PerchProblem(incline_deg=inc, mass_kg=mass_kg) for name, inc in zip(names, PAPER_INCLINES_DEG)
    }


def _time_ms(
    planner: PerchPlanner, start: np.ndarray | None, warm: PerchPlan | None
) -> tuple[float, PerchPlan]:
    began = time.perf_counter()
    plan = planner.plan(start=start, warm_start=warm)
    return 1e3 * (time.perf_counter() - began), plan


def _summary(samples: list[float]) -> dict[str, float]:
    return {"median_ms": statistics.median(samples), "max_ms": max(samples)}


def planning_timings(
    repeats: int = 20,
    mass_kg: float | None = None,
    config: PlannerConfig | None = None,
    seed: int = 0,
) -> dict[str, dict[str, dict[str, float]]]:
    """Wall-clock planning time for the paper's three cases, cold and warm.

    Cold: from the straight-line initial guess. Warm: re-plan from a start
    perturbed by up to 2 cm per axis, seeded with the previous solution (the
    nominal cold plan). Times cover ``PerchPlanner.plan`` (planner built once per case).

    Args:
        repeats: plans per case and mode (>= 1).
        mass_kg: vehicle mass, kg; None = the MJCF's nominal mass.
        config: planner settings (default :class:`PlannerConfig`).
        seed: seed of the start perturbations.

    Returns:
        ``{case: {"cold": {"median_ms", "max_ms"}, "warm": {...},
        "iterations": {"cold_median", "warm_median"}}}``.

    """
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats!r}")
    rng = np.random.default_rng(seed)
    report: dict[str, dict[str, dict[str, float]]] = {}
    for name, problem in paper_problems(mass_kg).items():
        planner = PerchPlanner(problem, config)
        nominal = planner.plan()
        cold, warm, cold_it, warm_it = [], [], [], []
        for _ in range(repeats):
            elapsed, plan = _time_ms(planner, None, None)
            cold.append(elapsed)
            cold_it.append(plan.iterations)
            start = problem.start_position() + rng.uniform(-1.0, 1.0, 3) * _WARM_PERTURBATION_M
            elapsed, plan = _time_ms(planner, start, nominal)
            warm.append(elapsed)
            warm_it.append(plan.iterations)
        report[name] = {
            "cold": _summary(cold),
            "warm": _summary(warm),
            "iterations": {
                "cold_median": float(statistics.median(cold_it)),
                "warm_median": float(statistics.median(warm_it)),
            },
        }
    return report


def tilt_angle_deg(quaternion: np.ndarray) -> np.ndarray:
    """Angle between body +z and world +z, deg (0 level, 180 upside down)."""
    z_body = flatness.quaternion_to_rotation(quaternion)[..., :, 2]
    return np.degrees(np.arccos(np.clip(z_body[..., 2], -1.0, 1.0)))


def _plot_plan(plan: PerchPlan, title: str, path: pathlib.Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    times = np.linspace(0.0, plan.duration, 400)
    ref = plan.sample(times)
    limits = plan.problem.limits
    fig, axes = plt.subplots(4, 1, figsize=(7.0, 9.0), sharex=True)
    for k, label in enumerate("xyz"):
        axes[0].plot(times, ref.p[:, k], label=label)
        axes[1].plot(times, ref.v[:, k], label=label)
    axes[1].plot(times, np.linalg.norm(ref.v, axis=1), "k--", label="|v|")
    axes[1].axhline(limits.max_speed_m_s, color="r", lw=0.8, ls=":")
    axes[2].plot(times, ref.thrust, label="thrust (signed)")
    bound = plan.problem.max_thrust()
    for level in (bound, -bound, limits.min_thrust_m_s2, -limits.min_thrust_m_s2):
        axes[2].axhline(level, color="r", lw=0.8, ls=":")
    axes[3].plot(times, tilt_angle_deg(ref.quaternion), label="tilt")
    axes[3].axhline(plan.problem.incline_deg, color="g", lw=0.8, ls="--", label="target")
    ylabels = ("position (m)", "velocity (m/s)", "thrust / mass (m/s^2)", "tilt (deg)")
    for axis, ylabel in zip(axes, ylabels):
        axis.set_ylabel(ylabel)
        axis.grid(True, alpha=0.3)
        axis.legend(loc="best", fontsize="small")
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write_case_plots(
    out_dir: str | pathlib.Path, mass_kg: float | None = None, config: PlannerConfig | None = None
) -> list[pathlib.Path]:
    """One PNG per paper case: position, velocity, thrust and tilt against time.

    Args:
        out_dir: output folder (created if missing).
        mass_kg: vehicle mass, kg; None = the MJCF's nominal mass.
        config: planner settings.

    Returns:
        The written paths, ``plan_<case>.png``.

    """
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, problem in paper_problems(mass_kg).items():
        plan = PerchPlanner(problem, config).plan()
        title = (
            f"{name}: incline {problem.incline_deg:.0f} deg, case ({problem.case}), "
            f"T = {plan.duration:.2f} s, solve {1e3 * plan.solve_time_s:.1f} ms"
        )
        path = out / f"plan_{name}.png"
        _plot_plan(plan, title, path)
        paths.append(path)
    return paths


def mpc_timings(
    inclines: tuple[float, ...] = (0.0, 45.0, 90.0, 135.0, 180.0), seed: int = 0
) -> dict[str, Any]:
    """Per-cycle solve times of the perching MPC in closed loop: nominal scripted perches at ``inclines``.

    Every cycle's wall time (bounds update + OSQP solve) from the policy's
    diagnostics, pooled over the episodes.

    Returns:
        ``{"cycles", "median_ms", "p99_ms", "max_ms", "infeasible_cycles"}``.

    """
    from perch_gym.baselines.benchmark.flights import nominal_episode
    from perch_gym.baselines.benchmark.tasks import SCRIPTED_SOURCE

    times, infeasible = [], 0
    for incline in inclines:
        _, policy, _ = nominal_episode(SCRIPTED_SOURCE, seed, incline)
        cycles = [d for d in policy.diagnostics if "mpc_solve_time_s" in d]
        times += [d["mpc_solve_time_s"] for d in cycles]
        infeasible += sum(not d["mpc_feasible"] for d in cycles)
    ms = 1000.0 * np.asarray(times)
    return {
        "cycles": int(ms.size),
        "median_ms": float(np.median(ms)),
        "p99_ms": float(np.percentile(ms, 99)),
        "max_ms": float(ms.max()),
        "infeasible_cycles": int(infeasible),
    }
