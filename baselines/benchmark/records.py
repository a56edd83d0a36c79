"""The typed records the benchmark's stages hand each other: what to run, which policies, what came of it.

:class:`BenchmarkConfig` (the CLI's options) goes from the command to the
runner; :class:`PolicyEntry` is one policy asked for, resolved; the runner's
:class:`RunOutcome` (the episodes flown or read from the cache, and the
wall clock, split as :func:`new_profile`) goes to :mod:`.report`, which
builds ``results.json`` from the two.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from perch_gym.baselines.benchmark import gust
from perch_gym.util.validation import UsageError, check_option

BACKENDS = ("local", "ray")
DEFAULT_INCLINES = (0.0, 45.0, 90.0, 135.0, 180.0)
DEFAULT_EPISODES = 20
MISSION_SECONDS = 30.0  # the mission condition: perch and stay perched this long from the start
# The parts of a run's wall clock (results.json's "profile"), seconds.
PROFILE_PARTS = ("env_s", "predict_s", "planning_s", "mpc_s", "video_s", "other_s")


def new_profile() -> dict[str, float]:
    """An empty wall-clock split (every part of :data:`PROFILE_PARTS` at 0 s)."""
    return dict.fromkeys(PROFILE_PARTS, 0.0)


@dataclass(frozen=True)
class BenchmarkConfig:
    """What one benchmark run evaluates (the CLI's options)."""

    policies: tuple[str, ...] | None = None  # None: scripted + every shipped policy
    inclines: tuple[float, ...] = DEFAULT_INCLINES
    episodes: int = DEFAULT_EPISODES
    gust_episodes: int | None = None  # None: ``episodes``; fewer keeps a slow policy's run short
    seed: int = 0
    randomize: bool = True
    wind: bool = False
    gust_seconds: float = gust.GUST_SECONDS
    episode_seconds: float | None = None  # None: the env's default
    out: str = "out/benchmark"
    workers: int = 1
    backend: str = "local"
    resume: bool = False
    video: bool = True
    mission: bool = False  # the mission condition (energy to perch and stay perched mission_seconds)
    mission_seconds: float = MISSION_SECONDS
    mission_episodes: int | None = None  # None: ``episodes``

    def check(self) -> BenchmarkConfig:
        """Return self, or raise UsageError naming the option and its allowed range."""
        if not self.inclines:
            raise UsageError("--inclines must name at least one incline in [0, 180] deg")
        for angle in self.inclines:
            check_option("--inclines", angle, 0.0, 180.0)
        check_option("--episodes", self.episodes, 1, 100_000, integer=True)
        check_option("--seed", self.seed, 0, 2**31 - 1, integer=True)
        check_option("--gust-seconds", self.gust_seconds, 0.1, 600.0)
        if self.gust_episodes is not None:
            check_option("--gust-episodes", self.gust_episodes, 1, 100_000, integer=True)
        if self.episode_seconds is not None:
            check_option("--episode-seconds", self.episode_seconds, 0.1, 600.0)
        check_option("--mission-seconds", self.mission_seconds, 1.0, 600.0)
        if self.mission_episodes is not None:
            check_option("--mission-episodes", self.mission_episodes, 1, 100_000, integer=True)
        check_option("--workers", self.workers, 1, 1024, integer=True)
        if self.backend not in BACKENDS:
            raise UsageError(f"--backend must be one of {BACKENDS}, got {self.backend!r}")
        return self


@dataclass
class PolicyEntry:
    """A policy the benchmark was asked for, resolved (or the reason it could not be)."""

    name: str
    source: str = ""
    action_type: str = "rates"
    trained_on: str | None = None  # the env id of its card
    trained_at_deg: float | None = None
    digest: str = ""  # of the policy file: a changed file invalidates its cached episodes
    error: str | None = None  # a file that is missing or not a loadable policy
    unavailable: str | None = None  # the scripted policy, not installed


@dataclass
class RunOutcome:
    """What :func:`run_benchmark` did."""

    episodes: list[dict[str, Any]] = field(default_factory=list)
    policies: list[PolicyEntry] = field(default_factory=list)
    computed: int = 0
    cached: int = 0
    wall_clock_s: float = 0.0
    paths: list[Path] = field(default_factory=list)
    results: dict[str, Any] = field(default_factory=dict)  # results.json's content
    profile: dict[str, float] = field(default_factory=new_profile)  # summed over the batches run

    @property
    def policy_errors(self) -> list[str]:
        """One line per policy that could not be loaded."""
        return [f"{p.name}: {p.error}" for p in self.policies if p.error]


__all__ = [
    "BACKENDS",
    "PROFILE_PARTS",
    "BenchmarkConfig",
    "PolicyEntry",
    "RunOutcome",
    "new_profile",
]
