"""Evaluate any policy with SB3's ``predict`` on a perch_gym id: success, crashes, perched power."""

from __future__ import annotations

from typing import Any

import numpy as np

from perch_gym.stats import wilson_interval


def evaluate(policy: Any, env_id: str, episodes: int, seed: int, n_envs: int = 10, **env_kwargs: Any) -> dict:
    """Run ``episodes`` full episodes (vehicle i seeded ``seed + i``) and summarise them.

    The mean perched power is over every control step spent perched, in W,
    beside the vehicles' free-air hover power.
    """
    import gymnasium as gym

    from perch_gym.vector import PerchVectorEnv

    spec = gym.spec(env_id)
    n = max(1, min(n_envs, episodes))
    envs = PerchVectorEnv(num_envs=n, **{**spec.kwargs, **env_kwargs})
    obs, info = envs.reset(seed=seed)
    # Each vehicle runs a fixed share of the episodes, so short (crashed)
    # episodes are not over-counted.
    quota = np.full(n, episodes // n) + (np.arange(n) < episodes % n)
    counted = np.zeros(n, dtype=int)
    successes, crashes, lengths = 0, 0, []
    perched_power: list[float] = []
    hover = float(np.mean(info["hover_power_w"]))
    steps = np.zeros(n, dtype=int)
    while np.any(counted < quota):
        actions, _ = policy.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = envs.step(actions)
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
