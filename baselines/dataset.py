"""``perch-gym dataset``: the scripted pipeline's perches as a Minari dataset.

Minari (Farama's successor to D4RL) is the format offline-RL and imitation
libraries read. This command flies :class:`~perch_gym.baselines.scripted.ScriptedPerchPolicy`
at the inclines asked for and hands the episodes to Minari's own
:func:`minari.create_dataset_from_buffers`, so the result loads with
``minari.load_dataset(dataset_id)`` and ``dataset.recover_environment()``
makes the env it was flown in.

Episode ``k`` is flown at ``inclines[k % len(inclines)]`` from the reset seed
:func:`episode_seed`, so the same arguments give the same dataset. Each
episode holds the observations (one more than the actions: the reset's and
every step's), the actions as the env applied them (clipped to its box),
rewards, terminations, truncations and, for the reset and every step, the
infos :data:`INFO_KEYS`. The env spec is ``perch_gym/Perch-v0`` with the
flown kwargs; with several inclines its ``incline_deg`` is the range they
span (a recovered env draws inclines from it), and each episode's own incline
is in its infos.

The reference scores (Minari's ``ref_min_score``/``ref_max_score``, which
:func:`minari.get_normalized_score` maps to 0 and 1) are the mean returns of
a uniform random policy and of the pipeline on the same seeds and inclines:
the first :data:`REFERENCE_EPISODES` episodes of the dataset.

The dataset is written under a hidden folder of ``MINARI_DATASETS_PATH``
(Minari's default ``~/.minari/datasets``), which Minari does not list, and
moved to its id's folder only when it is complete: an error or Ctrl-C leaves
no dataset behind under the id.

Minari's ``DataCollector`` wraps one env and copies each step with JAX (its
``create`` extra); a loop of single envs with one pipeline each, building the
episode buffers directly, needs neither and was faster here than the batched
env with one pipeline per vehicle (4 episodes of 15 s at 45 and 90 deg on 2 cores: 7.5 s against
14.6 s): the pipelines run one vehicle at a time in Python either way.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import re
import shutil
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from perch_gym.util.atomic_files import remove_abandoned_staging, staging_folder
from perch_gym.util.validation import check_number

# The folder an export writes into before its dataset is moved into place: <prefix><pid>-<random>.
STAGING = ".perch_gym-staging-"

ENV_ID = "perch_gym/Perch-v0"
ACTION_TYPES = ("rates", "attitude")  # what the scripted pipeline flies
INFO_KEYS = ("incline_deg", "perched", "power_w", "is_success", "crashed")
REFERENCE_EPISODES = 100  # Minari's default num_episodes_average_score
MAX_EPISODES = 100_000
MAX_SEED = 10_000
# Reset seeds start here (plus MAX_EPISODES per --seed), clear of the training evaluations'
# (seed + 10,000 .. 30,049) and of the first ten seeds of imitation runs (1,000,000 + 100,000 per seed).
SEED_BASE = 2_000_000
FLUSH_EVERY = 100  # episodes held in memory before they are written
ALGORITHM_NAME = "perch_gym scripted pipeline (MINCO trajectory, MPC on OSQP, throttle search)"
CODE_REFERENCE = "perch_gym {version}: modules perch_gym.baselines.dataset and perch_gym.baselines.scripted"


@dataclass(frozen=True)
class DatasetRequest:
    """What to fly and where to write it (checked on construction).

    Attributes:
        dataset_id: the Minari id, ``(namespace/)name-v<version>``.
        inclines: board inclines, deg, each in [0, 180]; episode k flies ``inclines[k % len]``.
        episodes: episodes in all, in [1, :data:`MAX_EPISODES`].
        randomize: domain randomisation at each reset.
        action_type: ``"rates"`` or ``"attitude"``.
        episode_seconds: each episode's time limit, s, in [0.1, 600] (the env's ``max_episode_seconds``).
        seed: picks the reset seeds, in [0, :data:`MAX_SEED`].
        author, author_email: the dataset's author metadata (None: left out).

    """

    dataset_id: str
    inclines: tuple[float, ...]
    episodes: int
    randomize: bool = False
    action_type: str = "rates"
    episode_seconds: float = 15.0
    seed: int = 0
    author: str | None = None
    author_email: str | None = None

    def __post_init__(self) -> None:
        _check_dataset_id(self.dataset_id)
        if not self.inclines:
            raise ValueError("--inclines must name at least one incline in [0, 180] deg")
        for incline in self.inclines:
            check_number("--inclines", incline, 0.0, 180.0)
        _check_integer("--episodes", self.episodes, 1, MAX_EPISODES)
        _check_integer("--seed", self.seed, 0, MAX_SEED)
        if self.action_type not in ACTION_TYPES:
            raise ValueError(f"--action-type must be one of {ACTION_TYPES}, got {self.action_type!r}")
        check_number("--episode-seconds", self.episode_seconds, 0.1, 600.0)

    def env_kwargs(self) -> dict[str, Any]:
        """The ``perch_gym/Perch-v0`` kwargs of the dataset's env spec (JSON types only)."""
        lo, hi = min(self.inclines), max(self.inclines)
        return {
            "incline_deg": float(lo) if lo == hi else [float(lo), float(hi)],
            "action_type": self.action_type,
            "randomize": bool(self.randomize),
            "max_episode_seconds": float(self.episode_seconds),
        }

    def incline(self, episode: int) -> float:
        """The incline of episode ``episode``, deg."""
        return float(self.inclines[episode % len(self.inclines)])


def _check_integer(name: str, value: Any, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not lo <= value <= hi:
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")
    return int(value)


def _check_dataset_id(dataset_id: str) -> None:
    from minari.dataset.minari_dataset import parse_dataset_id

    if not isinstance(dataset_id, str) or not re.search(r"-v\d+$", dataset_id):
        raise ValueError(
            f"--dataset-id must end in a version, -v<N> (e.g. perch_gym/wall-v0), got {dataset_id!r}"
        )
    try:
        parse_dataset_id(dataset_id)
    except ValueError as error:
        raise ValueError(f"--dataset-id {dataset_id!r} is not a Minari id ({error})") from None


def episode_seed(seed: int, episode: int) -> int:
    """The reset seed of episode ``episode`` of a dataset made with ``--seed seed``."""
    return SEED_BASE + MAX_EPISODES * seed + episode


def env_spec(request: DatasetRequest) -> Any:
    """The env spec a dataset records: ``perch_gym/Perch-v0`` with the flown kwargs."""
    import gymnasium as gym

    import perch_gym  # noqa: F401 - registers the ids

    spec = gym.spec(ENV_ID)
    return dataclasses.replace(spec, kwargs={**spec.kwargs, **request.env_kwargs()})


# ------------------------------------------------------------------- flying
def _selected_info(info: dict[str, Any]) -> dict[str, Any]:
    return {key: info[key] for key in INFO_KEYS}


def fly_episode(env: Any, policy: Any, seed: int, incline: float, episode_id: int) -> Any:
    """One episode of ``policy`` (SB3 ``predict``) at ``incline`` from ``reset(seed)``, as a Minari buffer."""
    from minari.data_collector import EpisodeBuffer

    env.unwrapped.configure_start(incline_deg=incline)
    obs, info = env.reset(seed=int(seed))
    if hasattr(policy, "reset"):
        policy.reset()
    observations, actions, rewards, terminations, truncations = [obs], [], [], [], []
    infos = [_selected_info(info)]
    state, start = None, True  # a recurrent policy's memory (SB3's protocol), cleared at the start
    while True:
        action, state = policy.predict(obs, state, np.array([start]), deterministic=True)
        start = False
        applied = np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)  # as the env applies it
        obs, reward, terminated, truncated, info = env.step(applied)
        observations.append(obs)
        actions.append(applied)
        rewards.append(float(reward))
        terminations.append(bool(terminated))
        truncations.append(bool(truncated))
        infos.append(_selected_info(info))
        if terminated or truncated:
            break
    return EpisodeBuffer(
        id=episode_id,
        seed=int(seed),
        observations=np.asarray(observations, dtype=np.float32),
        actions=np.asarray(actions, dtype=np.float32),
        rewards=np.asarray(rewards, dtype=np.float64),
        terminations=np.asarray(terminations, dtype=bool),
        truncations=np.asarray(truncations, dtype=bool),
        infos={key: np.asarray([i[key] for i in infos]) for key in INFO_KEYS},
    )


class UniformRandomPolicy:
    """Uniform actions in the env's box, from its own generator (Minari's reference minimum)."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ):
        """A uniform action in [-1, 1]^4 (the observation is not read)."""
        return self.rng.uniform(-1.0, 1.0, 4).astype(np.float32), state


def reference_scores(env: Any, request: DatasetRequest, pipeline_returns: list[float]) -> dict[str, Any]:
    """Minari's reference scores: mean returns of a random policy and of the pipeline on the same episodes."""
    count = len(pipeline_returns)
    random_returns = []
    for k in range(count):
        seed = episode_seed(request.seed, k)
        buffer = fly_episode(env, UniformRandomPolicy(seed), seed, request.incline(k), k)
        random_returns.append(float(np.sum(buffer.rewards)))
    return {
        "ref_min_score": float(np.mean(random_returns)),
        "ref_max_score": float(np.mean(pipeline_returns)),
        "num_episodes_average_score": count,
    }


# ------------------------------------------------------------------- writing
def _datasets_root() -> Path:
    from minari.storage.datasets_root_dir import get_dataset_path

    return Path(get_dataset_path())


def final_path(dataset_id: str) -> Path:
    """The folder where Minari looks for ``dataset_id`` (under ``MINARI_DATASETS_PATH``)."""
    return _datasets_root() / dataset_id


def check_free(dataset_id: str) -> None:
    """Raise ValueError naming ``--dataset-id`` if a dataset (or anything) lies at its folder already."""
    target = final_path(dataset_id)
    if target.exists():
        raise ValueError(
            f"--dataset-id {dataset_id}: a dataset already exists at {target} "
            "(pick another name or version, or remove it with `minari delete`)"
        )


class _DatasetsPathAt:
    """Point ``MINARI_DATASETS_PATH`` at ``path`` inside the block (Minari reads it at each call)."""

    def __init__(self, path: Path) -> None:
        self.path, self.before = str(path), None

    def __enter__(self) -> None:
        self.before = os.environ.get("MINARI_DATASETS_PATH")
        os.environ["MINARI_DATASETS_PATH"] = self.path

    def __exit__(self, *exc: Any) -> None:
        if self.before is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = self.before


def _description(request: DatasetRequest, scores: dict[str, Any]) -> str:
    inclines = ", ".join(f"{a:g}" for a in request.inclines)
    return (
        f"The perch_gym scripted perching pipeline flown on {ENV_ID} ({request.action_type} actions, "
        f"domain randomisation {'on' if request.randomize else 'off'}, "
        f"{request.episode_seconds:g} s episodes): "
        f"{request.episodes} episodes, episode k at incline [{inclines}][k mod {len(request.inclines)}] deg. "
        f"Actions are as the env applied them (clipped to [-1, 1]). Infos, for the reset and every step: "
        f"{', '.join(INFO_KEYS)}. Reference scores: mean return of uniform random actions (min) and of the "
        f"pipeline (max) on the first {scores['num_episodes_average_score']} episodes' seeds and inclines."
    )


def make_dataset(request: DatasetRequest, progress: Any = None) -> Any:
    """Fly the pipeline, write the Minari dataset under its id; return it as ``minari.load_dataset`` loads it.

    ``progress`` (a tqdm-like ``update(n)``) advances once per episode flown.

    Raises:
        ValueError: the id is taken already (before anything is flown).

    """
    import gymnasium as gym
    import minari

    from perch_gym.baselines.scripted import ScriptedPerchPolicy

    check_free(request.dataset_id)
    spec = env_spec(request)
    env = gym.make(spec)
    policy = ScriptedPerchPolicy(env)
    root = _datasets_root()
    remove_abandoned_staging(root, STAGING)  # left by an export that was killed
    staging = staging_folder(root, STAGING)
    try:
        dataset, returns = None, []
        for first in range(0, request.episodes, FLUSH_EVERY):
            buffers = []
            for k in range(first, min(first + FLUSH_EVERY, request.episodes)):
                buffers.append(fly_episode(env, policy, episode_seed(request.seed, k), request.incline(k), k))
                returns.append(float(np.sum(buffers[-1].rewards)))
                if progress is not None:
                    progress.update(1)
            with _DatasetsPathAt(staging):
                if dataset is None:  # the first flush holds the reference episodes (FLUSH_EVERY >= them)
                    scores = reference_scores(env, request, returns[:REFERENCE_EPISODES])
                    dataset = _create(request, spec, buffers, scores)
                else:
                    dataset.update_dataset_from_buffer(buffers)
        env.close()
        _move_into_place(staging / request.dataset_id, request.dataset_id)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return minari.load_dataset(request.dataset_id)


def _create(request: DatasetRequest, spec: Any, buffers: list[Any], scores: dict[str, Any]) -> Any:
    """The dataset from its first episodes, by ``minari.create_dataset_from_buffers``."""
    import minari

    import perch_gym

    with warnings.catch_warnings():
        # Minari warns of every metadata field left None; the author's are the user's choice.
        warnings.filterwarnings("ignore", message="`author", category=UserWarning)
        return minari.create_dataset_from_buffers(
            dataset_id=request.dataset_id,
            buffer=buffers,
            env=spec,
            eval_env=spec,
            algorithm_name=ALGORITHM_NAME,
            author=request.author,
            author_email=request.author_email,
            code_permalink=CODE_REFERENCE.format(version=perch_gym.__version__),
            description=_description(request, scores),
            requirements=[f"perch_gym=={perch_gym.__version__}"],
            **scores,
        )


def _move_into_place(built: Path, dataset_id: str) -> None:
    """Move the finished dataset folder to its id's folder (one rename), making its namespace if new."""
    from minari.dataset.minari_dataset import parse_dataset_id
    from minari.namespace import create_namespace, list_local_namespaces

    namespace = parse_dataset_id(dataset_id)[0]
    if namespace is not None and namespace not in list_local_namespaces():
        create_namespace(namespace)
    target = final_path(dataset_id)
    target.parent.mkdir(parents=True, exist_ok=True)
    os.rename(built, target)  # fails, rather than merges, if the id appeared meanwhile


# ------------------------------------------------------------------- command
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``perch-gym dataset``'s options."""
    parser.add_argument(
        "--inclines", nargs="+", type=float, required=True, help="board inclines, deg, each in [0, 180]"
    )
    parser.add_argument(
        "--episodes",
        type=int,
        required=True,
        help=f"episodes in all (spread over the inclines), 1..{MAX_EPISODES}",
    )
    parser.add_argument(
        "--dataset-id",
        required=True,
        help="Minari id, e.g. perch_gym/wall-v0 (written under MINARI_DATASETS_PATH)",
    )
    parser.add_argument(
        "--randomize", action=argparse.BooleanOptionalAction, default=False, help="domain randomisation"
    )
    parser.add_argument("--action-type", choices=ACTION_TYPES, default="rates", help="the env's action type")
    parser.add_argument(
        "--episode-seconds", type=float, default=15.0, help="each episode's time limit, s, in [0.1, 600]"
    )
    parser.add_argument("--seed", type=int, default=0, help=f"picks the reset seeds, 0..{MAX_SEED}")
    parser.add_argument("--author", default=None, help="the dataset's author (Minari metadata)")
    parser.add_argument("--author-email", default=None, help="the author's contact (Minari metadata)")


def request_from_args(args: argparse.Namespace) -> DatasetRequest:
    """The checked :class:`DatasetRequest` of parsed options (raises ValueError naming the option)."""
    return DatasetRequest(
        dataset_id=args.dataset_id,
        inclines=tuple(args.inclines),
        episodes=args.episodes,
        randomize=args.randomize,
        action_type=args.action_type,
        episode_seconds=args.episode_seconds,
        seed=args.seed,
        author=args.author,
        author_email=args.author_email,
    )


def summary(dataset: Any) -> str:
    """One paragraph on a made dataset: id, size, success rate, reference scores."""
    successes = [bool(e.infos["is_success"][-1]) for e in dataset.iterate_episodes()]
    meta = dataset.storage.metadata
    return (
        f"{dataset.id}: {dataset.total_episodes} episodes, {dataset.total_steps:,} steps, "
        f"{meta['dataset_size']} MB; the pipeline succeeded in {sum(successes)} of {len(successes)}; "
        f"reference returns: random {meta['ref_min_score']:.2f}, pipeline {meta['ref_max_score']:.2f}"
    )


def main(args: argparse.Namespace) -> int:
    """Entry point of ``perch-gym dataset``: exit 0 on success, 2 on a bad argument."""
    try:
        import h5py  # noqa: F401
        import minari  # noqa: F401
    except ImportError as error:
        print(f"perch-gym dataset needs Minari: pip install 'perch_gym[dataset]' ({error})", file=sys.stderr)
        return 2
    try:
        request = request_from_args(args)
        check_free(request.dataset_id)
    except ValueError as error:
        print(f"perch-gym dataset: error: {error}", file=sys.stderr)
        return 2
    from tqdm import tqdm

    with tqdm(total=request.episodes, desc="dataset", unit="episode", disable=not sys.stderr.isatty()) as bar:
        dataset = make_dataset(request, progress=bar)
    print(summary(dataset))
    print(f"wrote {final_path(request.dataset_id)}")
    return 0
