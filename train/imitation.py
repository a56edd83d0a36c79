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
fitted by least squares), with the observation normalisation in a
``VecNormalize`` file beside it, so the result loads with
:func:`perch_gym.policies.load_policy` and is fine-tuned by
``perch-gym train --init-from``. One run lives in one folder (``--out``):
``data.npz`` (every labelled state), ``state.json``, ``progress.csv`` (the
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
import json
import platform
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from perch_gym.atomic_files import write_bytes_atomic, write_csv_atomic, write_json_atomic, write_text_atomic
from perch_gym.envs.observation import OBS_SIZE
from perch_gym.train.action_loss import actor_parameters, perched_weights, weighted_action_error
from perch_gym.train.cli import (
    CONSTANT_FEATURE_VAR,  # features the pipeline never moves get unit variance
    evaluation_markdown,
    evaluation_summary,
    jsonable,
)
from perch_gym.validation import UsageError, check_number, check_option

HYPERPARAMS_FILE = Path(__file__).resolve().parent / "hyperparams" / "ppo_imitation.yml"
DEFAULT_ENV = "perch_gym/PerchWall-v0"
DEFAULT_ENV_KWARGS = {"action_type": "rates", "randomize": True}
# Seeds of the episodes flown while imitating start here (plus 100,000 per --seed),
# clear of the evaluation seeds that training runs and cards use (seed + 10,000 .. 30,049).
SEED_BASE = 1_000_000


@dataclass(frozen=True)
class ImitationConfig:
    """The DAgger schedule and the least-squares fit.

    Attributes:
        rounds: rounds after round 0 (each: fly, label, refit).
        expert_episodes: the pipeline's own episodes of round 0.
        episodes_per_round: episodes flown by the network in each later round.
        mixed_rounds: in this many first rounds, each step is flown by the
            pipeline with probability ``expert_share`` (early networks crash
            within a second and would show the pipeline few useful states).
        expert_share: that probability.
        first_epochs, epochs: passes over the data in round 0 and in later rounds.
        batch_size, learning_rate: the Adam fit of the mean action.
        final_epochs, halve_every: after the last round, a longer fit on all
            the data with the learning rate halved every ``halve_every``
            epochs (on the wall: 62% success before it, 82% after, 30 epochs).
        perched_weight: the fit's weight of states with all four pads on the
            plane, against 1 for the rest. Perched states are three quarters
            of the data, but the crashes happen in flight (the ground's flip).

    """

    rounds: int = 12
    expert_episodes: int = 60
    episodes_per_round: int = 20
    mixed_rounds: int = 2
    expert_share: float = 0.3
    first_epochs: int = 30
    epochs: int = 8
    batch_size: int = 1024
    learning_rate: float = 1e-3
    final_epochs: int = 30
    halve_every: int = 5
    perched_weight: float = 1.0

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
        ):
            value = getattr(self, name)
            if not (isinstance(value, int) and lo <= value <= hi):
                raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")
        check_number("expert_share", self.expert_share, 0.0, 1.0)
        check_number("learning_rate", self.learning_rate, 1e-7, 1.0)
        check_number("perched_weight", self.perched_weight, 1e-3, 1.0)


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
    otherwise by ``learner`` (a function of the observation); without a
    learner the pipeline flies throughout.
    """
    obs, _ = env.reset(seed=int(seed))
    expert.reset()
    observations, labels, episode_return = [], [], 0.0
    while True:
        label, _ = expert.predict(obs)
        observations.append(np.asarray(obs, dtype=np.float32))
        labels.append(np.asarray(label, dtype=np.float32))
        flown = label
        if learner is not None and (expert_share <= 0.0 or rng.random() >= expert_share):
            flown = learner(obs)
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
        raise ImportError(f"--dataset needs Minari: pip install 'perch_gym[dataset]' ({error})") from None
    try:
        dataset = minari.load_dataset(dataset_id)
    except (FileNotFoundError, ValueError) as error:
        raise ValueError(f"--dataset {dataset_id}: {error}") from None
    spec = dataset.spec.env_spec
    obs_shape, action_shape = dataset.observation_space.shape, dataset.action_space.shape
    if (
        spec is None
        or not spec.id.startswith("perch_gym/")
        or obs_shape != (OBS_SIZE,)
        or action_shape != (4,)
    ):
        raise ValueError(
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
    args.env_kwargs = {**DEFAULT_ENV_KWARGS, **own, **json.loads(args.env_kwargs or "{}")}
    flown = spec.kwargs.get("action_type", "rates")
    if args.env_kwargs["action_type"] != flown:
        raise ValueError(
            f"--dataset {args.dataset} was flown with action_type {flown!r}, "
            f"but the env here has {args.env_kwargs['action_type']!r} (see --env-kwargs)"
        )
    args.expert_episodes = len(episodes)
    return episodes


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    """The arguments of ``perch-gym imitate``."""
    parser = parser or argparse.ArgumentParser(prog="perch-gym imitate", description=__doc__.split("\n\n")[0])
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
        "--hyperparams", default=None, help=f"rl-zoo3-format YAML (default: {HYPERPARAMS_FILE.name})"
    )
    parser.add_argument("--rounds", type=int, default=ImitationConfig.rounds)
    parser.add_argument("--expert-episodes", type=int, default=ImitationConfig.expert_episodes)
    parser.add_argument("--episodes-per-round", type=int, default=ImitationConfig.episodes_per_round)
    parser.add_argument(
        "--perched-weight",
        type=float,
        default=ImitationConfig.perched_weight,
        help="the fit's weight of perched states (all four pads on), in [0.001, 1]; flight states weigh 1",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="runs/imitate", help="the run's folder")
    parser.add_argument("--resume", action="store_true", help="go on from the last finished round in --out")
    parser.add_argument("--final-episodes", type=int, default=50, help="episodes of the card's evaluation")
    return parser


def imitate(args: argparse.Namespace) -> dict[str, Any]:
    """Run (or resume) DAgger; return the card."""
    import gymnasium as gym
    import stable_baselines3 as sb3
    import torch
    from stable_baselines3.common.vec_env import VecNormalize

    from perch_gym.baselines.scripted import ScriptedPerchPolicy
    from perch_gym.normalisation import Normalisation
    from perch_gym.sb3 import make_perch_vec_env
    from perch_gym.sb3_zip import load_model
    from perch_gym.train.cli import algorithm_kwargs, load_hyperparams, model_bytes
    from perch_gym.train.evaluate import evaluate
    from perch_gym.train.progress import PROGRESS_COLUMNS

    out = Path(args.out)
    state_file, data_file = out / "state.json", out / "data.npz"
    resumed = args.resume
    if resumed and not state_file.is_file():
        raise UsageError(f"--resume: nothing to resume in {out} (no state.json); leave out --resume to start")
    if resumed:
        saved = json.loads(state_file.read_text())
        rounds_goal = args.rounds
        kept = ["env", "env_kwargs", "seed", "hyperparams_file", "expert_episodes", "episodes_per_round"]
        # Runs made before --perched-weight and --dataset lack them.
        kept += [key for key in ("perched_weight", "dataset") if key in saved["args"]]
        for key in kept:
            setattr(args, key, saved["args"][key])
        args.rounds = max(int(rounds_goal), 0)
    else:
        dataset_episodes = _round_zero_from_dataset(args) if args.dataset else None
        if not args.dataset:
            args.env = args.env or DEFAULT_ENV
            args.env_kwargs = {**DEFAULT_ENV_KWARGS, **json.loads(args.env_kwargs or "{}")}
        args.hyperparams_file = str(args.hyperparams or HYPERPARAMS_FILE)
    try:
        config = ImitationConfig(
            rounds=args.rounds,
            expert_episodes=args.expert_episodes,
            episodes_per_round=args.episodes_per_round,
            perched_weight=args.perched_weight,
        )
        check_option("--final-episodes", args.final_episodes, 1, 100_000, integer=True)
        check_option("--seed", args.seed, 0, 2**31 - 1, integer=True)
    except ValueError as error:
        raise UsageError(str(error)) from None
    out.mkdir(parents=True, exist_ok=True)
    hyperparams = load_hyperparams("ppo", args.env, Path(args.hyperparams_file))
    torch.manual_seed(args.seed)

    venv = make_perch_vec_env(args.env, n_envs=1, seed=args.seed, **args.env_kwargs)
    env = gym.make(args.env, **args.env_kwargs)
    expert = ScriptedPerchPolicy(env)
    kwargs = algorithm_kwargs("ppo", hyperparams, venv.action_space.shape[0])
    seeds = SEED_BASE + 100_000 * args.seed
    rng = np.random.default_rng(seeds)

    if resumed:
        normalisation = Normalisation.load(out / "model.vecnormalize.npz").wrap(venv)
        model = load_model(out / "model.zip", "ppo", env=normalisation, hyperparams=hyperparams)
        with np.load(data_file) as data:  # it may hold a round that state.json does not record yet
            observations = data["observations"][: saved["samples"]]
            labels = data["labels"][: saved["samples"]]
        flown, fitted = saved["rounds_flown"], saved["fitted"]
        elapsed_before, rows = saved["wall_clock_s"], saved["rows"]
    else:
        # Round 0: the pipeline's own episodes (flown now, or a dataset's); they also fix the
        # observation normalisation.
        started = time.perf_counter()
        episodes = dataset_episodes or [
            fly_episode(env, expert, seeds + k) for k in range(config.expert_episodes)
        ]
        observations = np.concatenate([e["observations"] for e in episodes])
        labels = np.concatenate([e["labels"] for e in episodes])
        normalisation = VecNormalize(venv, norm_reward=False, gamma=float(hyperparams.get("gamma", 0.99)))
        normalisation.obs_rms.mean = observations.mean(axis=0).astype(np.float64)
        variance = observations.var(axis=0).astype(np.float64)
        normalisation.obs_rms.var = np.where(variance < CONSTANT_FEATURE_VAR, 1.0, variance)
        normalisation.obs_rms.count = float(len(observations))
        normalisation.training = False
        model = sb3.PPO(
            hyperparams.get("policy", "MlpPolicy"), normalisation, seed=args.seed, device="cpu", **kwargs
        )
        flown, fitted = 0, False
        elapsed_before = time.perf_counter() - started
        rows = [_row(len(observations), elapsed_before, episodes, flown_by_expert=True)]
    clock_start = time.perf_counter()

    def elapsed() -> float:
        return elapsed_before + time.perf_counter() - clock_start

    def learner(obs: np.ndarray) -> np.ndarray:
        action, _ = model.predict(normalisation.normalize_obs(obs[None, :]), deterministic=True)
        return action[0]

    def fit(epochs: int, learning_rate: float = config.learning_rate, seed: int = 0) -> float:
        return fit_actor(
            model,
            normalisation.normalize_obs,
            observations,
            labels,
            epochs,
            config.batch_size,
            learning_rate,
            seed=args.seed + flown + seed,
            weights=perched_weights(observations, config.perched_weight),
        )

    def checkpoint() -> None:
        buffer = io.BytesIO()
        np.savez(buffer, observations=observations, labels=labels)
        write_bytes_atomic(data_file, buffer.getvalue())
        write_bytes_atomic(out / "model.zip", model_bytes(model))
        Normalisation.of(normalisation).save(out / "model.vecnormalize.npz")
        write_csv_atomic(out / "progress.csv", PROGRESS_COLUMNS, rows)
        write_json_atomic(
            state_file,
            {
                "args": jsonable(vars(args)),
                "config": asdict(config),
                "hyperparams": hyperparams,
                "rounds_flown": flown,
                "fitted": fitted,
                "wall_clock_s": elapsed(),
                "samples": int(len(observations)),
                "rows": rows,
            },
        )

    checkpoint()
    while flown < config.rounds:
        known = len(observations)
        loss = fit(config.first_epochs if flown == 0 else config.epochs)
        share = config.expert_share if flown < config.mixed_rounds else 0.0
        first = seeds + 1000 * (flown + 1)
        episodes = [
            fly_episode(env, expert, first + k, learner, share, rng) for k in range(config.episodes_per_round)
        ]
        observations = np.concatenate([observations] + [e["observations"] for e in episodes])
        labels = np.concatenate([labels] + [e["labels"] for e in episodes])
        flown += 1
        # The network that flew this round, kept to choose among afterwards (rounds swing).
        write_bytes_atomic(out / "rounds" / f"round_{flown}.zip", model_bytes(model))
        rows.append(
            _row(rows[-1][0] + len(observations) - known, elapsed(), episodes, flown_by_expert=share > 0.0)
        )
        print(
            f"round {flown}: fit loss {loss:.5f} on {known:,} states; flown "
            f"{'mixed with the pipeline' if share else 'by the policy'}: success "
            f"{np.mean([e['success'] for e in episodes]):.0%}, "
            f"crashes {np.mean([e['crashed'] for e in episodes]):.0%} "
            f"({elapsed():.0f} s)",
            flush=True,
        )
        fitted = False
        checkpoint()
    if not fitted:  # all the states, the last round's too, with a falling learning rate
        done, step = 0, 0
        while done < config.final_epochs:
            epochs = min(config.halve_every, config.final_epochs - done)
            loss = fit(epochs, config.learning_rate * 0.5**step, seed=10_000 + step)
            done, step = done + epochs, step + 1
        print(f"final fit: loss {loss:.5f} on {len(observations):,} states ({elapsed():.0f} s)", flush=True)
        fitted = True
        checkpoint()
    wall = elapsed()
    env.close()
    venv.close()

    from perch_gym.policies import load_policy

    policy = load_policy(out / "model.zip", algorithm="ppo")
    result = evaluate(policy, args.env, args.final_episodes, seed=args.seed + 20_000, **args.env_kwargs)
    card = {
        "env_id": args.env,
        "env_kwargs": args.env_kwargs,
        "algorithm": "dagger",
        "sb3_class": "ppo",
        "method": _method(config, args.dataset),
        "imitation": asdict(config),
        "hyperparameters": hyperparams,
        "timesteps": int(rows[-1][0]),
        "labelled_states": int(len(observations)),
        "wall_clock_s": round(wall, 1),
        "steps_per_s": round(rows[-1][0] / max(wall, 1e-9), 1),
        "seed": args.seed,
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor(),
            "python": sys.version,
        },
        "evaluation": result,
    }
    write_json_atomic(out / "model.json", card)
    write_text_atomic(out / "model.md", _card_markdown(card))
    return card


def _method(config: ImitationConfig, dataset: str | None) -> str:
    """The card's one-sentence account of how the policy was made."""
    first = f"{config.expert_episodes} of its episodes" + (
        f" (the Minari dataset {dataset})" if dataset else ""
    )
    weighting = f", perched states weighted {config.perched_weight:g}" if config.perched_weight != 1.0 else ""
    fit = "the PPO policy's mean action fitted by least squares" + weighting
    if config.rounds == 0:
        return f"Behaviour cloning of the scripted pipeline from {first}: {fit}"
    return (
        f"DAgger from the scripted pipeline: {first}, then "
        f"{config.rounds} rounds of {config.episodes_per_round} episodes flown by the policy "
        f"(the first {config.mixed_rounds} mixed, {config.expert_share:.0%} of steps by the pipeline), "
        f"each state labelled with the pipeline's action; {fit}"
    )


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


def _card_markdown(card: dict[str, Any]) -> str:
    return (
        f"# {'DAgger' if card['imitation']['rounds'] else 'Behaviour cloning'} on {card['env_id']}: "
        "an SB3 PPO network imitating the scripted pipeline\n\n"
        f"{card['method']}.\n\n"
        f"{card['timesteps']:,} env steps flown ({card['labelled_states']:,} labelled states) "
        f"in {card['wall_clock_s'] / 60:.1f} min, seed {card['seed']}.\n\n"
        + evaluation_markdown(card["evaluation"])
    )


def main(argv: list[str] | None = None, args: argparse.Namespace | None = None) -> int:
    """Entry point of ``perch-gym imitate``."""
    args = args or build_parser().parse_args(argv)
    try:
        card = imitate(args)
    except UsageError as error:  # as argparse does: the message and status 2, no traceback
        print(f"perch-gym imitate: error: {error}", file=sys.stderr)
        return 2
    print(
        f"imitation on {card['env_id']}: {card['timesteps']:,} steps in {card['wall_clock_s']:.0f} s; "
        f"{evaluation_summary(card['evaluation'])}"
    )
    print(f"wrote {Path(args.out) / 'model.zip'} and its card model.json")
    return 0
