"""Time the MINCO planner of other commits beside the working tree's, in one run.

Each version's planner files are taken from git (``git show``) into a scratch
folder as a package of its own name, so that all versions import side by side.
Worker processes, one version each, are alternated round by round, so a busy
moment of the machine hurts every version alike. Each worker plans the
paper's three cases (``perch_gym.baselines.scripted.planning_report``) cold and
warm, as ``perch-gym perf`` does, and with ``--scripted`` also the problems the
scripted policy solves in its nominal episodes (versions that have their
terms). Prints Markdown tables: medians, iterations and the plans' quality.

Usage (from the repository root)::

    python baselines/scripted/compare_planners.py --versions c76d0ab HEAD --rounds 3 --repeats 10 --scripted

``--one-blas-thread`` starts every worker with ``OPENBLAS_NUM_THREADS=1``, so
that the versions differ in their code alone.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import json
import math
import os
import pathlib
import re
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

# Planner files in each layout the history has had, newest first.
_LAYOUTS = (
    ("baselines/scripted/", ("minco", "perch_problem", "perch_planner", "flatness")),
    ("baselines/", ("minco", "perch_problem", "perch_planner", "flatness")),
    ("baselines/", ("minco", "flatness")),
)
_PAPER_INCLINES = {"wall_90": 90.0, "slope_45": 45.0, "slope_135": 135.0}
_SCRIPTED_INCLINES = (0.0, 45.0, 90.0, 135.0, 180.0)
_WARM_PERTURBATION_M = 0.02  # as planning_report: re-plans start up to 2 cm off, per axis


def _git_show(commit: str, path: str) -> str | None:
    done = subprocess.run(["git", "show", f"{commit}:{path}"], capture_output=True, text=True)
    return done.stdout if done.returncode == 0 else None


def extract(commit: str, package: str, root: pathlib.Path) -> None:
    """Write the planner files of ``commit`` as package ``package`` under ``root``."""
    for folder, names in _LAYOUTS:
        texts = {name: _git_show(commit, f"{folder}{name}.py") for name in names}
        if all(texts.values()):
            break
    else:
        raise SystemExit(f"no planner files found at {commit}")
    target = root / package
    target.mkdir(parents=True, exist_ok=True)
    (target / "__init__.py").write_text(f'"""MINCO planner files of commit {commit}."""\n')
    for name, text in texts.items():
        text = re.sub(r"\bperch_gym\.baselines\.scripted\b", package, text)
        text = re.sub(r"\bfrom baselines\b", f"from {package}", text)
        (target / f"{name}.py").write_text(text)


def _modules(package: str):
    """(planner module, problem module, flatness module) of a version."""
    flat = importlib.import_module(f"{package}.flatness")
    try:
        planner = importlib.import_module(f"{package}.perch_planner")
        problem = importlib.import_module(f"{package}.perch_problem")
    except ModuleNotFoundError:
        planner = problem = importlib.import_module(f"{package}.minco")
    return planner, problem, flat


def _quality(plan, flat) -> dict[str, float]:
    """Cost, duration and the terminal attitude: body +z tilt from world up, deg."""
    z_body = flat.quaternion_to_rotation(plan.sample(plan.duration).quaternion)[:, 2]
    tilt = math.degrees(math.acos(max(-1.0, min(1.0, float(z_body[2])))))
    return {
        "cost": plan.cost,
        "duration_s": plan.duration,
        "tilt_deg": tilt,
        "iterations": plan.iterations,
        "decision": np.asarray(plan.decision).tolist(),
    }


def _timed(planner, start, warm):
    began = time.perf_counter()
    plan = planner.plan(start=start, warm_start=warm)
    return 1e3 * (time.perf_counter() - began), plan


def _problem(problem_module, fields: dict):
    """A version's PerchProblem from plain fields (nested limits rebuilt with its own class)."""
    fields = dict(fields)
    fields["limits"] = problem_module.PerchLimits(**fields["limits"])
    fields["plane_centre"] = tuple(fields["plane_centre"])
    fields.pop("rotor")
    return problem_module.PerchProblem(**fields)


def worker(package: str, repeats: int, scripted: list[dict] | None) -> dict:
    """Plan every case with one version; return raw times and the nominal plans' quality."""
    planner_module, problem_module, flat = _modules(package)
    paper = problem_module.PerchProblem
    cases = [(name, paper(incline_deg=inc), None, None) for name, inc in _PAPER_INCLINES.items()]
    names = {f.name for f in dataclasses.fields(problem_module.PerchProblem)}
    for case in scripted or []:
        if set(case["problem"]) - {"rotor"} <= names:
            config = planner_module.PlannerConfig(**case["config"])
            start = np.asarray(case["start"])
            problem = _problem(problem_module, case["problem"])
            cases.append((f"scripted_{case['incline']:.0f}", problem, config, start))
    out = {}
    for name, problem, config, start in cases:
        planner = planner_module.PerchPlanner(problem, config)
        nominal = planner.plan(start=start)
        rng = np.random.default_rng(0)
        cold, warm = [], []
        for _ in range(repeats):
            cold.append(_timed(planner, start, None)[0])
            head = planner._head(start).copy()
            head[:, 0] += rng.uniform(-1.0, 1.0, 3) * _WARM_PERTURBATION_M
            warm.append(_timed(planner, head, nominal)[0])
        out[name] = {"cold_ms": cold, "warm_ms": warm, **_quality(nominal, flat)}
    return out


def capture_scripted() -> list[dict]:
    """The problems the working tree's scripted policy plans in nominal episodes (first plan each)."""
    from perch_gym.baselines.benchmark.flights import nominal_episode
    from perch_gym.baselines.benchmark.tasks import SCRIPTED_SOURCE
    from perch_gym.baselines.scripted import policy as policy_module

    captured: list[dict] = []
    original = policy_module.plan_perch

    def recording(problem, config=None, start=None, warm_start=None):
        if not any(c["incline"] == problem.incline_deg for c in captured):
            captured.append(
                {
                    "incline": problem.incline_deg,
                    "problem": dataclasses.asdict(problem),
                    "config": dataclasses.asdict(config),
                    "start": np.asarray(start).tolist(),
                }
            )
        return original(problem, config, start=start, warm_start=warm_start)

    policy_module.plan_perch = recording
    try:
        for incline in _SCRIPTED_INCLINES:
            nominal_episode(SCRIPTED_SOURCE, 0, incline)
    finally:
        policy_module.plan_perch = original
    return captured


def _table(results: dict[str, list[dict]], labels: list[str]) -> str:
    cases = list(dict.fromkeys(c for label in labels for r in results[label] for c in r))
    lines = [
        "| case | version | cold median (ms) | warm median (ms) | iterations (cold) | cost | duration (s) "
        "| terminal tilt (deg) | decision vs first row |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for case in cases:
        reference = None
        for label in labels:
            rounds = [r[case] for r in results[label] if case in r]
            if not rounds:
                continue
            cold = statistics.median(t for r in rounds for t in r["cold_ms"])
            warm = statistics.median(t for r in rounds for t in r["warm_ms"])
            q = rounds[0]
            decision = np.asarray(q["decision"])
            reference = decision if reference is None else reference
            change = float(np.max(np.abs(decision - reference)))
            same = "same" if change == 0.0 else f"{change:.1e}"
            lines.append(
                f"| {case} | {label} | {cold:.1f} | {warm:.1f} | {q['iterations']} | {q['cost']:.6f} "
                f"| {q['duration_s']:.6f} | {q['tilt_deg']:.6f} | {same} |"
            )
    return "\n".join(lines)


def _arguments() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--versions", nargs="*", default=["c76d0ab", "HEAD"], help="commits to time")
    parser.add_argument("--rounds", type=int, default=3, help="alternations of the workers (>= 1)")
    parser.add_argument("--repeats", type=int, default=10, help="cold and warm plans per case and round")
    parser.add_argument("--scripted", action="store_true", help="also the scripted policy's problems")
    parser.add_argument(
        "--one-blas-thread",
        action="store_true",
        help="workers start with OPENBLAS_NUM_THREADS=1 (every version on one thread: the code alone)",
    )
    parser.add_argument("--worker", nargs=3, metavar=("PACKAGE", "ROOT", "JSON"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.rounds < 1 or args.repeats < 1:
        parser.error(f"--rounds and --repeats must be >= 1, got {args.rounds}, {args.repeats}")
    return args


def _alternate(packages: dict[str, str], root: str, scripted_json: str, args) -> dict[str, list[dict]]:
    """Run one worker process per version and round, versions in turn."""
    results: dict[str, list[dict]] = {label: [] for label in packages}
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1") if args.one_blas_thread else None
    for _ in range(args.rounds):
        for label, package in packages.items():
            command = [sys.executable, __file__, "--repeats", str(args.repeats)]
            command += ["--worker", package, root, scripted_json]
            done = subprocess.run(command, capture_output=True, text=True, check=True, env=env)
            results[label].append(json.loads(done.stdout))
    return results


def main() -> None:
    """Time the versions (or, with the hidden ``--worker``, be one of the workers)."""
    args = _arguments()
    if args.worker:
        package, root, scripted_json = args.worker
        if package != "perch_gym.baselines.scripted":
            sys.path.insert(0, root)
        scripted = json.loads(pathlib.Path(scripted_json).read_text()) if scripted_json != "-" else None
        print(json.dumps(worker(package, args.repeats, scripted)))
        return
    with tempfile.TemporaryDirectory() as tmp:
        root = pathlib.Path(tmp)
        packages = {}
        for i, commit in enumerate(args.versions):
            packages[commit] = f"planner_v{i}"
            extract(commit, packages[commit], root)
        packages["working tree"] = "perch_gym.baselines.scripted"
        scripted_json = "-"
        if args.scripted:
            scripted_json = str(root / "scripted.json")
            pathlib.Path(scripted_json).write_text(json.dumps(capture_scripted()))
        load = os.getloadavg()[0]
        results = _alternate(packages, tmp, scripted_json, args)
    print(
        f"load average (1 min) at start and end: {load:.2f}, {os.getloadavg()[0]:.2f}; {os.cpu_count()} cores"
    )
    print(_table(results, list(packages)))


if __name__ == "__main__":
    main()
