"""What ``perch-gym train`` and ``perch-gym imitate`` read and write in a run folder alike.

The hyperparameters a run reads (rl-zoo3's YAML, ``policy_kwargs`` parsed,
never run), the arguments it saves and ``--resume`` restores, the model's
bytes, the rule for observation features that never moved, and the card it
ends with: the saved model evaluated on fresh seeds, written as
``model.json`` and ``model.md`` with the machine it ran on.
"""

from __future__ import annotations

import argparse
import io
import json
import platform
import sys
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

from perch_gym.sb3.hyperparams import (  # noqa: F401  (importable from here)
    HYPERPARAMS_DIR,
    algorithm_kwargs,
    load_hyperparams,
    parse_policy_kwargs,
)
from perch_gym.util.atomic_files import write_json_atomic, write_text_atomic
from perch_gym.util.validation import UsageError

# The card's evaluation episodes are seeded from the run's seed plus this, clear
# of training (seed + i) and of the evaluation env (seed + 10,000).
CARD_SEED_OFFSET = 20_000
# Observation features whose variance in the source's training stayed below this
# were constant there (the incline's sin/cos on a single-incline id).
CONSTANT_FEATURE_VAR = 1e-6
_REQUIRED = object()


def unit_variance_where_constant(variance: np.ndarray) -> np.ndarray:
    """Observation variances with those of features that never moved (below CONSTANT_FEATURE_VAR) set to 1.

    Such a feature, normalised by its near-zero variance, would reach the
    network at the clip value the moment it changed.
    """
    return np.where(variance < CONSTANT_FEATURE_VAR, 1.0, variance)


def jsonable(values: dict[str, Any]) -> dict[str, Any]:
    """A run's arguments as JSON values (the CLI's own callables left out)."""
    return {k: (str(v) if isinstance(v, Path) else v) for k, v in values.items() if not callable(v)}


def model_bytes(model: Any) -> bytes:
    """The zip of ``model``, in memory (written to disk atomically by the caller).

    SB3's own zip, or for an SBX model perch_gym's pickle-free one (:mod:`perch_gym.sb3.sbx_zip`).
    """
    from perch_gym.sb3.sbx_zip import sbx_model_bytes

    algo = getattr(model, "perch_algorithm", None)  # set by build_sbx_model
    if algo is not None:
        return sbx_model_bytes(model, algo)
    buffer = io.BytesIO()
    model.save(buffer)
    return buffer.getvalue()


def read_saved_run(out: Path, name: str, start_hint: str) -> dict[str, Any]:
    """The state ``--resume`` goes on from: ``out/name`` (run.json, state.json), read.

    Raises:
        UsageError: the run in ``out`` saved no such file (``start_hint`` ends the message).

    """
    path = Path(out) / name
    if not path.is_file():
        raise UsageError(
            f"--resume: nothing to resume in {out} (no {name}); leave out --resume to {start_hint}"
        )
    try:
        saved = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as error:
        raise UsageError(f"--resume: {path} is not readable JSON ({error})") from None
    if not (isinstance(saved, dict) and isinstance(saved.get("args", {}), dict)):
        raise UsageError(f"--resume: {path} is not a saved run (expected a JSON object with its 'args')")
    return saved


def restore_arguments(
    args: argparse.Namespace, saved_args: dict[str, Any], keys: Iterable[str], missing: Any = _REQUIRED
) -> None:
    """Set each of ``keys`` on ``args`` to the value the run saved.

    A key the saved arguments lack gets ``missing`` where one is given (a run
    made before the option existed); without it, it is a UsageError.
    """
    for key in keys:
        if missing is _REQUIRED and key not in saved_args:
            raise UsageError(f"--resume: the saved run lacks its {key!r}; it cannot be resumed")
        setattr(args, key, saved_args[key] if missing is _REQUIRED else saved_args.get(key, missing))


def machine() -> dict[str, str]:
    """The card's account of the machine the run ran on."""
    return {
        "platform": platform.platform(),
        "processor": platform.processor(),
        "python": sys.version,
    }


def write_card(
    out: Path,
    card: dict[str, Any],
    args: argparse.Namespace,
    algorithm: str,
    markdown: Callable[[dict[str, Any]], str],
) -> dict[str, Any]:
    """Evaluate ``out/model.zip`` and write the finished card (model.json, model.md); return it.

    ``card`` gets the machine and the evaluation as its last keys: ``args.final_episodes``
    episodes of ``args.env`` with ``args.env_kwargs``, seeds from ``args.seed + CARD_SEED_OFFSET``.
    ``algorithm`` is the SB3 class in the zip; ``markdown`` renders the card as model.md.
    """
    from perch_gym.policies import load_policy
    from perch_gym.train.evaluate import evaluate

    policy = load_policy(out / "model.zip", algorithm=algorithm, card=card)
    result = evaluate(
        policy, args.env, args.final_episodes, seed=args.seed + CARD_SEED_OFFSET, **args.env_kwargs
    )
    card = {**card, "machine": machine(), "evaluation": result}
    write_json_atomic(out / "model.json", card)
    write_text_atomic(out / "model.md", markdown(card))
    return card


def evaluation_markdown(e: dict[str, Any]) -> str:
    """The card's sentence on its evaluation (``evaluate``'s result)."""
    return (
        f"Evaluation, {e['episodes']} episodes, randomize={e['env_kwargs'].get('randomize')}, "
        f"seeds from {e['seed']}: success {e['success_rate']:.0%} "
        f"(95% Wilson {e['success_ci95'][0]:.0%}-{e['success_ci95'][1]:.0%}), crashes {e['crash_rate']:.0%}, "
        f"mean perched power {e['mean_perched_power_w']} W "
        f"against free-air hover {e['hover_power_w']:.0f} W.\n"
    )


def inputs_markdown(card: dict[str, Any]) -> str:
    """The card's sentence on what the network reads and, for a residual, what it may change."""
    text = ""
    if (card.get("history") or 1) > 1:
        steps = card["history"]
        text += f"The network reads the last {steps} observations side by side, the newest last.\n\n"
    residual = card.get("residual")
    if residual:
        text += (
            f"A residual policy on `{residual['base']}` (the paper's pipeline, built per vehicle): it "
            f"reads the observation and the pipeline's action, and each component of the action flown "
            f"is the pipeline's plus at most {residual['scale']:g} times a correction in [-1, 1], "
            "clipped to [-1, 1].\n\n"
        )
    return text


def evaluation_summary(e: dict[str, Any]) -> str:
    """One line of the evaluation for the terminal."""
    return (
        f"success {e['success_rate']:.0%} over {e['episodes']} episodes, crashes {e['crash_rate']:.0%}, "
        f"mean perched power {e['mean_perched_power_w']} W (hover {e['hover_power_w']:.0f} W)"
    )


def run_command(name: str, run: Callable[[argparse.Namespace], dict], args: argparse.Namespace) -> int:
    """Run ``perch-gym <name>``: the card's summary, or a usage error with status 2 (as argparse does)."""
    try:
        card = run(args)
    except UsageError as error:  # the message and status 2, no traceback
        print(f"perch-gym {name}: error: {error}", file=sys.stderr)
        return 2
    print(
        f"{card['algorithm']} on {card['env_id']}: {card['timesteps']:,} steps in "
        f"{card['wall_clock_s']:.0f} s; {evaluation_summary(card['evaluation'])}"
    )
    print(f"wrote {Path(args.out) / 'model.zip'} and its card model.json")
    return 0
