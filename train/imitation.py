"""``perch-gym imitate``: DAgger from the scripted pipeline into an SB3 PPO policy.

The scripted pipeline (:class:`~perch_gym.baselines.scripted.ScriptedPerchPolicy`)
perches on the wall and the ground where PPO from scratch did not learn to.
DAgger (Ross, Gordon and Bagnell, AISTATS 2011) turns it into a network that
reads the same observation: round 0 fits the network to the pipeline's own
episodes; every later round flies the network (in the first rounds mixed with
the pipeline), labels each state it reaches with the action the pipeline would
take there, adds those states to the data and refits. The pipeline keeps its
phase machine running on the visited observations, so its labels are the
corrections it would make from there.

The network is the actor of an SB3 ``PPO`` ``MlpPolicy`` (its mean action,
fitted by least squares), or with ``--student lstm`` of an sb3-contrib
``RecurrentPPO`` (an LSTM before the MLP, fitted over whole episodes by
truncated back-propagation through time, :mod:`.sequence_fit`), with the
observation normalisation in a ``VecNormalize`` file beside it, so the result
loads with :func:`perch_gym.policies.load_policy` and is fine-tuned by
``perch-gym train --init-from`` (``--algo recurrentppo`` for the LSTM).
One run lives in one folder (``--out``): ``data.npz`` (every labelled state
and each episode's length), ``state.json``, ``progress.csv`` (the
same columns as a training run's, one row per round), ``model.zip``,
``model.vecnormalize.npz`` and the card ``model.json``, and ``rounds/round_<k>.zip``,
the network that flew round k (the same normalisation). Every file is written
atomically and ``state.json`` last: ``--resume`` goes on from the last round
it records, with the labelled states it counts. ``--dataset`` takes round 0's
episodes from a Minari dataset made by ``perch-gym dataset`` instead of flying
them; with ``--rounds 0`` the run is behaviour cloning from that dataset alone.
"""

from __future__ import annotations

import argparse
import io
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from perch_gym.cli_checks import (
    HelpFormatter,
    check_env,
    check_env_id,
    check_file,
    check_seed,
    parse_env_kwargs,
)
from perch_gym.envs.observation import OBS_SIZE
from perch_gym.sb3.memory import ObservationHistory
from perch_gym.train.action_loss import actor_parameters, perched_weights, weighted_action_error
from perch_gym.train.hold_labels import HOLD_LABELS, fraction_held, relabel_still
from perch_gym.train.run_files import (
    algorithm_kwargs,
    evaluation_markdown,
    inputs_markdown,
    jsonable,
    load_hyperparams,
    model_bytes,
    read_saved_run,
    restore_arguments,
    run_command,
    unit_variance_where_constant,
    write_card,
)
from perch_gym.train.sequence_fit import fit_recurrent_actor
from perch_gym.util.atomic_files import write_bytes_atomic, write_csv_atomic, write_json_atomic
from perch_gym.util.validation import UsageError, check_number, check_option

HYPERPARAMS_FILE = Path(__file__).resolve().parent / "hyperparams" / "ppo_imitation.yml"
# The students: the SB3 algorithm whose actor is fitted, and its hyperparameter file.
STUDENTS = {
    "mlp": ("ppo", HYPERPARAMS_FILE),
    "lstm": ("recurrentppo", HYPERPARAMS_FILE.with_name("recurrentppo_imitation.yml")),
}
DEFAULT_ENV = "perch_gym/PerchWall-v0"
DEFAULT_ENV_KWARGS = {"action_type": "rates", "randomize": True}
# Seeds of the episodes flown while imitating start here (plus 100,000 per --seed),
# clear of the evaluation seeds that training runs and cards use (seed + 10,000 .. 30,049).
SEED_BASE = 1_000_000
STATE_FILE = "state.json"
# The arguments --resume takes from state.json (the others, --rounds among them, stay the
# command line's), and those of them that runs made before --perched-weight and --dataset lack.
RESUMED_KEYS = ("env", "env_kwargs", "seed", "hyperparams_file", "expert_episodes", "episodes_per_round")
RESUMED_IF_SAVED = (
    "perched_weight", "dataset", "hold_labels", "hold_margin", "hold_slide_gain", "student", "window",
    "mixed_rounds", "expert_share", "share_step", "share_floor", "first_epochs", "epochs", "lr_decay",
    "batch_episodes", "history",
)  # fmt: skip
# The schedule's fields that have a command-line option of the same name.
SCHEDULE_OPTIONS = (
    "rounds", "expert_episodes", "episodes_per_round", "mixed_rounds", "expert_share", "share_step",
    "share_floor", "first_epochs", "epochs", "lr_decay", "perched_weight", "hold_labels", "hold_margin",
    "hold_slide_gain", "student", "window", "batch_episodes", "max_minutes", "final_epochs", "halve_every",
    "history",
)  # fmt: skip


@dataclass(frozen=True)
class ImitationConfig:
    """The DAgger schedule and the least-squares fit.

    Attributes:
        rounds: rounds after round 0 (each: fly, label, refit).
        expert_episodes: the pipeline's own episodes of round 0.
        episodes_per_round: episodes flown by the network in each later round.
        mixed_rounds: in this many first rounds, each step is flown by the
            pipeline with a probability (early networks crash within a second
            and would show the pipeline few useful states): ``expert_share``
            in round 1, ``share_step`` less in each round after, never below
            ``share_floor``; after them, ``share_floor``.
        expert_share, share_step, share_floor: that probability's schedule.
        first_epochs, epochs: passes over the data in round 0 and in later rounds.
        lr_decay: the learning rate of round r's fit is ``learning_rate * lr_decay**(r - 1)``.
        max_minutes: no new round starts once the run's wall clock has passed this (then the final fit).
        batch_size, learning_rate: the Adam fit of the mean action.
        final_epochs, halve_every: after the last round, a longer fit on all
            the data with the learning rate halved every ``halve_every``
            epochs (on the wall: 62% success before it, 82% after, 30 epochs).
        perched_weight: the fit's weight of states with all four pads on the
            plane, against 1 for the rest. Perched states are three quarters
            of the data, but the crashes happen in flight (the ground's flip).
        hold_labels: ``"pipeline"``, the pipeline's own actions throughout;
            ``"hindsight"``, still states on four pads labelled with the
            throttle the pipeline holds at in the end on that vehicle
            (:mod:`.hold_labels`).
        hold_margin: with ``hindsight`` labels, added to the held thrust
            fraction where the rotors turn: the network learns the mean hold
            over vehicles, and those that need more slip.
        hold_slide_gain: with ``hindsight`` labels, > 0 labels every
            four-pad state below 0.3 m/s with the hold plus this many times
            the speed (per m/s) instead of a sharp step to the push.
        student: ``"mlp"`` (PPO's MlpPolicy) or ``"lstm"`` (RecurrentPPO's MlpLstmPolicy).
        history: with the ``mlp`` student, the observations it reads side by side (as
            ``perch-gym train --history``; 1: the current one).
        batch_episodes, window: the LSTM's fit: whole episodes per batch, and
            steps per back-propagation window (``batch_size`` is the MLP's).

    """

    rounds: int = 12
    expert_episodes: int = 60
    episodes_per_round: int = 20
    mixed_rounds: int = 2
    expert_share: float = 0.3
    share_step: float = 0.0
    share_floor: float = 0.0
    first_epochs: int = 30
    epochs: int = 8
    lr_decay: float = 1.0
    max_minutes: float = 1e6
    batch_size: int = 1024
    learning_rate: float = 1e-3
    final_epochs: int = 30
    halve_every: int = 5
    perched_weight: float = 1.0
    hold_labels: str = "pipeline"
    hold_margin: float = 0.0
    hold_slide_gain: float = 0.0
    student: str = "mlp"
    batch_episodes: int = 8
    window: int = 100
    history: int = 1

    def __post_init__(self) -> None:
        for name, lo, hi in (
            ("rounds", 0, 1000),
            ("expert_episodes", 1, 100_000),
            ("episodes_per_round", 1, 100_000),
            ("mixed_rounds", 0, 1000),
            ("first_epochs", 1, 10_000),
            ("final_epochs", 1, 10_000),
            ("halve_every", 1, 10_000),
            ("epochs", 1, 10_000),
            ("batch_size", 1, 1_000_000),
            ("batch_episodes", 1, 10_000),
            ("window", 1, 100_000),
            ("history", 1, 1000),
        ):
            value = getattr(self, name)
            if not (isinstance(value, int) and lo <= value <= hi):
                raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")
        check_number("expert_share", self.expert_share, 0.0, 1.0)
        check_number("share_step", self.share_step, 0.0, 1.0)
        check_number("share_floor", self.share_floor, 0.0, 1.0)
        check_number("lr_decay", self.lr_decay, 0.01, 1.0)
        check_number("max_minutes", self.max_minutes, 0.1, 1e6)
        check_number("learning_rate", self.learning_rate, 1e-7, 1.0)
        check_number("perched_weight", self.perched_weight, 1e-3, 1.0)
        if self.hold_labels not in HOLD_LABELS:
            raise ValueError(f"hold_labels must be one of {HOLD_LABELS}, got {self.hold_labels!r}")
        check_number("hold_margin", self.hold_margin, 0.0, 0.5)
        check_number("hold_slide_gain", self.hold_slide_gain, 0.0, 100.0)
        if self.student not in STUDENTS:
            raise ValueError(f"student must be one of {tuple(STUDENTS)}, got {self.student!r}")
        if self.history > 1 and self.student != "mlp":
            raise ValueError(
                f"history works with the mlp student (the LSTM keeps its own memory), got {self.history}"
            )

    def expert_share_in(self, round_number: int) -> float:
        """The probability that the pipeline flies a step of round ``round_number`` (1, 2, ...)."""
        if round_number > self.mixed_rounds:
            return self.share_floor
        return max(self.share_floor, self.expert_share - self.share_step * (round_number - 1))


def fly_episode(
    env: Any,
    expert: Any,
    seed: int,
    learner: Any = None,
    expert_share: float = 1.0,
    rng: np.random.Generator | None = None,
) -> dict[str, Any]:
    """One episode: every observation with the pipeline's action for it; who flies is the rule below.

    Each step is flown by the pipeline with probability ``expert_share`` and
    otherwise by ``learner``, a function of the observation and whether it is
    the episode's first; without a learner the pipeline flies throughout. The
    learner sees every observation, also where the pipeline flies, so that a
    recurrent one's memory follows the whole episode.
    """
    obs, _ = env.reset(seed=int(seed))
    expert.reset()
    observations, labels, episode_return = [], [], 0.0
    while True:
        label, _ = expert.predict(obs)
        own = None if learner is None else learner(obs, not observations)
        observations.append(np.asarray(obs, dtype=np.float32))
        labels.append(np.asarray(label, dtype=np.float32))
        flown = label
        if learner is not None and (expert_share <= 0.0 or rng.random() >= expert_share):
            flown = own
        obs, reward, terminated, truncated, info = env.step(flown)
        episode_return += float(reward)
        if terminated or truncated:
            break
    return {
        "observations": np.array(observations),
        "labels": np.array(labels),
        "success": bool(info.get("is_success", False)),
        "crashed": bool(info.get("crashed", False)),
        "return": episode_return,
    }


def held_fraction(env: Any, expert: Any, seed: int) -> float | None:
    """Fly the pipeline alone on ``seed``; the thrust fraction it holds at in the end, or None.

    None where the episode did not end perched or the search had not reached
    its hold; 0 with the rotors off (:func:`.hold_labels.fraction_held`).
    """
    return fraction_held(expert, fly_episode(env, expert, seed)["success"])


def fit_actor(
    model: Any,
    normalise: Any,
    observations: np.ndarray,
    labels: np.ndarray,
    epochs: int,
    batch_size: int,
    learning_rate: float,
    seed: int,
    weights: np.ndarray | None = None,
) -> float:
    """Least-squares fit of the PPO policy's mean action to the labels; return the last epoch's mean loss.

    ``weights`` (one per state, default all 1) weigh each state's squared error.
    """
    import torch

    policy = model.policy
    generator = torch.Generator().manual_seed(int(seed))
    x = torch.as_tensor(normalise(observations), dtype=torch.float32)
    y = torch.as_tensor(np.clip(labels, -1.0, 1.0), dtype=torch.float32)  # the env clips its actions
    w = torch.as_tensor(np.ones(len(x)) if weights is None else weights, dtype=torch.float32)
    optimiser = torch.optim.Adam(actor_parameters(policy), lr=learning_rate)
    policy.set_training_mode(True)
    loss_sum = 0.0
    for _ in range(epochs):
        order = torch.randperm(len(x), generator=generator)
        loss_sum = 0.0
        for start in range(0, len(x), batch_size):
            batch = order[start : start + batch_size]
            loss = weighted_action_error(policy, x[batch], y[batch], w[batch])
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            loss_sum += loss.item() * len(batch)
    policy.set_training_mode(False)
    return loss_sum / len(x)


def episodes_from_dataset(dataset_id: str) -> tuple[list[dict[str, Any]], Any]:
    """A Minari dataset's episodes as :func:`fly_episode` returns them, and the dataset's env spec.

    Each episode's states are its observations but the last (the one after
    the final action), labelled with the actions taken there.

    Raises:
        ImportError: Minari is not installed.
        ValueError: no such dataset, or not one of a perch_gym env (the message names ``--dataset``).

    """
    try:
        import minari
    except ImportError as error:
        raise UsageError(f"--dataset needs Minari: pip install 'perch_gym[dataset]' ({error})") from None
    try:
        dataset = minari.load_dataset(dataset_id)
    except (FileNotFoundError, ValueError) as error:
        raise UsageError(f"--dataset {dataset_id}: {error}") from None
    spec = dataset.spec.env_spec
    obs_shape, action_shape = dataset.observation_space.shape, dataset.action_space.shape
    if (
        spec is None
        or not spec.id.startswith("perch_gym/")
        or obs_shape != (OBS_SIZE,)
        or action_shape != (4,)
    ):
        raise UsageError(
            f"--dataset {dataset_id} is not a perch_gym dataset (env {getattr(spec, 'id', None)}, "
            f"observations {obs_shape}, actions {action_shape})"
        )
    episodes = [
        {
            "observations": np.asarray(e.observations[:-1], dtype=np.float32),
            "labels": np.asarray(e.actions, dtype=np.float32),
            "return": float(np.sum(e.rewards)),
        }
        for e in dataset.iterate_episodes()
    ]
    return episodes, spec


def _round_zero_from_dataset(args: argparse.Namespace) -> list[dict[str, Any]]:
    """Load ``--dataset``; the env and its kwargs default to the dataset's; its action type must match."""
    episodes, spec = episodes_from_dataset(args.dataset)
    own = {} if args.env else dict(spec.kwargs)
    args.env = args.env or spec.id
    args.env_kwargs = {**DEFAULT_ENV_KWARGS, **own, **parse_env_kwargs(args.env_kwargs)}
    flown = spec.kwargs.get("action_type", "rates")
    if args.env_kwargs["action_type"] != flown:
        raise ValueError(
            f"--dataset {args.dataset} was flown with action_type {flown!r}, "
            f"but the env here has {args.env_kwargs['action_type']!r} (see --env-kwargs)"
        )
    args.expert_episodes = len(episodes)
    return episodes


# The rounds' schedule, as options: (field of ImitationConfig, type, help).
_SCHEDULE_HELP = (
    ("mixed_rounds", int, "rounds in which the pipeline flies a share of the steps"),
    ("expert_share", float, "the pipeline's share of the steps in round 1, in [0, 1]"),
    ("share_step", float, "how much less the pipeline's share is in each mixed round after the first"),
    ("share_floor", float, "the least share of the pipeline, also after the mixed rounds, in [0, 1]"),
    ("first_epochs", int, "passes over the data in round 1's fit"),
    ("epochs", int, "passes over the data in each later round's fit"),
    ("lr_decay", float, "round r's fit has the learning rate times lr_decay^(r-1), in [0.01, 1]"),
    ("max_minutes", float, "no new round starts after this much wall clock (then the final fit)"),
    ("batch_episodes", int, "with --student lstm: whole episodes per batch of the fit"),
    ("final_epochs", int, "passes over all the data in the final fit, after the last round"),
    ("halve_every", int, "the final fit halves its learning rate every this many epochs"),
    (
        "history",
        int,
        "with --student mlp: the observations the network reads side by side, the newest "
        "last (as perch-gym train --history)",
    ),
)


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    """The arguments of ``perch-gym imitate``."""
    parser = parser or argparse.ArgumentParser(
        prog="perch-gym imitate",
        description=__doc__.split("\n\n")[0].replace("``", ""),
        formatter_class=HelpFormatter,
    )
    parser.add_argument(
        "--env", default=None, help=f"a perch_gym id (default: the --dataset's, else {DEFAULT_ENV})"
    )
    parser.add_argument(
        "--env-kwargs",
        default=None,
        help='JSON over the defaults: the --dataset\'s env kwargs, else {"action_type": "rates", '
        '"randomize": true} (the pipeline flies rates)',
    )
    parser.add_argument(
        "--dataset",
        default=None,
        help="a Minari dataset id (perch-gym dataset): its episodes are round 0's, instead of flying "
        "--expert-episodes (--rounds 0: behaviour cloning from it alone)",
    )
    parser.add_argument(
        "--hyperparams",
        default=None,
        help=f"rl-zoo3-format YAML (default: {HYPERPARAMS_FILE.name}; "
        f"with --student lstm, {STUDENTS['lstm'][1].name})",
    )
    parser.add_argument(
        "--rounds",
        type=int,
        default=ImitationConfig.rounds,
        help="DAgger rounds after round 0 (0: behaviour cloning of the expert's episodes only)",
    )
    parser.add_argument(
        "--expert-episodes",
        type=int,
        default=ImitationConfig.expert_episodes,
        help="episodes the pipeline flies in round 0",
    )
    parser.add_argument(
        "--episodes-per-round", type=int, default=ImitationConfig.episodes_per_round,
        help="episodes the network flies in each later round, labelled by the pipeline",
    )  # fmt: skip
    for name, kind, text in _SCHEDULE_HELP:
        option = "--" + name.replace("_", "-")
        parser.add_argument(option, type=kind, default=getattr(ImitationConfig, name), help=text)
    parser.add_argument(
        "--perched-weight",
        type=float,
        default=ImitationConfig.perched_weight,
        help="the fit's weight of perched states (all four pads on), in [0.001, 1]; flight states weigh 1",
    )
    parser.add_argument(
        "--hold-margin",
        type=float,
        default=ImitationConfig.hold_margin,
        help="with --hold-labels hindsight: thrust fraction added to a hold where the rotors turn, "
        "in [0, 0.5]",
    )
    parser.add_argument(
        "--hold-slide-gain",
        type=float,
        default=ImitationConfig.hold_slide_gain,
        help="with --hold-labels hindsight: the hold rises by this per m/s on four pads below 0.3 m/s "
        "(0: a step to the push at 0.05 m/s)",
    )
    parser.add_argument(
        "--hold-labels",
        default=ImitationConfig.hold_labels,
        help="'pipeline' (its actions throughout) or 'hindsight': still four-pad states labelled with "
        "the throttle the pipeline holds at in the end on that vehicle (no timers)",
    )
    parser.add_argument(
        "--student",
        default=ImitationConfig.student,
        help="the network: 'mlp' (PPO's MlpPolicy) or 'lstm' (sb3-contrib RecurrentPPO: memory, fitted "
        "over whole episodes by truncated back-propagation through time)",
    )
    parser.add_argument(
        "--window",
        type=int,
        default=ImitationConfig.window,
        help="with --student lstm: steps per back-propagation window",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the episodes and the network")
    parser.add_argument("--out", default="runs/imitate", help="the run's folder")
    parser.add_argument("--resume", action="store_true", help="go on from the last finished round in --out")
    parser.add_argument("--final-episodes", type=int, default=50, help="episodes of the card's evaluation")
    return parser


def imitate(args: argparse.Namespace) -> dict[str, Any]:
    """Run (or resume) DAgger; return the card."""
    import torch

    out = Path(args.out)
    saved = read_saved_run(out, STATE_FILE, "start") if args.resume else None
    round_zero = _restore_or_start(args, saved)
    config = _checked_config(args)
    out.mkdir(parents=True, exist_ok=True)
    hyperparams = load_hyperparams(STUDENTS[config.student][0], args.env, Path(args.hyperparams_file))
    torch.manual_seed(args.seed)
    run = DaggerRun(args, config, hyperparams)
    if saved is not None:
        run.resume(saved)
    else:
        run.start(round_zero)
    run.save()
    while run.flown < config.rounds and run.elapsed() < 60.0 * config.max_minutes:
        run.fly_round()
    if not run.fitted:
        run.final_fit()
    wall = run.elapsed()
    run.close()
    return write_card(out, run.card(wall), args, STUDENTS[config.student][0], _card_markdown)


def _restore_or_start(args: argparse.Namespace, saved: dict[str, Any] | None) -> list[dict[str, Any]] | None:
    """Fill in ``args``: from the saved run on --resume, else from the defaults (and --dataset).

    Returns round 0's episodes where --dataset gives them (a new run), else None.
    """
    if saved is not None:
        kept = RESUMED_KEYS + tuple(key for key in RESUMED_IF_SAVED if key in saved["args"])
        restore_arguments(args, saved["args"], kept)
        args.rounds = max(int(args.rounds), 0)  # --rounds on resume sets the goal
        return None
    if args.dataset and args.hold_labels != "pipeline":
        raise UsageError("--hold-labels hindsight flies each seed with the pipeline: not with --dataset")
    if args.env is not None:
        check_env_id(args.env)
    parse_env_kwargs(args.env_kwargs)  # a JSON object, before a dataset is read
    if args.hyperparams is not None:
        check_file("--hyperparams", args.hyperparams)
    dataset_episodes = _round_zero_from_dataset(args) if args.dataset else None
    if not args.dataset:
        args.env = args.env or DEFAULT_ENV
        args.env_kwargs = {**DEFAULT_ENV_KWARGS, **parse_env_kwargs(args.env_kwargs)}
    check_env(args.env, args.env_kwargs)
    if args.student not in STUDENTS:
        raise UsageError(f"--student must be one of {', '.join(STUDENTS)}, got {args.student!r}")
    algorithm, default_file = STUDENTS[args.student]
    args.hyperparams_file = str(args.hyperparams or default_file)
    try:
        load_hyperparams(algorithm, args.env, Path(args.hyperparams_file))
    except ValueError as error:
        raise UsageError(f"--hyperparams: {error}") from None
    return dataset_episodes


def _checked_config(args: argparse.Namespace) -> ImitationConfig:
    """The schedule of ``args``, and its seed and card episodes checked (UsageError naming the option)."""
    try:
        config = ImitationConfig(
            **{name: getattr(args, name, getattr(ImitationConfig, name)) for name in SCHEDULE_OPTIONS}
        )
        check_option("--final-episodes", args.final_episodes, 1, 100_000, integer=True)
        check_seed(args.seed)
    except UsageError:
        raise
    except ValueError as error:  # ImitationConfig names its field: name the option instead
        field, _, rest = str(error).partition(" ")
        option = f"--{field.replace('_', '-')}" if field.isidentifier() else field
        raise UsageError(f"{option} {rest}") from None
    return config


class DaggerRun:
    """One DAgger run in ``args.out``: the labelled states, the network, the rounds flown and the clock.

    :meth:`start` (round 0) or :meth:`resume` sets the state; :meth:`save`
    writes it, ``state.json`` last; :meth:`fly_round` and :meth:`final_fit`
    move it on.
    """

    def __init__(self, args: argparse.Namespace, config: ImitationConfig, hyperparams: dict[str, Any]):
        import gymnasium as gym

        from perch_gym.baselines.scripted import ScriptedPerchPolicy
        from perch_gym.sb3 import make_perch_vec_env

        self.args, self.config, self.hyperparams, self.out = args, config, hyperparams, Path(args.out)
        self.venv = make_perch_vec_env(args.env, n_envs=1, seed=args.seed, **args.env_kwargs)
        self.env = gym.make(args.env, **args.env_kwargs)
        self.expert = ScriptedPerchPolicy(self.env)
        self.seeds = SEED_BASE + 100_000 * args.seed
        self.rng = np.random.default_rng(self.seeds)
        self.algorithm = STUDENTS[config.student][0]
        self._memory: Any = None  # the learner's memory (LSTM state or stack) in the episode it flies
        self.history = ObservationHistory(config.history, OBS_SIZE) if config.history > 1 else None
        if self.history is not None:  # the network's input: the stacked observations
            from stable_baselines3.common.vec_env import VecFrameStack

            self.venv = VecFrameStack(self.venv, config.history)

    def start(self, dataset_episodes: list[dict[str, Any]] | None) -> None:
        """Round 0: the pipeline's own episodes (flown now, or a dataset's), which fix the normalisation."""
        from perch_gym.sb3.sb3_zip import algorithm_class

        started = time.perf_counter()
        episodes = dataset_episodes or [
            self.episode(self.seeds + k) for k in range(self.config.expert_episodes)
        ]
        self.observations = np.concatenate([e["observations"] for e in episodes])
        self.labels = np.concatenate([e["labels"] for e in episodes])
        self.lengths = [len(e["labels"]) for e in episodes]
        self.normalisation = _round_zero_normalisation(self.venv, self.inputs(), self.hyperparams)
        kwargs = algorithm_kwargs(self.algorithm, self.hyperparams, self.venv.action_space.shape[0])
        policy = self.hyperparams.get("policy", "MlpPolicy")
        model_class = algorithm_class(self.algorithm)
        self.model = model_class(policy, self.normalisation, seed=self.args.seed, device="cpu", **kwargs)
        self.flown, self.fitted = 0, False
        self._start_clock(time.perf_counter() - started)
        self.rows = [_row(len(self.observations), self._elapsed_before, episodes, flown_by_expert=True)]

    def resume(self, saved: dict[str, Any]) -> None:
        """The state ``saved`` (state.json) records: its network, statistics and labelled states."""
        from perch_gym.sb3.normalisation import Normalisation
        from perch_gym.sb3.sb3_zip import load_model

        self.normalisation = Normalisation.load(self.out / "model.vecnormalize.npz").wrap(self.venv)
        self.model = load_model(
            self.out / "model.zip",
            self.algorithm,
            env=self.normalisation,
            hyperparams=self.hyperparams,
            history=self.config.history,
        )
        with np.load(
            self.out / "data.npz"
        ) as data:  # it may hold a round that state.json does not record yet
            self.observations = data["observations"][: saved["samples"]]
            self.labels = data["labels"][: saved["samples"]]
            self.lengths = _lengths_up_to(data, saved["samples"])
        self.flown, self.fitted = saved["rounds_flown"], saved["fitted"]
        self.rows = saved["rows"]
        self._start_clock(saved["wall_clock_s"])

    def _start_clock(self, elapsed_before: float) -> None:
        self._elapsed_before, self._clock_start = elapsed_before, time.perf_counter()

    def elapsed(self) -> float:
        """Wall-clock seconds of the run, round 0 and resumed parts included."""
        return self._elapsed_before + time.perf_counter() - self._clock_start

    def episode(self, seed: int, learner: Any = None, expert_share: float = 1.0) -> dict[str, Any]:
        """One labelled episode (:func:`fly_episode`), its still perched states relabelled if so set."""
        episode = fly_episode(self.env, self.expert, seed, learner, expert_share, self.rng)
        if self.config.hold_labels == "hindsight":
            if learner is None:  # the pipeline flew it: its own hold
                fraction = fraction_held(self.expert, episode["success"])
            else:
                fraction = held_fraction(self.env, self.expert, seed)
            if fraction:  # a turning rotor's hold, with the margin (rotors off stay off)
                fraction += self.config.hold_margin
            still = self.expert.config.throttle.still_speed_m_s
            episode["labels"] = relabel_still(
                episode["observations"], episode["labels"], fraction, still, self.config.hold_slide_gain
            )
        return episode

    def learner(self, obs: np.ndarray, first: bool) -> np.ndarray:
        """The network's deterministic action for one raw observation (``first``: an episode's first)."""
        start = np.array([first])
        if self.history is not None:
            stacked, self._memory = self.history.stack(obs[None, :], self._memory, start)
            action, _ = self.model.predict(self.normalisation.normalize_obs(stacked), None, start, True)
            return action[0]
        normalised = self.normalisation.normalize_obs(obs[None, :])
        action, self._memory = self.model.predict(normalised, self._memory, start, deterministic=True)
        return action[0]

    def inputs(self) -> np.ndarray:
        """What the network reads for every labelled state: the observation, or its stack in its episode.

        The stack as the policy builds it in flight (:class:`ObservationHistory`): the
        last ``history`` observations of the episode, oldest first, zeros before its first.
        """
        if self.history is None:
            return self.observations
        return self.history.stack_episodes(self.observations, self.lengths)

    def fit(self, epochs: int, learning_rate: float | None = None, seed: int = 0) -> float:
        """Fit the network to every labelled state so far; return the last epoch's mean loss."""
        config = self.config
        rate = config.learning_rate if learning_rate is None else learning_rate
        if config.student == "lstm":
            ends = np.cumsum(self.lengths)
            episodes = [
                (self.observations[end - n : end], self.labels[end - n : end])
                for n, end in zip(self.lengths, ends)
            ]
            return fit_recurrent_actor(
                self.model,
                self.normalisation.normalize_obs,
                episodes,
                epochs=epochs,
                batch_episodes=config.batch_episodes,
                window=config.window,
                learning_rate=rate,
                perched_weight=config.perched_weight,
                seed=self.args.seed + self.flown + seed,
            )
        return fit_actor(
            self.model,
            self.normalisation.normalize_obs,
            self.inputs(),
            self.labels,
            epochs,
            config.batch_size,
            rate,
            seed=self.args.seed + self.flown + seed,
            weights=perched_weights(self.observations, config.perched_weight),
        )

    def fly_round(self) -> None:
        """Refit, fly the round's episodes with the network, label their states and save."""
        config, known = self.config, len(self.observations)
        rate = config.learning_rate * config.lr_decay**self.flown
        loss = self.fit(config.first_epochs if self.flown == 0 else config.epochs, rate)
        share = config.expert_share_in(self.flown + 1)
        first = self.seeds + 1000 * (self.flown + 1)
        episodes = [self.episode(first + k, self.learner, share) for k in range(config.episodes_per_round)]
        self.observations = np.concatenate([self.observations] + [e["observations"] for e in episodes])
        self.labels = np.concatenate([self.labels] + [e["labels"] for e in episodes])
        self.lengths += [len(e["labels"]) for e in episodes]
        self.flown += 1
        # The network that flew this round, kept to choose among afterwards (rounds swing).
        write_bytes_atomic(self.out / "rounds" / f"round_{self.flown}.zip", model_bytes(self.model))
        steps = self.rows[-1][0] + len(self.observations) - known
        self.rows.append(_row(steps, self.elapsed(), episodes, flown_by_expert=share > 0.0))
        print(
            f"round {self.flown}: fit loss {loss:.5f} on {known:,} states; flown "
            f"{'mixed with the pipeline' if share else 'by the policy'}: success "
            f"{np.mean([e['success'] for e in episodes]):.0%}, "
            f"crashes {np.mean([e['crashed'] for e in episodes]):.0%} "
            f"({self.elapsed():.0f} s)",
            flush=True,
        )
        self.fitted = False
        self.save()

    def final_fit(self) -> None:
        """Fit all the states, the last round's too, the learning rate halved every ``halve_every`` epochs."""
        config = self.config
        done, step = 0, 0
        while done < config.final_epochs:
            epochs = min(config.halve_every, config.final_epochs - done)
            rate = config.learning_rate * config.lr_decay ** max(self.flown - 1, 0)
            loss = self.fit(epochs, rate * 0.5**step, seed=10_000 + step)
            done, step = done + epochs, step + 1
        print(
            f"final fit: loss {loss:.5f} on {len(self.observations):,} states ({self.elapsed():.0f} s)",
            flush=True,
        )
        self.fitted = True
        self.save()

    def save(self) -> None:
        """The run's files, each atomically and state.json last (what --resume goes on from)."""
        from perch_gym.sb3.normalisation import Normalisation
        from perch_gym.train.progress import PROGRESS_COLUMNS

        buffer = io.BytesIO()
        np.savez(
            buffer,
            observations=self.observations,
            labels=self.labels,
            episode_lengths=np.asarray(self.lengths, dtype=np.int64),
        )
        write_bytes_atomic(self.out / "data.npz", buffer.getvalue())
        write_bytes_atomic(self.out / "model.zip", model_bytes(self.model))
        Normalisation.of(self.normalisation).save(self.out / "model.vecnormalize.npz")
        write_csv_atomic(self.out / "progress.csv", PROGRESS_COLUMNS, self.rows)
        write_json_atomic(
            self.out / STATE_FILE,
            {
                "args": jsonable(vars(self.args)),
                "config": asdict(self.config),
                "hyperparams": self.hyperparams,
                "rounds_flown": self.flown,
                "fitted": self.fitted,
                "wall_clock_s": self.elapsed(),
                "samples": int(len(self.observations)),
                "rows": self.rows,
            },
        )

    def close(self) -> None:
        """Close the envs the run flew."""
        self.env.close()
        self.venv.close()

    def card(self, wall: float) -> dict[str, Any]:
        """The card's account of the run, before its evaluation (see ``write_card``)."""
        args, config, steps = self.args, self.config, self.rows[-1][0]
        return {
            "env_id": args.env,
            "env_kwargs": args.env_kwargs,
            "algorithm": "dagger",
            "sb3_class": self.algorithm,
            "history": self.config.history,
            "method": _method(config, args.dataset),
            "imitation": asdict(config),
            "hyperparameters": self.hyperparams,
            "timesteps": int(steps),
            "labelled_states": int(len(self.observations)),
            "wall_clock_s": round(wall, 1),
            "steps_per_s": round(steps / max(wall, 1e-9), 1),
            "seed": args.seed,
        }


def _lengths_up_to(data: Any, samples: int) -> list[int]:
    """The lengths of the episodes whose states are the first ``samples`` of ``data.npz``.

    Runs written before the file kept its episode lengths can go on as MLP runs only.
    """
    if "episode_lengths" not in data.files:
        return [samples]  # one block: the MLP's fit does not read episodes
    lengths = data["episode_lengths"].tolist()
    ends = np.cumsum(lengths)
    return lengths[: int(np.searchsorted(ends, samples, side="right"))]


def _round_zero_normalisation(venv: Any, observations: np.ndarray, hyperparams: dict[str, Any]) -> Any:
    """A fixed VecNormalize with round 0's mean and variance (features the pipeline never moves: 1)."""
    from stable_baselines3.common.vec_env import VecNormalize

    normalisation = VecNormalize(venv, norm_reward=False, gamma=float(hyperparams.get("gamma", 0.99)))
    normalisation.obs_rms.mean = observations.mean(axis=0).astype(np.float64)
    normalisation.obs_rms.var = unit_variance_where_constant(observations.var(axis=0).astype(np.float64))
    normalisation.obs_rms.count = float(len(observations))
    normalisation.training = False
    return normalisation


def _method(config: ImitationConfig, dataset: str | None) -> str:
    """The card's one-sentence account of how the policy was made."""
    first = f"{config.expert_episodes} of its episodes" + (
        f" (the Minari dataset {dataset})" if dataset else ""
    )
    weighting = f", perched states weighted {config.perched_weight:g}" if config.perched_weight != 1.0 else ""
    if config.hold_labels == "hindsight":
        weighting += (
            "; still states on four pads labelled with the throttle the pipeline holds at in the end "
            "on that vehicle, without timers"
        ) + (f", plus {config.hold_margin:g} of thrust" if config.hold_margin else "")
        if config.hold_slide_gain:
            weighting += f", rising by {config.hold_slide_gain:g} per m/s while the pads slide"
    fit = (
        "the RecurrentPPO policy's mean action (an LSTM before the MLP) fitted over whole episodes by "
        f"truncated back-propagation through time in windows of {config.window} steps"
        if config.student == "lstm"
        else "the PPO policy's mean action fitted by least squares"
    ) + weighting
    if config.rounds == 0:
        return f"Behaviour cloning of the scripted pipeline from {first}: {fit}"
    return (
        f"DAgger from the scripted pipeline: {first}, then "
        f"{config.rounds} rounds of {config.episodes_per_round} episodes flown by the policy "
        f"({_mixing(config)}), "
        f"each state labelled with the pipeline's action; {fit}"
    )


def _mixing(config: ImitationConfig) -> str:
    """How the rounds' steps were shared between the pipeline and the policy, for the card."""
    if config.mixed_rounds == 0 or config.expert_share == 0.0:
        floor = config.share_floor
        return f"{floor:.0%} of steps by the pipeline" if floor else "all by the policy"
    first = f"the first {config.mixed_rounds} mixed, {config.expert_share:.0%} of steps by the pipeline"
    if config.share_step:
        first += f" in the first, {config.share_step:.0%} less each round after"
    if config.share_floor:
        first += f", never below {config.share_floor:.0%}"
    return first


def _row(steps: float, wall: float, episodes: list[dict[str, Any]], flown_by_expert: bool) -> list[float]:
    """A progress.csv row; the success rate only where the policy alone flew the round's episodes."""
    success = float("nan") if flown_by_expert else float(np.mean([e["success"] for e in episodes]))
    return [
        float(steps),
        float(wall),
        success,
        float(np.mean([e["return"] for e in episodes])),
        float(np.mean([len(e["labels"]) for e in episodes])),
    ]


_STUDENT_NAMES = {"ppo": "PPO", "recurrentppo": "RecurrentPPO (LSTM)"}


def _card_markdown(card: dict[str, Any]) -> str:
    return (
        f"# {'DAgger' if card['imitation']['rounds'] else 'Behaviour cloning'} on {card['env_id']}: "
        f"an SB3 {_STUDENT_NAMES[card.get('sb3_class', 'ppo')]} network imitating the scripted pipeline\n\n"
        f"{card['method']}.\n\n"
        f"{card['timesteps']:,} env steps flown ({card['labelled_states']:,} labelled states) "
        f"in {card['wall_clock_s'] / 60:.1f} min, seed {card['seed']}.\n\n"
        + inputs_markdown(card)
        + evaluation_markdown(card["evaluation"])
    )


def main(argv: list[str] | None = None, args: argparse.Namespace | None = None) -> int:
    """Entry point of ``perch-gym imitate``."""
    return run_command("imitate", imitate, args or build_parser().parse_args(argv))
