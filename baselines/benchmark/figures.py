"""The benchmark's PNG figures: success and power per incline, trajectories, the gust position error."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from perch_gym.baselines.benchmark.aggregate import group_episodes
from perch_gym.baselines.benchmark.tasks import HOVER_REFERENCE
from perch_gym.util.atomic_files import save_figure_atomic


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    save_figure_atomic(fig, path)
    plt.close(fig)
    return path


def _success_panels(results: dict[str, Any], condition: str, label: str) -> tuple:
    """Two panels over the inclines, policies side by side, with ``condition``'s success on top.

    The top panel's bars are the success rate with its Wilson 95% CI. Returns the
    figure, the bottom panel, each policy's ``(name, cells by incline, bar offsets)``
    and the bar width, for the caller's own bottom bars.
    """
    plt = _pyplot()
    records = [r for r in results["records"] if r["condition"] == condition]
    policies = list(dict.fromkeys(r["policy"] for r in records))
    inclines = results["config"]["inclines"]
    x = np.arange(len(inclines))
    width = 0.8 / max(1, len(policies))
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    groups = []
    for k, policy in enumerate(policies):
        rows = {r["incline_deg"]: r for r in records if r["policy"] == policy}
        cells = [rows[float(a)] for a in inclines]
        rate = np.array([c["success_rate"] for c in cells])
        ci = np.array([c["success_ci95"] for c in cells])
        offset = x + (k - (len(policies) - 1) / 2) * width
        top.bar(offset, rate, width, yerr=[rate - ci[:, 0], ci[:, 1] - rate], capsize=3, label=policy)
        groups.append((policy, cells, offset))
    top.set_ylabel(label)
    top.set_ylim(0, 1.05)
    top.legend(fontsize=8)
    bottom.set_xticks(x, [f"{a:g}" for a in inclines])
    bottom.set_xlabel("incline (deg)")
    return fig, bottom, groups, width


def success_power_figure(results: dict[str, Any], out: Path) -> Path:
    """Grouped bars per incline, policies side by side: nominal success (Wilson 95% CI), perched power."""
    fig, bottom, groups, width = _success_panels(results, "nominal", "success rate")
    for policy, cells, offset in groups:
        power = [c["metrics"]["perched_power_w"]["mean"] for c in cells]
        bottom.bar(offset, [np.nan if p is None else p for p in power], width, label=policy)
    records = [r for r in results["records"] if r["condition"] == "nominal"]
    hover = [r["metrics"]["hover_power_w"]["mean"] for r in records if r["metrics"]["hover_power_w"]["mean"]]
    if hover:
        bottom.axhline(float(np.mean(hover)), color="k", linestyle="--", linewidth=1, label="free-air hover")
    bottom.set_ylabel("holding power (W)")
    bottom.legend(fontsize=8)
    return _save(fig, out / "success_power.png")


def trajectories_figure(results: dict[str, Any], episodes: list[dict], out: Path) -> Path:
    """Plane-frame y/z path of each policy's first nominal episode at each incline (board at z = 0)."""
    plt = _pyplot()
    cells = group_episodes(episodes)
    policies = [p["name"] for p in results["policies"]]
    inclines = results["config"]["inclines"]
    fig, axes = plt.subplots(
        max(1, len(policies)),
        len(inclines),
        figsize=(2.4 * len(inclines), 2.4 * max(1, len(policies))),
        squeeze=False,
        sharex=True,
        sharey=True,
    )
    # The axes are shared: autoscaling each of them at every line rescales all of them
    # (seconds on this grid), so the lines leave the limits alone and they are set once.
    ys, zs = [0.0], [0.0]
    for i, policy in enumerate(policies):
        for j, incline in enumerate(inclines):
            ax = axes[i, j]
            ax.axhline(0.0, color="0.4", linewidth=3)  # the board
            for e in cells.get((policy, float(incline), "nominal"), []):
                path = (e.get("result") or {}).get("path")
                if path:
                    colour = "tab:green" if e["result"]["success"] else "tab:red"
                    fixed = {"color": colour, "scalex": False, "scaley": False}
                    ax.plot(path["y_m"], path["z_m"], linewidth=1, **fixed)
                    ax.plot(path["y_m"][0], path["z_m"][0], "o", markersize=3, **fixed)
                    ys += [min(path["y_m"]), max(path["y_m"])]
                    zs += [min(path["z_m"]), max(path["z_m"])]
            if i == 0:
                ax.set_title(f"{incline:g} deg", fontsize=9)
            if j == 0:
                ax.set_ylabel(f"{policy}\nz (m)", fontsize=8)
            if i == len(policies) - 1:
                ax.set_xlabel("y (m)", fontsize=8)
    margin = 0.05 * max(max(ys) - min(ys), max(zs) - min(zs), 0.1)
    axes[0, 0].set_xlim(min(ys) - margin, max(ys) + margin)
    axes[0, 0].set_ylim(min(zs) - margin, max(zs) + margin)
    fig.suptitle("plane-frame paths (green: success, red: failure)", fontsize=10)
    return _save(fig, out / "trajectories.png")


def gust_figure(results: dict[str, Any], episodes: list[dict], out: Path) -> Path:
    """Distance from the window's mean position under the gust: each policy perched, the hover reference."""
    plt = _pyplot()
    cells = group_episodes(episodes)
    inclines = results["config"]["inclines"]
    fig, axes = plt.subplots(1, len(inclines), figsize=(2.8 * len(inclines), 2.8), squeeze=False, sharey=True)
    series = [(p["name"], "gust") for p in results["policies"]] + [(HOVER_REFERENCE, "hover")]
    for j, incline in enumerate(inclines):
        ax = axes[0, j]
        for k, (name, kind) in enumerate(series):  # one colour per series in every panel
            cell = sorted(cells.get((name, float(incline), kind), []), key=lambda e: e["task"]["index"])
            held = [e["result"] for e in cell if (e["result"] or {}).get("held")]
            if held:  # one curve: the lowest-index episode that held through the gust
                error = 1000.0 * np.asarray(held[0]["error_m"])
                times = held[0]["error_dt_s"] * np.arange(len(error))
                ax.plot(times, error, f"C{k}", label=name, linewidth=1)
        ax.set_title(f"{incline:g} deg", fontsize=9)
        ax.set_xlabel("time in gust (s)", fontsize=8)
        if j == 0:
            ax.set_ylabel("position error (mm)")
    handles = [plt.Line2D([], [], color=f"C{k}", label=name) for k, (name, _) in enumerate(series)]
    axes[0, 0].legend(handles=handles, fontsize=7)
    return _save(fig, out / "gust.png")


def mission_figure(results: dict[str, Any], out: Path) -> Path:
    """Grouped bars per incline: missions flown (Wilson 95% CI), the flown ones' energy (bootstrap CI)."""
    seconds = results["config"]["mission_seconds"]
    fig, bottom, groups, width = _success_panels(results, "mission", f"missions flown ({seconds:g} s)")
    for policy, cells, offset in groups:
        energy = [c["metrics"]["mission_energy_j"] for c in cells]
        mean = np.array([np.nan if e["mean"] is None else e["mean"] / 1000.0 for e in energy])
        spread = np.array([[0.0, 0.0] if e["ci95"] is None else e["ci95"] for e in energy]) / 1000.0
        errors = [
            np.where(np.isnan(mean), 0.0, mean - spread[:, 0]),
            np.where(np.isnan(mean), 0.0, spread[:, 1] - mean),
        ]
        bottom.bar(offset, mean, width, yerr=np.clip(errors, 0.0, None), capsize=3, label=policy)
    bottom.set_ylabel("mission energy (kJ)")
    return _save(fig, out / "mission.png")


def write_figures(results: dict[str, Any], episodes: list[dict], out: Path) -> list[Path]:
    """Every figure this run has data for."""
    if not results["policies"]:
        return []
    paths = [success_power_figure(results, out), trajectories_figure(results, episodes, out)]
    if results["config"]["wind"]:
        paths.append(gust_figure(results, episodes, out))
    if results["config"]["mission"]:
        paths.append(mission_figure(results, out))
    return paths
