"""From per-episode results to the benchmark's records, cross-incline aggregates and matrices.

A record is one policy x incline x condition cell: its success rate with the
95 % Wilson interval and the mean (with count and standard deviation) of
every per-episode metric over the episodes where it is defined. The
aggregates across inclines follow rliable (:mod:`perch_gym.util.stats`), with
each episode's success (0 or 1) as the score, episodes as runs and inclines
as tasks. An episode whose policy raised counts as a failure.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np

from perch_gym.util.stats import (
    iqm,
    probability_of_improvement,
    stratified_bootstrap_ci,
    wilson_interval,
)

NOMINAL_METRICS = (
    "time_to_perch_s",
    "tilt_time_s",
    "impact_speed_m_s",
    "perched_power_w",
    "hover_power_w",
    "power_saving",
    "energy_to_perch_plus_2s_j",
    "compute_ms_per_step",
)
GUST_METRICS = ("perched_rmse_m", "hover_rmse_m", "compute_ms_per_step")
MISSION_METRICS = (
    "mission_energy_j",
    "failed_energy_j",
    "time_to_perch_s",
    "perched_power_w",
    "hover_power_w",
    "compute_ms_per_step",
)
MISSION_REFERENCE = "scripted"  # the paper's pipeline: the mission's energies are compared with its
TIMING_METRICS = ("compute_ms_per_step",)  # wall clock: the only values that differ between equal runs


def summary(values: list[float | None]) -> dict[str, Any]:
    """Mean, standard deviation and count of the defined (not None) values; mean None if there are none."""
    defined = np.array([v for v in values if v is not None], dtype=float)
    if defined.size == 0:
        return {"mean": None, "std": None, "n": 0}
    return {"mean": float(defined.mean()), "std": float(defined.std()), "n": int(defined.size)}


def _success(episode: dict[str, Any]) -> bool:
    result = episode.get("result")
    if result is None:
        return False
    return bool(result["held"]) if episode["task"]["kind"] == "gust" else bool(result["success"])


def cell_record(
    policy: str, incline: float, condition: str, episodes: list[dict], hover: list[dict] | None = None
) -> dict[str, Any]:
    """The record of one cell from its episodes (``{"task", "result", "error"}`` dicts, by index).

    Gust cells count as a success an episode that perched and held through
    the whole gust; ``hover`` are the hovering references at the same
    incline, whose RMSE sits beside the perched one.
    """
    episodes = sorted(episodes, key=lambda e: e["task"]["index"])
    results = [e["result"] for e in episodes if e.get("result") is not None]
    n, successes = len(episodes), sum(_success(e) for e in episodes)
    low, high = wilson_interval(successes, n)
    record: dict[str, Any] = {
        "policy": policy,
        "incline_deg": float(incline),
        "condition": condition,
        "episodes": n,
        "seeds": [e["task"]["seed"] for e in episodes],
        "successes": successes,
        "success_rate": successes / n if n else 0.0,
        "success_ci95": [low, high],
        "errors": sorted({e["error"] for e in episodes if e.get("error")}),
    }
    if condition == "gust":
        record["perched_rate"] = sum(bool(r["perched"]) for r in results) / n if n else 0.0
        hover_results = [h["result"] for h in hover or [] if h.get("result") is not None]
        metrics = {
            "perched_rmse_m": summary([r["rmse_m"] for r in results]),
            "hover_rmse_m": summary([r["rmse_m"] for r in hover_results]),
            "compute_ms_per_step": summary([r["compute_ms_per_step"] for r in results]),
        }
    else:
        record["crash_rate"] = sum(bool(r["crashed"]) for r in results) / n if n else 0.0
        names = MISSION_METRICS if condition == "mission" else NOMINAL_METRICS
        metrics = {name: summary([r[name] for r in results]) for name in names}
    if condition == "mission":
        flown = [r["mission_energy_j"] for r in results if r["mission_energy_j"] is not None]
        metrics["mission_energy_j"]["ci95"] = _mean_interval(flown, seed=int(incline))
    record["metrics"] = metrics
    return record


def _mean_interval(values: list[float], seed: int) -> list[float] | None:
    """Percentile-bootstrap 95 % interval of the mean of ``values`` (None for fewer than two)."""
    if len(values) < 2:
        return None
    return list(stratified_bootstrap_ci(lambda x: float(np.mean(x)), np.asarray(values)[:, None], seed=seed))


def group_episodes(episodes: list[dict]) -> dict[tuple[str, float, str], list[dict]]:
    """Episodes keyed by (policy, incline, kind)."""
    cells: dict[tuple[str, float, str], list[dict]] = defaultdict(list)
    for episode in episodes:
        task = episode["task"]
        cells[(task["policy"], float(task["incline_deg"]), task["kind"])].append(episode)
    return cells


def success_scores(episodes: list[dict], policy: str, inclines: list[float]) -> np.ndarray:
    """Success (0/1) per nominal episode: rows episode indices, columns ``inclines``."""
    cells = group_episodes(episodes)
    columns = []
    for incline in inclines:
        cell = sorted(cells.get((policy, float(incline), "nominal"), []), key=lambda e: e["task"]["index"])
        columns.append([float(_success(e)) for e in cell])
    return np.array(columns, dtype=float).T


def across_inclines(episodes: list[dict], policies: list[str], inclines: list[float], seed: int) -> dict:
    """IQM and mean success with stratified-bootstrap 95 % CIs per policy; P(improvement) per pair."""
    scores = {p: success_scores(episodes, p, inclines) for p in policies}
    scores = {p: s for p, s in scores.items() if s.size}
    per_policy = {}
    for k, (policy, s) in enumerate(scores.items()):
        per_policy[policy] = {
            "iqm": iqm(s),
            "iqm_ci95": list(stratified_bootstrap_ci(iqm, s, seed=seed + k)),
            "mean": float(s.mean()),
            "mean_ci95": list(stratified_bootstrap_ci(lambda x: float(np.mean(x)), s, seed=seed + k)),
            "runs": int(s.shape[0]),
            "tasks": int(s.shape[1]),
        }
    pairs = []
    names = list(scores)
    for i, x in enumerate(names):
        for y in names[i + 1 :]:
            ci = stratified_bootstrap_ci(
                probability_of_improvement, scores[x], scores[y], seed=seed, vectorised=True
            )
            pairs.append(
                {
                    "x": x,
                    "y": y,
                    "probability": probability_of_improvement(scores[x], scores[y]),
                    "ci95": list(ci),
                }
            )
    return {"score": "success (0/1) per nominal episode", "policies": per_policy, "improvement": pairs}


def mission_scores(episodes: list[dict], policy: str, inclines: list[float]) -> np.ndarray:
    """Minus each mission episode's energy, -inf where it failed: rows episodes, columns inclines.

    Higher is better, and a failed mission is worse than any flown one, so
    that the probability of improvement weighs success first, then energy.
    """
    cells = group_episodes(episodes)
    columns = []
    for incline in inclines:
        cell = sorted(cells.get((policy, float(incline), "mission"), []), key=lambda e: e["task"]["index"])
        energies = [(e.get("result") or {}).get("mission_energy_j") for e in cell]
        columns.append([-np.inf if energy is None else -float(energy) for energy in energies])
    return np.array(columns, dtype=float).T


def mission_aggregates(
    episodes: list[dict], records: list[dict], policies: list[str], inclines: list[float], seed: int
) -> dict[str, Any]:
    """Per policy: mission success over the inclines, energy against the pipeline's, P(better mission).

    ``energy_ratio`` per incline is the policy's mean mission energy over the
    pipeline's (flown missions only); the probability of improvement over the
    pipeline is rliable's on :func:`mission_scores`, with its stratified-bootstrap interval.
    """
    scores = {p: mission_scores(episodes, p, inclines) for p in policies}
    scores = {p: s for p, s in scores.items() if s.size}
    energy = {
        (r["policy"], r["incline_deg"]): r["metrics"]["mission_energy_j"]["mean"]
        for r in records
        if r["condition"] == "mission"
    }
    reference = scores.get(MISSION_REFERENCE)
    per_policy = {}
    for k, (policy, s) in enumerate(scores.items()):
        flown = np.isfinite(s).astype(float)
        entry: dict[str, Any] = {
            "success": float(flown.mean()),
            "success_ci95": list(stratified_bootstrap_ci(lambda x: float(np.mean(x)), flown, seed=seed + k)),
            "energy_ratio": {},
        }
        for incline in inclines:
            own, base = energy.get((policy, float(incline))), energy.get((MISSION_REFERENCE, float(incline)))
            entry["energy_ratio"][f"{incline:g}"] = None if own is None or not base else own / base
        if reference is not None and policy != MISSION_REFERENCE and reference.shape[1] == s.shape[1]:
            entry["improvement_over_reference"] = probability_of_improvement(s, reference)
            entry["improvement_ci95"] = list(
                stratified_bootstrap_ci(
                    probability_of_improvement, s, reference, seed=seed + k, vectorised=True
                )
            )
        per_policy[policy] = entry
    return {
        "score": "minus the energy to perch and stay perched for the mission (J), -inf for a failed mission",
        "reference": MISSION_REFERENCE,
        "policies": per_policy,
    }


def generalisation_matrix(records: list[dict], trained_at: dict[str, float | None]) -> list[dict]:
    """Nominal success per evaluated incline for every policy trained at one incline."""
    rows = []
    for policy, incline in trained_at.items():
        if incline is None:
            continue
        cells = [
            {"incline_deg": r["incline_deg"], "success_rate": r["success_rate"]}
            for r in records
            if r["policy"] == policy and r["condition"] == "nominal"
        ]
        rows.append({"policy": policy, "trained_at_deg": incline, "success_by_incline": cells})
    return rows
