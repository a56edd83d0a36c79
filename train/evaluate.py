"""Evaluate any policy with SB3's ``predict`` on a perch_gym id: success, crashes, perched power."""

from __future__ import annotations

from typing import Any

import numpy as np

from perch_gym.util.stats import wilson_interval


def evaluate(
    policy: Any, env_id: str | None, episodes: int, seed: int, n_envs: int = 10, **env_kwargs: Any
) -> dict:
    """Run ``episodes`` full episodes (vehicle i seeded ``seed + i``) and summarise them.

    A loaded policy (:func:`perch_gym.policies.load_policy`) flies the env its
    card describes (:meth:`~perch_gym.policies.LoadedPolicy.make_vector_env`),
    ``env_id`` (None: the card's) and ``env_kwargs`` on top; any other object
    with SB3's ``predict`` (a model in training) flies ``env_id`` with
    ``env_kwargs``. The mean perched power is over every control step spent
    perched, in W, beside the vehicles' free-air hover power.
    """
    import gymnasium as gym

    env_id, env_kwargs = evaluation_env_spec(policy, env_id, env_kwargs)
    n = max(1, min(n_envs, episodes))
    envs = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **env_kwargs)
    obs, info = envs.reset(seed=seed)
    # Each vehicle runs a fixed share of the episodes, so short (crashed)
    # episodes are not over-counted.
    quota = np.full(n, episodes // n) + (np.arange(n) < episodes % n)
    counted = np.zeros(n, dtype=int)
    successes, crashes, lengths = 0, 0, []
    perched_power: list[float] = []
    hover = float(np.mean(info["hover_power_w"]))
    steps = np.zeros(n, dtype=int)
    # SB3's recurrent protocol: a recurrent policy's memory travels in `state` and is
    # cleared where a vehicle's episode starts (a feed-forward policy returns None).
    state, starts = None, np.ones(n, dtype=bool)
    act = _per_vehicle(policy, envs) if getattr(policy, "residual", None) else policy.predict
    while np.any(counted < quota):
        actions, state = act(obs, state, starts, deterministic=True)
        obs, _, terminated, truncated, info = envs.step(actions)
        starts = terminated | truncated
        steps += 1
        running = counted < quota
        perched_power.extend(info["power_w"][info["perched"] & running].tolist())
        for i in np.flatnonzero((terminated | truncated) & running):
            final = info["final_info"]
            successes += bool(final["is_success"][i])
            crashes += bool(final["crashed"][i])
            lengths.append(int(steps[i]))
            steps[i] = 0
            counted[i] += 1
    envs.close()
    done = int(counted.sum())
    low, high = wilson_interval(successes, done)
    return {
        "episodes": done,
        "seed": seed,
        "env_kwargs": env_kwargs,
        "success_rate": successes / done,
        "success_ci95": [low, high],
        "crash_rate": crashes / done,
        "mean_episode_steps": float(np.mean(lengths)),
        "mean_perched_power_w": round(float(np.mean(perched_power)), 1) if perched_power else None,
        "hover_power_w": hover,
    }


def _per_vehicle(policy: Any, envs: Any) -> Any:
    """``predict`` for a residual policy: each vehicle's own base, built for its env, one by one."""
    bound = [policy.for_env(env) for env in envs.envs]

    def predict(obs, state=None, episode_start=None, deterministic=True):
        rows = [
            p.predict(o, None, np.array([s]), deterministic)[0] for p, o, s in zip(bound, obs, episode_start)
        ]
        return np.asarray(rows, dtype=np.float32), None

    return predict


def evaluation_env_spec(
    policy: Any, env_id: str | None, env_kwargs: dict[str, Any]
) -> tuple[str, dict[str, Any]]:
    """``(env_id, kwargs)`` that ``policy`` is evaluated on: its card's, or ``env_id`` with ``env_kwargs``."""
    env_spec = getattr(policy, "env_spec", None)
    if env_spec is not None:
        return env_spec(env_id, **env_kwargs)
    if env_id is None:
        raise ValueError("env_id: a policy without a card needs the id to evaluate it on")
    return env_id, dict(env_kwargs)
