"""What a learner is built from: rl-zoo3-format hyperparameters (read, never run) and the spaces.

Training builds its models from these, and loading rebuilds from them what a
model zip keeps only as a pickle (``policy_kwargs``, ``train_freq``, the
action noise, the spaces), so both sides share this one reader.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import yaml

from perch_gym.params import package_folder

# The shipped hyperparameter files (train/hyperparams/, installed as perch_gym.train.hyperparams).
HYPERPARAMS_DIR = package_folder("train", "hyperparams")
# rl-zoo3's keys that are not arguments of the algorithm itself.
RUN_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "noise_type", "noise_std")


def load_hyperparams(algo: str, env_id: str, path: Path | None = None) -> dict[str, Any]:
    """The rl-zoo3-format block for ``env_id`` in ``hyperparams/<algo>.yml`` (or ``path``)."""
    path = path or HYPERPARAMS_DIR / f"{algo}.yml"
    blocks = yaml.safe_load(Path(path).read_text())
    if env_id not in blocks:
        raise ValueError(f"{path} has no hyperparameters for {env_id!r}; it has {sorted(blocks)}")
    return dict(blocks[env_id])


def algorithm_kwargs(algo: str, hyperparams: dict[str, Any], n_actions: int) -> dict[str, Any]:
    """Hyperparameters as the SB3 constructor wants them (policy_kwargs parsed, noise built)."""
    from stable_baselines3.common.noise import NormalActionNoise

    kwargs = {k: v for k, v in hyperparams.items() if k not in RUN_KEYS}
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


def perch_spaces(history: int = 1) -> tuple[Any, Any]:
    """The observation and action spaces of every perch_gym env (all ids and action types share them).

    ``history`` > 1: the observation space of that many observations side by side, as
    SB3's ``VecFrameStack`` makes it (what a policy trained with ``--history`` reads).
    """
    import gymnasium as gym

    from perch_gym.envs.observation import OBS_LIMITS

    observation = gym.spaces.Box(-OBS_LIMITS, OBS_LIMITS, dtype=np.float32)
    if history > 1:
        from stable_baselines3.common.vec_env.stacked_observations import StackedObservations

        observation = StackedObservations(1, history, observation).stacked_observation_space
    return observation, gym.spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)


__all__ = [
    "HYPERPARAMS_DIR",
    "RUN_KEYS",
    "algorithm_kwargs",
    "load_hyperparams",
    "parse_policy_kwargs",
    "perch_spaces",
]
