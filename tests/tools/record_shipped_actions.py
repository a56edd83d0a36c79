"""Record what every shipped policy does on observations of its own env (the fixture of test_safe_loading).

Run once, before the loader changed, with the loader of commit 64d0f0d (which
unpickled ``<stem>.vecnormalize.pkl``)::

    MUJOCO_GL=egl python tests/tools/record_shipped_actions.py

It flies each shipped policy from seeds 0..2 on its card's env and keeps every
10th observation and the deterministic action the policy took there, into
``tests/data/shipped_actions.npz``. The test then asks today's loader for
the actions on the same observations and wants them bit for bit.
``ppo-scratch_PerchWall-v0``, shipped later, was recorded the same way from
its training run's own files (SB3's ``PPO.load`` and the run's pickled
``VecNormalize``) before its statistics were converted to ``.npz``.
``ppo_Perch-v0``, shipped later still, never had a pickle (its run wrote
``.npz`` statistics): its entry was added with this file's ``record`` and the
loader of its day, so that later loaders must act as that one did;
``sbx_sac_PerchCeiling-v0`` (an SBX model, saved pickle-free by its run) likewise.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

import perch_gym  # noqa: F401  (registers the ids)
from perch_gym.policies import POLICY_DIR, load_policy

EVERY = 10
SEEDS = range(3)


def record(name: str) -> tuple[np.ndarray, np.ndarray]:
    policy = load_policy(name)
    env = gym.make(policy.card["env_id"], **policy.card["env_kwargs"])
    observations, actions = [], []
    for seed in SEEDS:
        obs, _ = env.reset(seed=seed)
        step, done = 0, False
        while not done:
            action, _ = policy.predict(obs, deterministic=True)
            if step % EVERY == 0:
                observations.append(np.array(obs, dtype=np.float32))
                actions.append(np.array(action, dtype=np.float32))
            obs, _, terminated, truncated, _ = env.step(action)
            step, done = step + 1, terminated or truncated
    env.close()
    return np.array(observations), np.array(actions)


def main() -> None:
    arrays = {}
    for name in sorted(p.stem for p in POLICY_DIR.glob("*.zip")):
        observations, actions = record(name)
        arrays[f"{name}/observations"], arrays[f"{name}/actions"] = observations, actions
        print(f"{name}: {len(observations)} observations")
    np.savez_compressed(Path(__file__).parents[1] / "data" / "shipped_actions.npz", **arrays)


if __name__ == "__main__":
    main()
