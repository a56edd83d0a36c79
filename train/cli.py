"""``perch-gym train``: Stable-Baselines3 on the batched perching envs, with checkpoints and resume.

One run lives in one folder (``--out``): ``checkpoints/step_<n>/`` (model,
normalisation and the run's histories, each checkpoint written whole or not
at all, see :mod:`perch_gym.train.checkpoints`), ``eval/evaluations.npz``
(SB3's EvalCallback: returns and ``is_success`` on a separate randomised env
with seeds not used in training), ``progress.csv`` (steps, wall-clock,
success rate, mean return at each evaluation), ``run.json`` (the arguments,
hyperparameters and the wall-clock so far) and, at the end, ``model.zip``,
``model.vecnormalize.npz`` and the card ``model.json``. ``--resume``
continues from the newest complete checkpoint: it trains to the step the
uninterrupted run would have reached and keeps every evaluation before the
checkpoint; the wall-clock counts all the time spent, the lost part too.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from perch_gym.atomic_files import write_json_atomic, write_text_atomic
from perch_gym.validation import UsageError, check_option

HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"
ALGORITHMS = ("ppo", "sac", "td3")
# Seeds of a curriculum's promotion evaluations, clear of training (seed + i), the
# evaluation env (seed + 10,000) and the card's episodes (seed + 20,000).
CURRICULUM_EVAL_SEED = 3_000_000
# rl-zoo3's keys that are not arguments of the algorithm itself.
_RUN_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "noise_type", "noise_std")


def load_hyperparams(algo: str, env_id: str, path: Path | None = None) -> dict[str, Any]:
    """The rl-zoo3-format block for ``env_id`` in ``hyperparams/<algo>.yml`` (or ``path``)."""
    path = path or HYPERPARAMS_DIR / f"{algo}.yml"
    blocks = yaml.safe_load(Path(path).read_text())
    if env_id not in blocks:
        raise ValueError(f"{path} has no hyperparameters for {env_id!r}; it has {sorted(blocks)}")
    return dict(blocks[env_id])


def default_env_kwargs(env_id: str) -> dict[str, Any]:
    """The env arguments the CLI trains with unless ``--env-kwargs`` says otherwise (env.yml)."""
    return dict(yaml.safe_load((HYPERPARAMS_DIR / "env.yml").read_text()).get(env_id, {}))


def algorithm_kwargs(algo: str, hyperparams: dict[str, Any], n_actions: int) -> dict[str, Any]:
    """Hyperparameters as the SB3 constructor wants them (policy_kwargs parsed, noise built)."""
    from stable_baselines3.common.noise import NormalActionNoise

    kwargs = {k: v for k, v in hyperparams.items() if k not in _RUN_KEYS}
    if isinstance(kwargs.get("policy_kwargs"), str):
        kwargs["policy_kwargs"] = parse_policy_kwargs(kwargs["policy_kwargs"])
    if hyperparams.get("noise_type") == "normal":
        std = float(hyperparams.get("noise_std", 0.1))
        kwargs["action_noise"] = NormalActionNoise(np.zeros(n_actions), std * np.ones(n_actions))
    return kwargs


def parse_policy_kwargs(text: str) -> dict[str, Any]:
    """rl-zoo3's ``policy_kwargs`` expression, read, not run.

    For example ``dict(net_arch=[256, 256], activation_fn=nn.ReLU)``.

    Only ``dict(...)`` calls with keyword arguments, ``{...}``, lists, tuples,
    numbers, strings, booleans, None and ``nn.<Module class>`` names are
    allowed; anything else is refused with the text that held it.
    """
    import ast

    import torch

    def value(node: ast.AST) -> Any:
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            return -value(node.operand)
        if isinstance(node, (ast.List, ast.Tuple)):
            items = [value(item) for item in node.elts]
            return items if isinstance(node, ast.List) else tuple(items)
        if isinstance(node, ast.Dict) and None not in node.keys:
            return {value(k): value(v) for k, v in zip(node.keys, node.values)}
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict":
            if not node.args and all(k.arg for k in node.keywords):
                return {k.arg: value(k.value) for k in node.keywords}
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "nn":
            module = getattr(torch.nn, node.attr, None)
            if isinstance(module, type) and issubclass(module, torch.nn.Module):
                return module
        raise ValueError(f"policy_kwargs: cannot read {ast.unparse(node)!r} in {text!r}")

    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError as error:
        raise ValueError(f"policy_kwargs: {text!r} is not an expression ({error.msg})") from None
    parsed = value(tree.body)
    if not isinstance(parsed, dict):
        raise ValueError(f"policy_kwargs must be a dict(...), got {text!r}")
    return parsed


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    """The arguments of ``perch-gym train`` (also ``python -m perch_gym.train``)."""
    parser = parser or argparse.ArgumentParser(prog="perch-gym train", description=__doc__.split("\n\n")[0])
    parser.add_argument("--algo", choices=ALGORITHMS, default="ppo")
    parser.add_argument("--env", default="perch_gym/PerchCeiling-v0", help="a perch_gym id")
    parser.add_argument("--env-kwargs", default=None, help='JSON, e.g. \'{"action_type": "rates"}\'')
    parser.add_argument(
        "--hyperparams", default=None, help="rl-zoo3-format YAML (default: hyperparams/<algo>.yml)"
    )
    parser.add_argument("--timesteps", type=float, default=None, help="total env steps (default: the YAML's)")
    parser.add_argument(
        "--n-envs", type=int, default=None, help="vehicles stepped together (default: the YAML's)"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="runs/train", help="the run's folder")
    parser.add_argument(
        "--resume", action="store_true", help="continue from the newest complete checkpoint in --out"
    )
    parser.add_argument("--checkpoint-every", type=int, default=200_000, help="env steps between checkpoints")
    parser.add_argument("--eval-every", type=int, default=200_000, help="env steps between evaluations")
    parser.add_argument("--eval-episodes", type=int, default=50)
    parser.add_argument("--final-episodes", type=int, default=50, help="episodes of the card's evaluation")
    parser.add_argument(
        "--curriculum",
        nargs="?",
        const="default",
        default=None,
        help="stage the start (incline, distance): the id's schedule in hyperparams/curriculum.yml, "
        "or a YAML file of the same format",
    )
    parser.add_argument(
        "--freeze-normalisation",
        action="store_true",
        help="keep the observation statistics fixed (those of --init-from, else of the start)",
    )
    parser.add_argument(
        "--critic-warmup",
        type=int,
        default=0,
        help="env steps at the start in which only the value function learns (after --init-from)",
    )
    parser.add_argument(
        "--init-from",
        default=None,
        help="start from this policy's weights and normalisation (a shipped name or an SB3 zip)",
    )
    parser.add_argument(
        "--demonstrations",
        default=None,
        help="a perch-gym imitate run (folder or data.npz) whose labelled states keep the actor "
        "near the pipeline's actions (PPO only; see --demo-batches)",
    )
    parser.add_argument(
        "--demo-batches",
        type=int,
        default=32,
        help="Adam steps (512 states each) on the demonstrations after each PPO update",
    )
    parser.add_argument(
        "--demo-perched-weight",
        type=float,
        default=1.0,
        help="weight of the demonstrations' perched states (as perch-gym imitate --perched-weight)",
    )
    parser.add_argument(
        "--allow-pickle",
        action="store_true",
        help="let --init-from read a policy's pickled .vecnormalize.pkl "
        "(this runs code from the file: only your own files)",
    )
    return parser


RUN_KEYS = (
    "algo",
    "env",
    "env_kwargs",
    "seed",
    "n_envs",
    "timesteps",
    "hyperparams_file",
    "curriculum",
    "init_from",
    "freeze_normalisation",
    "critic_warmup",
    "demonstrations",
    "demo_batches",
    "demo_perched_weight",
    "checkpoint_every",
    "eval_every",
    "eval_episodes",
    "final_episodes",
)


def check_arguments(args: argparse.Namespace) -> None:
    """Refuse a value out of range before anything starts (UsageError naming the option)."""
    if args.timesteps is not None:
        check_option("--timesteps", args.timesteps, 1, 1e12)
    if args.n_envs is not None:
        check_option("--n-envs", args.n_envs, 1, 1024, integer=True)
    check_option("--seed", args.seed, 0, 2**31 - 1, integer=True)
    for name in ("checkpoint_every", "eval_every", "eval_episodes", "final_episodes", "demo_batches"):
        check_option(f"--{name.replace('_', '-')}", getattr(args, name), 1, 1e12, integer=True)
    check_option("--critic-warmup", args.critic_warmup, 0, 1e12, integer=True)
    check_option("--demo-perched-weight", args.demo_perched_weight, 1e-3, 1.0)
    if args.env_kwargs is not None and not isinstance(args.env_kwargs, dict):
        try:
            json.loads(args.env_kwargs)
        except ValueError as error:
            raise UsageError(
                f"--env-kwargs must be a JSON object, got {args.env_kwargs!r} ({error})"
            ) from None


def restore_settings(args: argparse.Namespace) -> tuple[dict[str, Any], float, Path | None]:
    """Fill ``args`` from --resume's run.json, or from the defaults and the YAML.

    Returns the hyperparameters, the wall-clock so far and the checkpoint to
    resume from (None: start at step 0).

    Raises:
        UsageError: --resume with no run in ``--out``, or only old-format checkpoints there.

    """
    from perch_gym.train.checkpoints import latest_checkpoint, legacy_checkpoints

    out = Path(args.out)
    run_file = out / "run.json"
    if not args.resume:
        if isinstance(args.env_kwargs, str) or args.env_kwargs is None:
            args.env_kwargs = {**default_env_kwargs(args.env), **json.loads(args.env_kwargs or "{}")}
        args.hyperparams_file = str(args.hyperparams or HYPERPARAMS_DIR / f"{args.algo}.yml")
        hyperparams = load_hyperparams(args.algo, args.env, Path(args.hyperparams_file))
        args.n_envs = int(args.n_envs or hyperparams.get("n_envs", 8))
        args.timesteps = int(args.timesteps or hyperparams.get("n_timesteps", 1e6))
        return hyperparams, 0.0, None
    if not run_file.is_file():
        raise UsageError(
            f"--resume: nothing to resume in {out} (no run.json); leave out --resume to start a run"
        )
    saved = json.loads(run_file.read_text())
    extend_to = args.timesteps  # --timesteps on resume moves the goal (at or below done: finish now)
    for key in RUN_KEYS:
        setattr(args, key, saved["args"].get(key))
    if extend_to is not None:
        args.timesteps = int(extend_to)
    checkpoint = latest_checkpoint(out)
    if checkpoint is None and legacy_checkpoints(out):
        raise UsageError(
            f"--resume: {out / 'checkpoints'} holds only checkpoints of an older perch_gym "
            "(model_<n>_steps.zip with a pickled .pkl), which this one does not read"
        )
    if checkpoint is None:
        print(
            f"no complete checkpoint in {out}: the run starts again at step 0, with its settings",
            file=sys.stderr,
        )
    return saved["hyperparams"], float(saved["wall_clock_s"]), checkpoint


def _init_normalisation(init: dict[str, Any], venv: Any, allow_pickle: bool) -> Any:
    """The training env normalised with a warm start's statistics (constant features made adaptable)."""
    from perch_gym.policies import normalisation_of

    stats = normalisation_of(init["zip"], allow_pickle)
    if stats is None:
        return None
    venv = stats.wrap(venv)
    _adaptable(venv)
    return venv


def build_model(args, hyperparams, venv, checkpoint: Path | None, init: dict[str, Any] | None) -> Any:
    """The model: the checkpoint's, or a new one (with the warm start's weights)."""
    import stable_baselines3 as sb3

    from perch_gym.sb3_zip import load_model

    if checkpoint is not None:
        return load_model(checkpoint / "model.zip", args.algo, env=venv, hyperparams=hyperparams)
    kwargs = algorithm_kwargs(args.algo, hyperparams, venv.action_space.shape[0])
    algo_cls = getattr(sb3, args.algo.upper())
    model = algo_cls(hyperparams.get("policy", "MlpPolicy"), venv, seed=args.seed, device="cpu", **kwargs)
    if init:
        model.set_parameters(str(init["zip"]), exact_match=True, device="cpu")  # reads weights only
        _restart_action_noise(model, kwargs.get("policy_kwargs", {}))
    return model


def _normalised_envs(args, hyperparams, venv, eval_venv, checkpoint, init):
    """The training and evaluation envs, wrapped in VecNormalize when the hyperparameters normalise."""
    from stable_baselines3.common.vec_env import VecNormalize

    from perch_gym.normalisation import Normalisation

    if not hyperparams.get("normalize", False):
        return venv, eval_venv
    if checkpoint is not None:
        venv = Normalisation.load(checkpoint / "model.vecnormalize.npz").wrap(venv)
    else:
        warm = _init_normalisation(init, venv, args.allow_pickle) if init else None
        if warm is None:
            warm = VecNormalize(venv, gamma=float(hyperparams.get("gamma", 0.99)))
        venv = warm
    if args.freeze_normalisation:
        venv.training = False  # the observation statistics stay the source's
    return venv, VecNormalize(eval_venv, training=False, norm_reward=False)


def model_bytes(model: Any) -> bytes:
    """The SB3 zip of ``model``, in memory (written to disk atomically by the caller)."""
    import io

    buffer = io.BytesIO()
    model.save(buffer)
    return buffer.getvalue()


def read_inputs(args: argparse.Namespace) -> tuple:
    """Everything the run reads before it starts, checked (UsageError naming what is wrong).

    Returns the hyperparameters, the wall-clock so far, the checkpoint (or
    None), its state, the demonstration loss, the curriculum and the warm start.
    """
    from perch_gym.sb3_zip import algorithm_in_zip
    from perch_gym.train.demonstrations import DemonstrationLoss, load_demonstrations

    args.allow_pickle = bool(getattr(args, "allow_pickle", False))
    check_arguments(args)
    try:
        hyperparams, elapsed_before, checkpoint = restore_settings(args)
        state = json.loads((checkpoint / "state.json").read_text()) if checkpoint else {}
        demonstration_loss = None
        if args.demonstrations:
            if args.algo != "ppo":
                raise UsageError(f"--demonstrations works with --algo ppo, got --algo {args.algo}")
            demonstration_loss = DemonstrationLoss(
                load_demonstrations(args.demonstrations, args.demo_perched_weight),
                batches=args.demo_batches,
                seed=args.seed,
            )
        curriculum = _curriculum(args.curriculum, args.env)
        init = init_source(args.init_from) if args.init_from else None
        if init and algorithm_in_zip(init["zip"]) != args.algo:
            raise UsageError(
                f"--init-from {init['zip']} holds a {algorithm_in_zip(init['zip']).upper()} model, "
                f"not {args.algo.upper()} (--algo)"
            )
    except UsageError:
        raise
    except (FileNotFoundError, ValueError) as error:  # a file named on the command line that does not do
        raise UsageError(str(error)) from None
    return hyperparams, elapsed_before, checkpoint, state, demonstration_loss, curriculum, init


def train(args: argparse.Namespace) -> dict[str, Any]:
    """Run (or resume) one training run; return its card."""
    from perch_gym.atomic_files import write_bytes_atomic
    from perch_gym.normalisation import Normalisation

    out = Path(args.out)
    hyperparams, elapsed_before, checkpoint, state, demonstration_loss, curriculum, init = read_inputs(args)
    venv, eval_venv = _normalised_envs(args, hyperparams, *_make_envs(args), checkpoint, init)
    model = build_model(args, hyperparams, venv, checkpoint, init)
    run = TrainingCallbacks(args, hyperparams, out, elapsed_before, state, curriculum, eval_venv)
    callbacks = run.callbacks(model, venv, demonstration_loss)
    remaining = max(0, args.timesteps - model.num_timesteps)
    model.learn(total_timesteps=remaining, callback=callbacks, reset_num_timesteps=checkpoint is None)
    write_bytes_atomic(out / "model.zip", model_bytes(model))
    if hyperparams.get("normalize", False):
        Normalisation.of(venv).save(out / "model.vecnormalize.npz")
    wall = run.clock.elapsed()
    run.save_state(model)
    venv.close()
    eval_venv.close()
    return _finish(args, hyperparams, model, wall, curriculum, run.staging, init, demonstration_loss)


def _make_envs(args: argparse.Namespace) -> tuple[Any, Any]:
    """The training env and the evaluation env (seeds apart from the training ones)."""
    from stable_baselines3.common.vec_env import VecMonitor

    from perch_gym.sb3 import make_perch_vec_env

    venv = VecMonitor(make_perch_vec_env(args.env, n_envs=args.n_envs, seed=args.seed, **args.env_kwargs))
    eval_venv = VecMonitor(
        make_perch_vec_env(args.env, n_envs=min(args.n_envs, 8), seed=args.seed + 10_000, **args.env_kwargs)
    )
    return venv, eval_venv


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
                eval_seed=CURRICULUM_EVAL_SEED + 100_000 * args.seed,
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
        from perch_gym.normalisation import Normalisation

        state = {
            "steps": int(model.num_timesteps),
            "wall_clock_s": self.clock.elapsed(),
            "progress_rows": self.clock.rows,
            "curriculum_rows": self.staging.rows if self.staging else [],
            "evaluations": self.evaluation.history(),
            **self._curriculum_state(),
        }
        files = {"model.zip": model_bytes(model), "state.json": json.dumps(state, indent=1).encode()}
        if self.normalize:
            files["model.vecnormalize.npz"] = Normalisation.of(venv).to_bytes()
        return files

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
    from perch_gym.policies import load_policy
    from perch_gym.train.evaluate import evaluate

    out = Path(args.out)
    policy = load_policy(out / "model.zip", algorithm=args.algo)
    result = evaluate(policy, args.env, args.final_episodes, seed=args.seed + 20_000, **args.env_kwargs)
    card = {
        "env_id": args.env,
        "env_kwargs": args.env_kwargs,
        "algorithm": args.algo,
        "hyperparameters": hyperparams,
        "timesteps": int(model.num_timesteps),
        "wall_clock_s": round(wall, 1),
        "steps_per_s": round(model.num_timesteps / max(wall, 1e-9), 1),
        "seed": args.seed,
        "curriculum": (
            {
                "schedule": args.curriculum,
                "stages": list(curriculum.stages),
                "promote_at": curriculum.promote_at,
                "window": curriculum.window,
                "reached_stage": staging.stage,
            }
            if curriculum
            else None
        ),
        "init_from": init["card"] if init else None,
        "demonstrations": (
            {
                "source": str(args.demonstrations),
                "states": int(len(demonstration_loss.data["observations"])),
                "batches_per_update": args.demo_batches,
                "perched_weight": args.demo_perched_weight,
            }
            if demonstration_loss
            else None
        ),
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


# Observation features whose variance in the source's training stayed below this
# were constant there (the incline's sin/cos on a single-incline id).
CONSTANT_FEATURE_VAR = 1e-6


def _adaptable(venv: Any) -> None:
    """Keep a warm start's observation statistics, except where the source never saw a feature move.

    Such a feature (the incline on the ceiling) was normalised by a near-zero
    variance: any change would reach the network at the clip value (10). It
    keeps its mean, so the source's own task looks as before, and gets unit
    variance, so a new incline enters as its raw change (sin 15 deg = 0.26).
    """
    venv.training = True
    rms = venv.obs_rms
    rms.var = np.where(rms.var < CONSTANT_FEATURE_VAR, 1.0, rms.var)


def _curriculum(schedule: str | None, env_id: str):
    """The Curriculum of ``--curriculum`` (None without it)."""
    if schedule is None:
        return None
    from perch_gym.train.curriculum import load_curriculum

    return load_curriculum(env_id, None if schedule == "default" else Path(schedule))


def evaluation_markdown(e: dict[str, Any]) -> str:
    """The card's sentence on its evaluation (``evaluate``'s result)."""
    return (
        f"Evaluation, {e['episodes']} episodes, randomize={e['env_kwargs'].get('randomize')}, "
        f"seeds from {e['seed']}: success {e['success_rate']:.0%} "
        f"(95% Wilson {e['success_ci95'][0]:.0%}-{e['success_ci95'][1]:.0%}), crashes {e['crash_rate']:.0%}, "
        f"mean perched power {e['mean_perched_power_w']} W "
        f"against free-air hover {e['hover_power_w']:.0f} W.\n"
    )


def evaluation_summary(e: dict[str, Any]) -> str:
    """One line of the evaluation for the terminal."""
    return (
        f"success {e['success_rate']:.0%} over {e['episodes']} episodes, crashes {e['crash_rate']:.0%}, "
        f"mean perched power {e['mean_perched_power_w']} W (hover {e['hover_power_w']:.0f} W)"
    )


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
        + evaluation_markdown(card["evaluation"])
    )


def jsonable(values: dict[str, Any]) -> dict[str, Any]:
    """A run's arguments as JSON values (the CLI's own callables left out)."""
    return {k: (str(v) if isinstance(v, Path) else v) for k, v in values.items() if not callable(v)}


def main(argv: list[str] | None = None, args: argparse.Namespace | None = None) -> int:
    """Entry point of ``perch-gym train`` and ``python -m perch_gym.train``."""
    args = args or build_parser().parse_args(argv)
    try:
        card = train(args)
    except UsageError as error:  # as argparse does: the message and status 2, no traceback
        print(f"perch-gym train: error: {error}", file=sys.stderr)
        return 2
    print(
        f"{card['algorithm']} on {card['env_id']}: {card['timesteps']:,} steps in "
        f"{card['wall_clock_s']:.0f} s; {evaluation_summary(card['evaluation'])}"
    )
    print(f"wrote {Path(args.out) / 'model.zip'} and its card model.json")
    return 0
