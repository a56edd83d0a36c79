"""Statistics of evaluation results: Wilson intervals and rliable's aggregates, in numpy.

The aggregates follow rliable (Agarwal et al., "Deep Reinforcement Learning at
the Edge of the Statistical Precipice", NeurIPS 2021; github.com/google-research/rliable,
``rliable/metrics.py`` and ``rliable/library.py``): the interquartile mean
(IQM) is the 25 %-trimmed mean of all scores pooled (``aggregate_iqm``), the
probability of improvement is P(X > Y) + P(X = Y) / 2 per task averaged over
tasks (``probability_of_improvement``, the Mann-Whitney U statistic over
runs), and confidence intervals come from a stratified bootstrap that
resamples runs with replacement within each task (``StratifiedBootstrap``)
and takes percentiles. rliable itself is not a dependency: 1.2.0 imports
``arch``, whose 7.2.0 fails to import under pandas 3.

Scores are ``(runs, tasks)`` arrays: here one row per episode index and one
column per incline.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

BOOTSTRAP_REPS = 2000  # rliable's default is 50 000; 2 000 keeps the 2.5/97.5 percentiles within ~1 %


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of a success rate (Wilson 1927); (0, 1) when ``n`` is 0."""
    if n < 0 or not 0 <= successes <= n:
        raise ValueError(f"successes must be in [0, n] and n >= 0, got successes={successes}, n={n}")
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def iqm(scores: np.ndarray) -> float:
    """Interquartile mean of all scores pooled: the mean of the middle 50 % (rliable ``aggregate_iqm``).

    Like ``scipy.stats.trim_mean(scores, 0.25, axis=None)``: ``int(0.25 n)``
    values are cut from each end of the sorted scores.
    """
    flat = np.sort(np.asarray(scores, dtype=float).ravel())
    if flat.size == 0:
        raise ValueError("scores must hold at least one value")
    cut = int(0.25 * flat.size)
    return float(np.mean(flat[cut : flat.size - cut]))


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> float | np.ndarray:
    """P(X > Y) + P(X = Y) / 2 over runs, per task, averaged over tasks (rliable's definition).

    Args:
        x: scores ``(runs_x, tasks)``, or ``(..., runs_x, tasks)`` for many score sets at once
            (a bootstrap's replicates).
        y: scores ``(runs_y, tasks)`` on the same tasks (same leading axes as ``x``).

    Returns a float for 2-D scores, else an array over the leading axes.

    """
    x, y = np.atleast_2d(np.asarray(x, dtype=float)), np.atleast_2d(np.asarray(y, dtype=float))
    if x.shape[-1] != y.shape[-1]:
        raise ValueError(f"x and y must have the same tasks (columns), got {x.shape} and {y.shape}")
    a, b = x[..., :, None, :], y[..., None, :, :]  # every (run of x, run of y) pair, per task
    per_task = np.mean((a > b) + 0.5 * (a == b), axis=(-3, -2))
    value = np.mean(per_task, axis=-1)
    return float(value) if np.ndim(value) == 0 else value


def stratified_bootstrap_ci(
    statistic: Callable[..., float],
    *score_sets: np.ndarray,
    reps: int = BOOTSTRAP_REPS,
    seed: int = 0,
    level: float = 0.95,
    vectorised: bool = False,
) -> tuple[float, float]:
    """Percentile interval of ``statistic(*score_sets)`` under rliable's stratified bootstrap.

    Each score set (``(runs, tasks)``) has its runs resampled with
    replacement within every task independently; ``seed`` fixes the draws so
    that the interval is reproducible. ``vectorised``: ``statistic`` takes the
    ``(reps, runs, tasks)`` resamples at once and returns ``reps`` values (as
    :func:`probability_of_improvement` does), the same interval in one call.
    """
    rng = np.random.default_rng(seed)
    sets = [np.atleast_2d(np.asarray(s, dtype=float)) for s in score_sets]
    # All replicates drawn at once, one row index per (replicate, run, task) cell; the
    # statistic then sees one (runs, tasks) resample of every set per replicate.
    resamples = [s[rng.integers(0, s.shape[0], size=(reps, *s.shape)), np.arange(s.shape[1])] for s in sets]
    if vectorised:
        values = np.asarray(statistic(*resamples), dtype=float)
    else:
        values = np.array([statistic(*(r[rep] for r in resamples)) for rep in range(reps)])
    tail = 100.0 * (1.0 - level) / 2.0
    low, high = np.percentile(values, [tail, 100.0 - tail])
    return float(low), float(high)
