"""One ``perch-gym train`` run: its inputs checked, its envs and model built, learning, its card.

The run folder's layout and the command line are in :mod:`perch_gym.train.cli`;
what this shares with ``perch-gym imitate`` (hyperparameters, saved
arguments, the card) is in :mod:`perch_gym.train.run_files`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any, NamedTuple

from perch_gym.train.run_files import (
    algorithm_kwargs,
    evaluation_markdown,
    inputs_markdown,
    jsonable,
    model_bytes,
    unit_variance_where_constant,
    write_card,
)
from perch_gym.train.run_settings import (  # noqa: F401  (RUN_KEYS, default_env_kwargs: importable from here)
    RUN_KEYS,
    check_arguments,
    default_curriculum,
    default_env_kwargs,
    restore_settings,
)
from perch_gym.util.atomic_files import write_json_atomic
from perch_gym.util.validation import UsageError

# Seeds of a curriculum's promotion evaluations, clear of training (seed + i), the
# evaluation env (seed + 10,000) and the card's episodes (seed + 20,000).
CURRICULUM_EVAL_SEED = 3_000_000


class RunInputs(NamedTuple):
    """Everything a run reads before it starts (see :func:`read_inputs`)."""

    hyperparams: dict[str, Any]
    elapsed_before: float  # wall-clock seconds of the run so far (a resumed run's)
    checkpoint: Path | None  # the checkpoint to resume from; None: start at step 0
    state: dict[str, Any]  # that checkpoint's histories (state.json)
    demonstration_loss: Any  # a DemonstrationLoss, or None
    curriculum: Any  # a Curriculum, or None
    init: dict[str, Any] | None  # the warm start (init_source), or None


def read_inputs(args: argparse.Namespace) -> RunInputs:
    """Everything the run reads before it starts, checked (UsageError naming what is wrong)."""
    from perch_gym.util.threads import parse_threads

    args.allow_pickle = bool(getattr(args, "allow_pickle", False))
    args.thread_counts = parse_threads(getattr(args, "threads", None))
    check_arguments(args)
    try:
        hyperparams, elapsed_before, checkpoint = restore_settings(args)
        state = json.loads((checkpoint / "state.json").read_text()) if checkpoint else {}
        demonstration_loss = _demonstration_loss(args)
        curriculum = _curriculum(args.curriculum, args.env)
        init = _warm_start(args)
    except UsageError:
        raise
    except (FileNotFoundError, ValueError) as error:  # a file named on the command line that does not do
        raise UsageError(str(error)) from None
    return RunInputs(hyperparams, elapsed_before, checkpoint, state, demonstration_loss, curriculum, init)


def _demonstration_loss(args: argparse.Namespace) -> Any:
    """The behaviour-cloning term of ``--demonstrations`` (None without it)."""
    if not args.demonstrations:
        return None
    from perch_gym.train.demonstrations import DemonstrationLoss, load_demonstrations

    if args.algo != "ppo":
        raise UsageError(f"--demonstrations works with --algo ppo, got --algo {args.algo}")
    return DemonstrationLoss(
        load_demonstrations(args.demonstrations, args.demo_perched_weight, history_steps(args)),
        batches=args.demo_batches,
        seed=args.seed,
    )


def _curriculum(schedule: str | None, env_id: str):
    """The Curriculum of ``--curriculum`` (None without it)."""
    if schedule is None:
        return None
    from perch_gym.train.curriculum import load_curriculum

    return load_curriculum(env_id, None if schedule == "default" else Path(schedule))


def _warm_start(args: argparse.Namespace) -> dict[str, Any] | None:
    """``--init-from``'s policy (None without it), refused if it holds another algorithm."""
    if not args.init_from:
        return None
    from perch_gym.sb3.sb3_zip import algorithm_in_zip, check_weights

    init = init_source(args.init_from)
    check_weights(init["zip"])
    if algorithm_in_zip(init["zip"]) != args.algo:
        raise UsageError(
            f"--init-from {init['zip']} holds a {algorithm_in_zip(init['zip']).upper()} model, "
            f"not {args.algo.upper()} (--algo)"
        )
    return init


def init_source(name_or_path: str) -> dict[str, Any]:
    """The zip and card summary of a policy to start from (``--init-from``)."""
    from perch_gym.policies import policy_files

    path = policy_files(name_or_path)
    card_path = path.with_suffix(".json")
    card = json.loads(card_path.read_text()) if card_path.is_file() else {}
    summary = {
        "policy": str(name_or_path),
        "env_id": card.get("env_id"),
        "timesteps": card.get("timesteps"),
        "wall_clock_s": card.get("wall_clock_s"),
    }
    return {"zip": path, "card": summary}


def train(args: argparse.Namespace) -> dict[str, Any]:
    """Run (or resume) one training run; return its card."""
    from perch_gym.sb3.normalisation import Normalisation
    from perch_gym.util.atomic_files import write_bytes_atomic
    from perch_gym.util.threads import apply_learner_threads

    out = Path(args.out)
    hyperparams, elapsed_before, checkpoint, state, demonstration_loss, curriculum, init = read_inputs(args)
    apply_learner_threads(args.thread_counts)
    venv, eval_venv = _normalised_envs(args, hyperparams, *_make_envs(args), checkpoint, init)
    model = build_model(args, hyperparams, venv, checkpoint, init)
    run = TrainingCallbacks(args, hyperparams, out, elapsed_before, state, curriculum, eval_venv)
    callbacks = run.callbacks(model, venv, demonstration_loss)
    profile = _start_profile(args, model, venv, callbacks)
    steps_at_start = model.num_timesteps
    remaining = max(0, args.timesteps - steps_at_start)
    model.learn(total_timesteps=remaining, callback=callbacks, reset_num_timesteps=checkpoint is None)
    if profile is not None:
        from perch_gym.train.profile import write_profile

        write_profile(out, profile, model.num_timesteps - steps_at_start, args.thread_counts.card())
    write_bytes_atomic(out / "model.zip", model_bytes(model))
    if hyperparams.get("normalize", False):
        Normalisation.of(venv).save(out / "model.vecnormalize.npz")
    wall = run.clock.elapsed()
    run.save_state(model)
    venv.close()
    eval_venv.close()
    return _finish(args, hyperparams, model, wall, curriculum, run.staging, init, demonstration_loss)


def _start_profile(args: argparse.Namespace, model: Any, venv: Any, callbacks: Any) -> Any:
    """``--profile``'s Profile, timing the run from here (None without the option)."""
    if not getattr(args, "profile", False):
        return None
    from perch_gym.train.profile import Profile, profile_run

    profile = Profile()
    profile_run(model, venv, callbacks, profile)
    return profile


def _make_envs(args: argparse.Namespace) -> tuple[Any, Any]:
    """The training env and the evaluation env (seeds apart from the training ones)."""
    from stable_baselines3.common.vec_env import VecMonitor

    from perch_gym.sb3 import make_perch_vec_env

    step_threads = args.thread_counts.step
    venv = make_perch_vec_env(args.env, args.n_envs, args.seed, num_threads=step_threads, **args.env_kwargs)
    eval_venv = make_perch_vec_env(
        args.env, min(args.n_envs, 8), args.seed + 10_000, num_threads=step_threads, **args.env_kwargs
    )
    if getattr(args, "residual", False):  # a base policy per vehicle; the learner corrects it
        from perch_gym.train.residual_env import PIPELINE, ResidualVecEnv

        venv = ResidualVecEnv(venv, PIPELINE, args.residual_scale)
        eval_venv = ResidualVecEnv(eval_venv, PIPELINE, args.residual_scale)
    venv, eval_venv = VecMonitor(venv), VecMonitor(eval_venv)
    history = history_steps(args)
    if history > 1:  # the last observations side by side, normalised together (VecNormalize wraps this)
        from stable_baselines3.common.vec_env import VecFrameStack

        venv, eval_venv = VecFrameStack(venv, history), VecFrameStack(eval_venv, history)
    return venv, eval_venv


def history_steps(args: argparse.Namespace) -> int:
    """``--history`` (a run saved before the option had none: 1)."""
    return int(getattr(args, "history", None) or 1)


def _normalised_envs(args, hyperparams, venv, eval_venv, checkpoint, init):
    """The training and evaluation envs, wrapped in VecNormalize when the hyperparameters normalise."""
    from stable_baselines3.common.vec_env import VecNormalize

    from perch_gym.sb3.normalisation import Normalisation

    if not hyperparams.get("normalize", False):
        return venv, eval_venv
    if checkpoint is not None:
        venv = Normalisation.load(checkpoint / "model.vecnormalize.npz").wrap(venv)
    else:
        warm = _init_normalisation(init, venv, args.allow_pickle, history_steps(args)) if init else None
        if warm is None:
            warm = VecNormalize(venv, gamma=float(hyperparams.get("gamma", 0.99)))
        venv = warm
    if args.freeze_normalisation:
        venv.training = False  # the observation statistics stay the source's
    return venv, VecNormalize(eval_venv, training=False, norm_reward=False)


def _init_normalisation(init: dict[str, Any], venv: Any, allow_pickle: bool, history: int = 1) -> Any:
    """The training env normalised with a warm start's statistics (constant features made adaptable)."""
    from perch_gym.policies import normalisation_of

    stats = normalisation_of(init["zip"], allow_pickle, history)
    if stats is None:
        return None
    venv = stats.wrap(venv)
    _adaptable(venv)
    return venv


def _adaptable(venv: Any) -> None:
    """Keep a warm start's observation statistics, except where the source never saw a feature move.

    Such a feature (the incline on the ceiling) was normalised by a near-zero
    variance: any change would reach the network at the clip value (10). It
    keeps its mean, so the source's own task looks as before, and gets unit
    variance, so a new incline enters as its raw change (sin 15 deg = 0.26).
    """
    venv.training = True
    rms = venv.obs_rms
    rms.var = unit_variance_where_constant(rms.var)


def build_model(args, hyperparams, venv, checkpoint: Path | None, init: dict[str, Any] | None) -> Any:
    """The model: the checkpoint's, or a new one (with the warm start's weights)."""
    from perch_gym.sb3.sb3_zip import algorithm_class, load_model
    from perch_gym.sb3.sbx_zip import SBX_ALGORITHMS, build_sbx_model

    if checkpoint is not None:
        from perch_gym.train.replay_files import load_replay_buffer

        model = load_model(
            checkpoint / "model.zip",
            args.algo,
            env=venv,
            hyperparams=hyperparams,
            history=history_steps(args),
            observation_space=venv.observation_space,  # a stacked or residual input, as the run's env gives
        )
        load_replay_buffer(checkpoint.parent.parent, model.num_timesteps, model)
        return model
    if args.algo in SBX_ALGORITHMS:
        if init:
            raise UsageError(f"--init-from is not available for --algo {args.algo} (SBX models)")
        return build_sbx_model(args.algo, hyperparams, venv, seed=args.seed)
    kwargs = algorithm_kwargs(args.algo, hyperparams, venv.action_space.shape[0])
    algo_cls = algorithm_class(args.algo)
    model = algo_cls(hyperparams.get("policy", "MlpPolicy"), venv, seed=args.seed, device="cpu", **kwargs)
    if getattr(args, "residual", False):
        from perch_gym.train.residual_env import start_at_zero

        start_at_zero(model)
    if init:
        model.set_parameters(str(init["zip"]), exact_match=True, device="cpu")  # reads weights only
        _restart_action_noise(model, kwargs.get("policy_kwargs", {}))
    return model


def _restart_action_noise(model: Any, policy_kwargs: dict[str, Any]) -> None:
    """Set a warm-started Gaussian policy's log std to this run's ``log_std_init``.

    The source zip carries its own log std; an imitated policy never used it.
    The noise of the first rollouts must be this run's choice: the wall and
    ground DAgger networks crash within 0.7 s in every episode at std 0.135
    (log std -2) and perch as often as without noise at std 0.03.
    """
    import torch

    log_std = getattr(model.policy, "log_std", None)
    if isinstance(log_std, torch.nn.Parameter) and "log_std_init" in policy_kwargs:
        with torch.no_grad():
            log_std.fill_(float(policy_kwargs["log_std_init"]))


class TrainingCallbacks:
    """The run's callbacks and the state they keep: checkpoints, evaluations, progress, curriculum."""

    def __init__(
        self, args, hyperparams, out: Path, elapsed_before: float, state: dict, curriculum, eval_venv
    ):
        from perch_gym.train.curriculum import CurriculumCallback
        from perch_gym.train.progress import StepEvalCallback, WallClockLog

        self.args, self.out, self.normalize = args, out, bool(hyperparams.get("normalize", False))
        self.run_state = {"args": jsonable(vars(args)), "hyperparams": hyperparams}
        self.clock = WallClockLog(out / "progress.csv", elapsed_before, state.get("progress_rows"))
        self.staging = None
        if curriculum:
            self.staging = CurriculumCallback(
                curriculum, out / "curriculum.csv", self.clock.elapsed,
                stage=int(state.get("curriculum_stage", 0)), rows=state.get("curriculum_rows"),
                env_id=args.env, env_kwargs=args.env_kwargs,
                eval_seed=CURRICULUM_EVAL_SEED + 100_000 * args.seed, history=history_steps(args),
            )  # fmt: skip
        self.evaluation = StepEvalCallback(
            eval_venv,
            every=args.eval_every,
            history=state.get("evaluations"),
            n_eval_episodes=args.eval_episodes,
            log_path=str(out / "eval"),
            best_model_save_path=str(out / "best"),
            deterministic=True,
            callback_after_eval=self.clock,
            verbose=0,
        )

    def _curriculum_state(self) -> dict[str, Any]:
        if not self.staging:
            return {}
        return {"curriculum_stage": self.staging.stage, "curriculum_success_rate": self.staging.success_rate}

    def save_state(self, model: Any) -> None:
        """run.json: the arguments, the hyperparameters, the wall-clock and the steps so far."""
        write_json_atomic(
            self.out / "run.json",
            {**self.run_state, **self._curriculum_state(), "wall_clock_s": self.clock.elapsed(),
             "steps": model.num_timesteps},
        )  # fmt: skip

    def checkpoint_files(self, model: Any, venv: Any) -> dict[str, bytes]:
        """One checkpoint's files: the model, its statistics and the histories up to now."""
        from perch_gym.sb3.normalisation import Normalisation

        state = {
            "steps": int(model.num_timesteps),
            "wall_clock_s": self.clock.elapsed(),
            "progress_rows": self.clock.rows,
            "curriculum_rows": self.staging.rows if self.staging else [],
            "evaluations": self.evaluation.history(),
            **self._curriculum_state(),
        }
        self._save_replay_buffer(model)
        files = {"model.zip": model_bytes(model), "state.json": json.dumps(state, indent=1).encode()}
        if self.normalize:
            files["model.vecnormalize.npz"] = Normalisation.of(venv).to_bytes()
        return files

    def _save_replay_buffer(self, model: Any) -> None:
        """An off-policy run's buffer, written before the checkpoint that will need it."""
        from perch_gym.train.checkpoints import latest_checkpoint
        from perch_gym.train.replay_files import save_replay_buffer

        if getattr(model, "replay_buffer", None) is None:  # on-policy: nothing to keep
            return
        previous = latest_checkpoint(self.out, report=lambda _: None)
        keep_from = int(previous.name.removeprefix("step_")) if previous else 0
        save_replay_buffer(self.out, model.num_timesteps, model, keep_from)

    def callbacks(self, model: Any, venv: Any, demonstration_loss: Any) -> Any:
        """SB3's CallbackList of the run."""
        from stable_baselines3.common.callbacks import CallbackList

        from perch_gym.train.checkpoints import CheckpointBetweenRollouts
        from perch_gym.train.progress import CriticWarmup, ProgressCallback

        args = self.args
        self.save_state(model)
        every_call = max(1, args.checkpoint_every // max(1, args.n_envs))
        return CallbackList(
            [
                CheckpointBetweenRollouts(
                    self.out, args.checkpoint_every, lambda: self.checkpoint_files(model, venv)
                ),
                self.evaluation,
                ProgressCallback(args.timesteps, on_step=lambda: self.save_state(model), every=every_call),
            ]
            + ([self.staging] if self.staging else [])
            + ([CriticWarmup(args.critic_warmup)] if args.critic_warmup else [])
            + ([demonstration_loss] if demonstration_loss else [])
        )


def _finish(args, hyperparams, model, wall, curriculum, staging, init, demonstration_loss) -> dict[str, Any]:
    """Evaluate the saved model and write its card (model.json, model.md)."""
    card = {
        "env_id": args.env,
        "env_kwargs": args.env_kwargs,
        "algorithm": args.algo,
        "hyperparameters": hyperparams,
        "timesteps": int(model.num_timesteps),
        "wall_clock_s": round(wall, 1),
        "steps_per_s": round(model.num_timesteps / max(wall, 1e-9), 1),
        "seed": args.seed,
        "threads": args.thread_counts.card(),
        "history": history_steps(args),
        "residual": _residual_card(args),
        "curriculum": _curriculum_card(args, curriculum, staging),
        "init_from": init["card"] if init else None,
        "demonstrations": _demonstrations_card(args, demonstration_loss),
    }
    return write_card(Path(args.out), card, args, args.algo, _card_markdown)


def _residual_card(args: argparse.Namespace) -> dict[str, Any] | None:
    """The card's ``residual`` entry: the base and the scale (None for a whole policy)."""
    if not getattr(args, "residual", False):
        return None
    from perch_gym.train.residual_env import PIPELINE

    return {"base": PIPELINE, "scale": float(args.residual_scale)}


def _curriculum_card(args: argparse.Namespace, curriculum: Any, staging: Any) -> dict[str, Any] | None:
    """The card's account of the curriculum (None without one)."""
    if not curriculum:
        return None
    return {
        "schedule": args.curriculum,
        "stages": list(curriculum.stages),
        "promote_at": curriculum.promote_at,
        "window": curriculum.window,
        "reached_stage": staging.stage,
    }


def _demonstrations_card(args: argparse.Namespace, demonstration_loss: Any) -> dict[str, Any] | None:
    """The card's account of the behaviour-cloning term (None without one)."""
    if not demonstration_loss:
        return None
    return {
        "source": str(args.demonstrations),
        "states": int(len(demonstration_loss.data["observations"])),
        "batches_per_update": args.demo_batches,
        "perched_weight": args.demo_perched_weight,
    }


def _card_markdown(card: dict[str, Any]) -> str:
    start = ""
    if card.get("init_from"):
        start += f"Started from `{card['init_from']['policy']}`"
        demos = card.get("demonstrations")
        if demos:
            start += (
                f", with a behaviour-cloning term on the {demos['states']:,} labelled states of "
                f"`{demos['source']}` ({demos['batches_per_update']} batches of 512 after each PPO "
                f"update, perched states weighted {demos['perched_weight']:g})"
            )
        start += ".\n\n"
    return (
        f"# {card['algorithm'].upper()} on {card['env_id']}\n\n"
        f"{card['timesteps']:,} env steps in {card['wall_clock_s'] / 60:.1f} min "
        f"({card['steps_per_s']:,.0f} steps/s), seed {card['seed']}.\n\n"
        + start
        + inputs_markdown(card)
        + evaluation_markdown(card["evaluation"])
    )
