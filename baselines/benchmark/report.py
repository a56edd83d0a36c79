"""The benchmark's outputs: results.json (schema ``benchmark_schema.json``), results.md, results.csv, figures.

Every file is written through :mod:`perch_gym.util.atomic_files` (temporary file and
rename), so a run interrupted or repeated into the same folder never leaves a
half-written one.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import os
import platform
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path
from typing import Any

from perch_gym.baselines.benchmark.aggregate import (
    GUST_METRICS,
    MISSION_METRICS,
    NOMINAL_METRICS,
    across_inclines,
    cell_record,
    generalisation_matrix,
    group_episodes,
    mission_aggregates,
)
from perch_gym.baselines.benchmark.records import BenchmarkConfig, RunOutcome
from perch_gym.baselines.benchmark.tasks import HOVER_REFERENCE
from perch_gym.util.atomic_files import markdown_table, write_json_atomic, write_text_atomic

SCHEMA_PATH = Path(__file__).with_name("benchmark_schema.json")
SCHEMA_VERSION = 1
CSV_METRICS = tuple(dict.fromkeys(NOMINAL_METRICS + GUST_METRICS + MISSION_METRICS))  # every metric once


def git_revision() -> str | None:
    """The checkout's commit (with ``+dirty`` if it has changes), or None outside a git checkout."""
    here = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(
            ["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5
        )
        dirty = subprocess.run(
            ["git", "-C", str(here), "status", "--porcelain"], capture_output=True, text=True, timeout=5
        )
    except (OSError, subprocess.SubprocessError):
        return None
    if rev.returncode != 0:
        return None
    return rev.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def machine() -> dict[str, Any]:
    """Where the run ran."""
    return {
        "platform": platform.platform(),
        "processor": platform.processor(),
        "cores": os.cpu_count(),
        "python": sys.version.split()[0],
    }


def build_records(config: BenchmarkConfig, outcome: RunOutcome) -> list[dict[str, Any]]:
    """One record per policy x incline x condition, in the order asked for."""
    cells = group_episodes(outcome.episodes)
    conditions = ("nominal", "gust") if config.wind else ("nominal",)
    conditions += ("mission",) if config.mission else ()
    records = []
    for policy in [p for p in outcome.policies if not (p.error or p.unavailable)]:
        for incline in config.inclines:
            for condition in conditions:
                hover = cells.get((HOVER_REFERENCE, float(incline), "hover"), [])
                episodes = cells.get((policy.name, float(incline), condition), [])
                records.append(cell_record(policy.name, incline, condition, episodes, hover))
    return records


def build_results(config: BenchmarkConfig, outcome: RunOutcome) -> dict[str, Any]:
    """The whole of results.json."""
    records = build_records(config, outcome)
    runnable = [p.name for p in outcome.policies if not (p.error or p.unavailable)]
    inclines = [float(a) for a in config.inclines]
    nominal = [e for e in outcome.episodes if e["task"]["kind"] == "nominal"]
    videos = sorted(
        e["result"]["video"] for e in outcome.episodes if e["task"]["kind"] == "video" and e["result"]
    )
    return {
        "schema_version": SCHEMA_VERSION,
        "package_version": metadata.version("perch_gym"),
        "git_revision": git_revision(),
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "machine": machine(),
        "config": {
            k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(config).items()
        },
        "seed": config.seed,
        "wall_clock_s": round(outcome.wall_clock_s, 2),
        "episodes_computed": outcome.computed,
        "episodes_cached": outcome.cached,
        "policies": [
            {
                k: getattr(p, k)
                for k in ("name", "source", "action_type", "trained_on", "trained_at_deg", "digest")
            }
            for p in outcome.policies
            if not (p.error or p.unavailable)
        ],
        "unavailable": [
            {"policy": p.name, "reason": p.unavailable} for p in outcome.policies if p.unavailable
        ],
        "errors": [{"policy": p.name, "error": p.error} for p in outcome.policies if p.error],
        "video_errors": _video_errors(outcome.episodes),
        "records": records,
        "aggregates": across_inclines(nominal, runnable, inclines, config.seed),
        "generalisation": generalisation_matrix(
            records, {p.name: p.trained_at_deg for p in outcome.policies}
        ),
        "mission": mission_aggregates(outcome.episodes, records, runnable, inclines, config.seed)
        if config.mission
        else None,
        "videos": videos,
        "profile": {
            **{part: round(seconds, 3) for part, seconds in outcome.profile.items()},
            "report_s": None,  # filled in by write_report, once the other outputs are written
        },
    }


def _mean(record: dict[str, Any], name: str) -> float | None:
    return record["metrics"].get(name, {}).get("mean")


def _fmt(value: float | None, scale: float = 1.0, digits: int = 3) -> str:
    return "-" if value is None else f"{value * scale:.{digits}g}"


def _rate(record: dict[str, Any]) -> str:
    low, high = record["success_ci95"]
    return f"{record['successes']}/{record['episodes']} ({100 * low:.0f}-{100 * high:.0f}%)"


def _video_errors(episodes: list[dict[str, Any]]) -> list[dict[str, str]]:
    """Each policy whose video could not be made, with why (no working OpenGL, most often)."""
    return [
        {"policy": e["task"]["policy"], "error": e["error"]}
        for e in episodes
        if e["task"]["kind"] == "video" and e.get("error")
    ]


def episode_errors(records: list[dict[str, Any]]) -> list[str]:
    """One line per cell in which episodes raised: they count as failed, and the run exits non-zero."""
    cells = [r for r in records if r.get("errors")]
    return [f"{r['policy']} at {r['incline_deg']:g} deg, {r['condition']}: ERROR in episodes: "
            + "; ".join(r["errors"]) for r in cells]  # fmt: skip


def _notes(results: dict[str, Any]) -> list[str]:
    lines = [f"{u['policy']}: not available ({u['reason']})" for u in results["unavailable"]]
    lines += [f"{e['policy']}: ERROR {e['error']}" for e in results["errors"]]
    lines += episode_errors(results["records"])
    lines += [f"{e['policy']}: no video ({e['error']})" for e in results.get("video_errors", [])]
    return lines


def nominal_table(records: list[dict[str, Any]]) -> str:
    """The per-incline table of the nominal condition."""
    headers = ["policy", "incline (deg)", "success (95% CI)", "crash", "t perch (s)", "tilt (s)"]
    headers += ["impact (m/s)", "perched P (W)", "saving", "E to perch+2 s (J)", "predict (ms)"]
    rows = []
    for r in (r for r in records if r["condition"] == "nominal"):
        saving = _mean(r, "power_saving")
        rows.append(
            [
                r["policy"],
                f"{r['incline_deg']:g}",
                _rate(r),
                f"{100 * r['crash_rate']:.0f}%",
                _fmt(_mean(r, "time_to_perch_s")),
                _fmt(_mean(r, "tilt_time_s")),
                _fmt(_mean(r, "impact_speed_m_s")),
                _fmt(_mean(r, "perched_power_w"), digits=4),
                "-" if saving is None else f"{100 * saving:.1f}%",
                _fmt(_mean(r, "energy_to_perch_plus_2s_j"), digits=4),
                _fmt(_mean(r, "compute_ms_per_step")),
            ]
        )
    return markdown_table(headers, rows)


def gust_table(records: list[dict[str, Any]]) -> str:
    """Perched and hovering position RMSE under the gust."""
    headers = ["policy", "incline (deg)", "perched+held (95% CI)", "perched RMSE (mm)", "hover RMSE (mm)"]
    rows = [
        [
            r["policy"],
            f"{r['incline_deg']:g}",
            _rate(r),
            _fmt(_mean(r, "perched_rmse_m"), 1000.0),
            _fmt(_mean(r, "hover_rmse_m"), 1000.0),
        ]
        for r in records
        if r["condition"] == "gust"
    ]
    return markdown_table(headers, rows)


def mission_table(results: dict[str, Any]) -> str:
    """Per cell: the mission flown (perched to the end, the perch kept), its energy, the failed ones'."""
    headers = ["policy", "incline (deg)", "mission flown (95% CI)", "energy (J) [95% CI]"]
    headers += ["failed: energy (J)", "energy / pipeline's", "perched P (W)"]
    ratios = {name: a["energy_ratio"] for name, a in results["mission"]["policies"].items()}
    rows = []
    for r in (r for r in results["records"] if r["condition"] == "mission"):
        energy = r["metrics"]["mission_energy_j"]
        interval = energy.get("ci95")
        spread = "" if interval is None else f" [{interval[0]:.0f}, {interval[1]:.0f}]"
        ratio = ratios.get(r["policy"], {}).get(f"{r['incline_deg']:g}")
        rows.append(
            [
                r["policy"],
                f"{r['incline_deg']:g}",
                _rate(r),
                "-" if energy["mean"] is None else f"{energy['mean']:.0f}{spread}",
                _fmt(_mean(r, "failed_energy_j"), digits=4),
                _fmt(ratio),
                _fmt(_mean(r, "perched_power_w"), digits=4),
            ]
        )
    text = markdown_table(headers, rows)
    pairs = [
        [name, f"{a['success']:.3f}", _improvement(a)] for name, a in results["mission"]["policies"].items()
    ]
    reference = results["mission"]["reference"]
    return (
        text
        + "\n"
        + markdown_table(["policy", "missions flown", f"P(better mission than {reference}) [95% CI]"], pairs)
    )


def _improvement(aggregate: dict[str, Any]) -> str:
    probability = aggregate.get("improvement_over_reference")
    if probability is None:
        return "-"
    low, high = aggregate["improvement_ci95"]
    return f"{probability:.3f} [{low:.3f}, {high:.3f}]"


def aggregate_tables(results: dict[str, Any]) -> str:
    """Rliable aggregates and probabilities of improvement, and the generalisation matrix."""
    agg = results["aggregates"]
    rows = [
        [
            name,
            f"{a['iqm']:.3f} [{a['iqm_ci95'][0]:.3f}, {a['iqm_ci95'][1]:.3f}]",
            f"{a['mean']:.3f} [{a['mean_ci95'][0]:.3f}, {a['mean_ci95'][1]:.3f}]",
            f"{a['runs']} x {a['tasks']}",
        ]
        for name, a in agg["policies"].items()
    ]
    text = markdown_table(
        ["policy", "IQM success [95% CI]", "mean success [95% CI]", "runs x inclines"], rows
    )
    if agg["improvement"]:
        pairs = [
            [p["x"], p["y"], f"{p['probability']:.3f} [{p['ci95'][0]:.3f}, {p['ci95'][1]:.3f}]"]
            for p in agg["improvement"]
        ]
        text += "\n" + markdown_table(["X", "Y", "P(X > Y) [95% CI]"], pairs)
    if results["generalisation"]:
        inclines = results["config"]["inclines"]
        rows = []
        for g in results["generalisation"]:
            rates = {c["incline_deg"]: c["success_rate"] for c in g["success_by_incline"]}
            label = f"{g['policy']} (trained at {g['trained_at_deg']:g} deg)"
            rows.append([label] + [_fmt(rates.get(float(a))) for a in inclines])
        text += "\nGeneralisation (nominal success, evaluated at):\n\n"
        text += markdown_table(["trained on \\ evaluated at"] + [f"{a:g} deg" for a in inclines], rows)
    return text


def markdown_report(results: dict[str, Any]) -> str:
    """results.md: provenance, notes, then every table."""
    cfg = results["config"]
    lines = [
        "# perch-gym benchmark",
        "",
        f"perch_gym {results['package_version']}, git {results['git_revision']}, seed {cfg['seed']}, "
        f"{cfg['episodes']} episodes per cell, randomize={cfg['randomize']}, "
        f"{results['wall_clock_s']:.0f} s wall clock on {results['machine']['cores']} cores "
        f"({results['episodes_computed']} episodes run, {results['episodes_cached']} from the cache).",
        "",
    ]
    lines += [f"- {note}" for note in _notes(results)]
    text = "\n".join(lines) + "\n\n## Nominal\n\n" + nominal_table(results["records"])
    if cfg["wind"]:
        text += f"\n## Gust ({cfg['gust_seconds']:g} s of 5 m/s along the plane's x axis)\n\n"
        text += gust_table(results["records"])
    if cfg["mission"]:
        text += f"\n## Mission ({cfg['mission_seconds']:g} s: perch and stay perched)\n\n"
        text += mission_table(results)
    text += "\n## Across inclines (rliable definitions, stratified bootstrap)\n\n" + aggregate_tables(results)
    return text


def csv_report(records: list[dict[str, Any]]) -> str:
    """results.csv: one row per record, each metric's mean and count."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    header = [
        "policy",
        "incline_deg",
        "condition",
        "episodes",
        "successes",
        "success_rate",
        "ci95_low",
        "ci95_high",
    ]
    writer.writerow(header + [f"{m}_{s}" for m in CSV_METRICS for s in ("mean", "n")] + ["errors"])
    for r in records:
        row = [
            r["policy"],
            r["incline_deg"],
            r["condition"],
            r["episodes"],
            r["successes"],
            r["success_rate"],
        ]
        row += list(r["success_ci95"])
        for m in CSV_METRICS:
            summary = r["metrics"].get(m, {"mean": None, "n": 0})
            row += ["" if summary["mean"] is None else summary["mean"], summary["n"]]
        writer.writerow(row + ["; ".join(r.get("errors", []))])
    return buffer.getvalue()


def console_summary(results: dict[str, Any]) -> str:
    """What the command prints (from results.json's content): notes and the nominal table."""
    notes = "\n".join(_notes(results))
    return (
        (notes + "\n" if notes else "")
        + nominal_table(results["records"])
        + (gust_table(results["records"]) if results["config"]["wind"] else "")
    )


def write_report(results: dict[str, Any], episodes: list[dict[str, Any]], out: Path) -> list[Path]:
    """Write every output of ``results`` (:func:`build_results`) and its ``episodes`` under ``out``.

    Returns the paths written. ``results["profile"]["report_s"]`` gets the time this took.
    """
    from perch_gym.baselines.benchmark.figures import write_figures

    start = time.perf_counter()
    out = Path(out)
    paths = [
        write_text_atomic(out / "results.md", markdown_report(results)),
        write_text_atomic(out / "results.csv", csv_report(results["records"])),
    ]
    paths += write_figures(results, episodes, out)
    results["profile"]["report_s"] = round(time.perf_counter() - start, 3)
    paths.insert(0, write_json_atomic(out / "results.json", results))
    return paths + [Path(v) for v in results["videos"]]


def profile_summary(results: dict[str, Any]) -> str:
    """One line of where the wall clock went (``--profile``)."""
    profile = results["profile"]
    parts = ", ".join(
        f"{part[:-2]} {seconds:.1f} s" for part, seconds in profile.items() if seconds is not None
    )
    return (
        f"profile ({results['wall_clock_s']:.1f} s wall clock; the episode parts are summed over the "
        f"workers, planning and MPC lie within predict): {parts}"
    )
