"""Learning curves of training runs: success rate and return against env steps and wall-clock."""

from __future__ import annotations

import csv
from pathlib import Path

from perch_gym.util.atomic_files import save_figure_atomic


def read_progress(run: Path) -> dict[str, list[float]]:
    """The columns of a run's ``progress.csv`` (see ``progress.PROGRESS_COLUMNS``)."""
    with (Path(run) / "progress.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    if not rows:
        raise ValueError(f"{run}/progress.csv has no evaluations yet")
    return {key: [float(row[key]) for row in rows] for key in rows[0]}


def plot_curves(runs: list[Path], path: Path) -> Path:
    """One PNG: success and mean return of every run, against steps and against wall-clock minutes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharey="row")
    for run in runs:
        data, label = read_progress(run), Path(run).name
        minutes = [s / 60 for s in data["wall_clock_s"]]
        for col, x in enumerate((data["timesteps"], minutes)):
            axes[0, col].plot(x, [100 * v for v in data["success_rate"]], marker=".", label=label)
            axes[1, col].plot(x, data["mean_return"], marker=".", label=label)
    axes[0, 0].set_ylabel("evaluation success, %")
    axes[1, 0].set_ylabel("evaluation mean return")
    axes[1, 0].set_xlabel("env steps")
    axes[1, 1].set_xlabel("wall-clock, min")
    axes[0, 0].legend(fontsize=8)
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    saved = save_figure_atomic(fig, Path(path))
    plt.close(fig)
    return saved
