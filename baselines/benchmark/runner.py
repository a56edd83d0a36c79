"""``perch-gym benchmark``: every policy at every incline and condition, cached per episode.

The runner resolves the policies (``scripted``, shipped names, paths to SB3
zips), turns the request into :class:`~perch_gym.baselines.benchmark.tasks.EpisodeTask`
objects each seeded from (seed, policy, incline, condition, episode index),
runs the ones not cached under ``--out/episodes`` on the chosen backend, and
hands everything to :mod:`perch_gym.baselines.benchmark.report`. A policy that
cannot be loaded gives an error naming its file in the results and on stderr;
the others are still run and written, and the command exits with status 2.
A scripted policy that is not installed is reported as not available.
"""

from __future__ import annotations

import argparse
import hashlib
import inspect
import json
import os
import re
import sys
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path
from typing import Any

from perch_gym.baselines.benchmark import gust
from perch_gym.baselines.benchmark.aggregate import MISSION_METRICS, NOMINAL_METRICS
from perch_gym.baselines.benchmark.backends import run_tasks
from perch_gym.baselines.benchmark.pilots import is_factory_source
from perch_gym.baselines.benchmark.records import (
    BACKENDS,
    DEFAULT_EPISODES,
    DEFAULT_INCLINES,
    MISSION_SECONDS,
    BenchmarkConfig,
    PolicyEntry,
    RunOutcome,
)
from perch_gym.baselines.benchmark.tasks import HOVER_REFERENCE, SCRIPTED, SCRIPTED_SOURCE, EpisodeTask
from perch_gym.policies import import_factory
from perch_gym.util.atomic_files import write_json_atomic
from perch_gym.util.validation import UsageError

QUICK_EPISODES = 3
QUICK_GUST_SECONDS = 10.0  # a shorter window than the paper's 25 s keeps --quick under 3 minutes
EXIT_POLICY_ERROR = 2


def shipped_policy_names() -> list[str]:
    """Stems of the policies shipped under ``perch_gym/train/policies``."""
    from perch_gym.policies import POLICY_DIR

    return sorted(p.stem for p in POLICY_DIR.glob("*.zip"))


def _resolve_factory(name: str, source: str) -> PolicyEntry:
    """A ``module:factory`` policy; its ``action_type`` attribute if it has one, else ``rates``."""
    entry = PolicyEntry(name, source=source)
    try:
        factory = import_factory(source)
    except Exception as error:  # ImportError while the scripted policy is missing; anything on import
        entry.unavailable = f"{type(error).__name__}: {error}"
        return entry
    entry.action_type = getattr(factory, "action_type", "rates")
    source_file = inspect.getsourcefile(factory)
    if source_file:  # an edited factory module invalidates its cached episodes
        entry.digest = hashlib.sha256(Path(source_file).read_bytes()).hexdigest()[:16]
    return entry


def _resolve_file(name: str) -> PolicyEntry:
    import gymnasium as gym

    from perch_gym.policies import load_policy, policy_files

    entry = PolicyEntry(name)
    try:
        path = policy_files(name)
        policy = load_policy(path)
    except (FileNotFoundError, ValueError) as error:  # the message names the file
        entry.error = str(error)
        return entry
    except Exception as error:  # a failure the loader did not foresee: still this policy's alone
        entry.error = f"{name}: cannot be loaded ({type(error).__name__}: {error})"
        return entry
    entry.source = str(path)
    entry.name = path.stem if name.endswith(".zip") or os.sep in name else name
    entry.digest = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    # The benchmark sets the incline and the randomisation of each cell; the
    # action type is the policy's own, from the env its card describes.
    env_kwargs = policy.env_kwargs
    entry.action_type = env_kwargs.get("action_type", "rates")
    entry.trained_on = policy.env_id
    incline = env_kwargs.get("incline_deg")
    if incline is None and entry.trained_on:
        incline = gym.spec(entry.trained_on).kwargs.get("incline_deg")
    entry.trained_at_deg = float(incline) if isinstance(incline, (int, float)) else None
    return entry


def resolve_policies(names: tuple[str, ...] | None) -> list[PolicyEntry]:
    """Resolve each requested policy (default: ``scripted`` and every shipped one)."""
    names = names if names is not None else (SCRIPTED, *shipped_policy_names())
    entries = []
    for name in names:
        if name == SCRIPTED:
            entries.append(_resolve_factory(SCRIPTED, SCRIPTED_SOURCE))
        elif is_factory_source(name):
            entry = _resolve_factory(name.rpartition(":")[2], name)
            entry.error, entry.unavailable = entry.unavailable, None  # asked for by path: an error
            entries.append(entry)
        else:
            entries.append(_resolve_file(name))
    return _unique_names(entries)


def _unique_names(entries: list[PolicyEntry]) -> list[PolicyEntry]:
    """Drop repeats of a source; tell clashing names (two runs' ``model.zip``) apart by folder, then path."""
    unique: dict[str, PolicyEntry] = {}
    for entry in entries:  # entries without a source (errors) are all kept
        unique.setdefault(entry.source or f"#{len(unique)}", entry)
    entries = list(unique.values())
    for widen in (lambda e: f"{Path(e.source).parent.name}/{e.name}", lambda e: e.source or e.name):
        counts = Counter(e.name for e in entries)
        for entry in entries:
            if counts[entry.name] > 1 and entry.source:
                entry.name = widen(entry)
    return entries


def episode_seed(seed: int, policy: str, incline_deg: float, condition: str, index: int) -> int:
    """The reset seed of one episode: a hash of everything that names it, so no two cells share seeds."""
    text = f"{seed}|{policy}|{incline_deg:g}|{condition}|{index}"
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:4], "little") >> 1


def build_tasks(config: BenchmarkConfig, policies: list[PolicyEntry]) -> list[EpisodeTask]:
    """Every episode of the run: nominal and gust per policy, hovering references, the videos.

    The videos are at :func:`video_inclines`.
    """
    runnable = [p for p in policies if not (p.error or p.unavailable)]
    common = {"randomize": config.randomize, "episode_seconds": config.episode_seconds}
    common["gust_seconds"] = config.gust_seconds
    conditions = ("nominal", "gust") if config.wind else ("nominal",)
    conditions += ("mission",) if config.mission else ()
    counts = {"nominal": config.episodes, "gust": config.gust_episodes or config.episodes}
    counts["mission"] = config.mission_episodes or config.episodes
    tasks = []
    for policy in runnable:
        for incline in config.inclines:
            for kind in conditions:
                for index in range(counts[kind]):
                    seed = episode_seed(config.seed, policy.name, incline, kind, index)
                    task = EpisodeTask(
                        policy.name, policy.source, policy.action_type, incline, kind, index, seed
                    )
                    task = replace(task, keep_path=index == 0, **common)
                    if kind == "mission":  # a nominal flight as long as the mission
                        task = replace(task, episode_seconds=config.mission_seconds, keep_path=False)
                    tasks.append(task)
    if config.wind:
        for incline in config.inclines:
            for index in range(counts["gust"]):
                seed = episode_seed(config.seed, HOVER_REFERENCE, incline, "gust", index)
                task = EpisodeTask(HOVER_REFERENCE, HOVER_REFERENCE, "rates", incline, "hover", index, seed)
                tasks.append(replace(task, keep_path=index == 0, **common))
    if config.video:
        for policy in runnable:
            for incline in video_inclines(policy, config.inclines):
                seed = episode_seed(config.seed, policy.name, incline, "nominal", 0)
                video = str(Path(config.out) / "videos" / f"{_slug(policy.name)}_{incline:g}deg.mp4")
                task = EpisodeTask(policy.name, policy.source, policy.action_type, incline, "video", 0, seed)
                tasks.append(replace(task, video_path=video, **common))
    return tasks


def video_inclines(policy: PolicyEntry, inclines: tuple[float, ...]) -> tuple[float, ...]:
    """The inclines a policy is filmed at: its card's, else every incline of the run.

    A specialist crashes away from its own incline; the pipeline and a generalist are made for all.
    """
    return inclines if policy.trained_at_deg is None else (policy.trained_at_deg,)


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def cache_path(out: Path, task: EpisodeTask, digests: dict[str, str]) -> Path:
    """Where one task's result is cached: readable name plus a digest of the task and its policy file."""
    header = json.dumps({**task.as_dict(), "policy_digest": digests.get(task.policy, "")}, sort_keys=True)
    digest = hashlib.sha256(header.encode()).hexdigest()[:12]
    name = f"{_slug(task.policy)}_{task.incline_deg:g}deg_{task.kind}_{task.index:04d}_{digest}.json"
    return out / "episodes" / name


def _cached(path: Path, task: EpisodeTask) -> dict[str, Any] | None:
    """A complete cached episode, or None (missing, unreadable, not valid, or a video whose file is gone)."""
    try:
        episode = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not (isinstance(episode, dict) and episode.get("task") == json.loads(json.dumps(task.as_dict()))):
        return None
    if episode.get("error") is not None or not _valid_result(episode.get("result"), task.kind):
        return None  # only a completed episode is written; anything else is flown again
    if task.kind == "video" and not Path(task.video_path).is_file():
        return None
    return episode


# The values each kind of result must hold for the report: flags (bool) and numbers (or None).
_RESULT_FLAGS = {
    "nominal": ("success", "crashed"),
    "mission": ("success", "crashed"),
    "gust": ("perched", "held"),
    "hover": ("held",),
    "video": ("success",),
}
_RESULT_NUMBERS = {
    "nominal": (*NOMINAL_METRICS, "compute_ms_per_step"),
    "mission": MISSION_METRICS,
    "gust": ("rmse_m", "compute_ms_per_step"),
    "hover": ("rmse_m", "compute_ms_per_step"),
    "video": ("frames",),
}


def _valid_result(result: Any, kind: str) -> bool:
    """Whether a cached ``result`` holds every flag and number the report reads for ``kind``."""
    if not isinstance(result, dict) or kind not in _RESULT_FLAGS:
        return False
    if not all(isinstance(result.get(name), bool) for name in _RESULT_FLAGS[kind]):
        return False
    for name in _RESULT_NUMBERS[kind]:
        value = result.get(name, "missing")
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))):
            return False
    return kind != "video" or isinstance(result.get("video"), str)


def run_benchmark(config: BenchmarkConfig, progress: bool = True) -> RunOutcome:
    """Run (or resume) the benchmark and write its outputs under ``config.out``."""
    from tqdm import tqdm

    from perch_gym.baselines.benchmark.report import build_results, write_report

    config.check()
    start = time.perf_counter()
    out = Path(config.out)
    outcome = RunOutcome(policies=resolve_policies(config.policies))
    for entry in outcome.policies:
        if entry.error:
            print(f"perch-gym benchmark: error: policy {entry.name}: {entry.error}", file=sys.stderr)
    digests = {p.name: p.digest for p in outcome.policies}
    todo = []
    for task in build_tasks(config, outcome.policies):
        path = cache_path(out, task, digests)
        episode = _cached(path, task) if config.resume else None
        if episode is None:
            todo.append((task, path))
        else:
            outcome.episodes.append(episode)
    outcome.cached = len(outcome.episodes)
    paths = dict(todo)
    bar = tqdm(total=len(todo), desc="benchmark", unit="episode", disable=not progress)

    def store(task: EpisodeTask, result: dict[str, Any] | None, error: str | None) -> None:
        episode = {"task": task.as_dict(), "result": result, "error": error}
        if error is None:  # an episode that raised is run again on resume
            write_json_atomic(paths[task], episode)
        outcome.episodes.append(episode)
        outcome.computed += 1
        bar.update(1)

    def add_profile(profile: dict[str, float]) -> None:
        for part, seconds in profile.items():
            outcome.profile[part] += seconds

    with bar:
        run_tasks([task for task, _ in todo], store, config.backend, config.workers, add_profile)
    outcome.wall_clock_s = time.perf_counter() - start
    outcome.results = build_results(config, outcome)
    outcome.paths = write_report(outcome.results, outcome.episodes, out)
    return outcome


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``perch-gym benchmark``'s options."""
    parser.add_argument(
        "--policies",
        nargs="+",
        default=None,
        help="scripted, shipped policy names, paths to SB3 .zip files or module:factory (a callable env -> "
        "policy) (default: scripted + every shipped one)",
    )
    parser.add_argument(
        "--inclines",
        nargs="+",
        type=float,
        default=None,
        help="board inclines, deg (default 0 45 90 135 180)",
    )
    parser.add_argument(
        "--episodes", type=int, default=None, help=f"episodes per cell (default {DEFAULT_EPISODES})"
    )
    parser.add_argument("--seed", type=int, default=0, help="base seed of every episode's seed")
    parser.add_argument(
        "--randomize", action=argparse.BooleanOptionalAction, default=True, help="domain randomisation"
    )
    parser.add_argument(
        "--wind", action="store_true", help="add the gust condition (perched and hovering RMSE)"
    )
    parser.add_argument(
        "--gust-seconds", type=float, default=None, help="gust window, s (default 25, quick 10)"
    )
    parser.add_argument(
        "--gust-episodes", type=int, default=None, help="gust episodes per cell (default: --episodes)"
    )
    parser.add_argument(
        "--episode-seconds", type=float, default=None, help="episode time limit, s (default: env's)"
    )
    parser.add_argument(
        "--mission",
        action="store_true",
        help="add the mission condition: the energy to perch and stay perched --mission-seconds from "
        "the start, in episodes of that length (not part of --quick)",
    )
    parser.add_argument(
        "--mission-seconds",
        type=float,
        default=MISSION_SECONDS,
        help="the mission's length T, s, in [1, 600]",
    )
    parser.add_argument(
        "--mission-episodes", type=int, default=None, help="mission episodes per cell (default: --episodes)"
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help=f"{QUICK_EPISODES} episodes per cell, all five inclines, the gust with a "
        f"{QUICK_GUST_SECONDS:g} s window",
    )
    parser.add_argument("--out", default="out/benchmark", help="folder for results and the episode cache")
    parser.add_argument(
        "--workers", type=int, default=os.cpu_count() or 1, help="worker processes (default: cores)"
    )
    parser.add_argument("--backend", choices=BACKENDS, default="local", help="local processes or Ray")
    parser.add_argument("--resume", action="store_true", help="reuse the episodes cached under --out")
    parser.add_argument(
        "--no-video",
        dest="video",
        action="store_false",
        help="skip the MP4s: each policy at the incline it was trained at; the pipeline and a "
        "generalist at every incline",
    )
    parser.add_argument(
        "--profile",
        action="store_true",
        help="print where the wall clock went (env, predict, planning, MPC, video, report); "
        "results.json always holds it",
    )


def config_from_args(args: argparse.Namespace) -> BenchmarkConfig:
    """The run's :class:`BenchmarkConfig` from parsed options (``--quick`` fills what was not given)."""
    if args.policies is not None and not all(name.strip() for name in args.policies):
        raise UsageError(
            f"--policies: an empty name in {args.policies!r}; give scripted, a shipped policy's name, "
            "a .zip path or module:factory"
        )
    # "is None", not "or": a given 0 is refused by check(), never replaced by the default
    episodes = args.episodes
    if episodes is None:
        episodes = QUICK_EPISODES if args.quick else DEFAULT_EPISODES
    gust_seconds = args.gust_seconds
    if gust_seconds is None:
        gust_seconds = QUICK_GUST_SECONDS if args.quick else gust.GUST_SECONDS
    return BenchmarkConfig(
        policies=tuple(args.policies) if args.policies else None,
        inclines=tuple(args.inclines) if args.inclines is not None else DEFAULT_INCLINES,
        episodes=episodes,
        seed=args.seed,
        randomize=args.randomize,
        wind=args.wind or args.quick,
        gust_seconds=gust_seconds,
        gust_episodes=args.gust_episodes,
        episode_seconds=args.episode_seconds,
        out=args.out,
        workers=args.workers,
        backend=args.backend,
        resume=args.resume,
        video=args.video,
        mission=args.mission,
        mission_seconds=args.mission_seconds,
        mission_episodes=args.mission_episodes,
    ).check()


def main(args: argparse.Namespace) -> int:
    """Run the benchmark from parsed options; print the tables; 2 if a policy could not be loaded or flown.

    A video that could not be made (no working OpenGL) is a note, not a failure.
    """
    from perch_gym.baselines.benchmark.report import console_summary, profile_summary

    outcome = run_benchmark(config_from_args(args), progress=sys.stderr.isatty())
    print(console_summary(outcome.results))
    if args.profile:
        print(profile_summary(outcome.results))
    for path in outcome.paths:
        print(f"wrote {path}")
    from perch_gym.baselines.benchmark.report import episode_errors

    failed = outcome.policy_errors or episode_errors(outcome.results["records"])
    return EXIT_POLICY_ERROR if failed else 0
