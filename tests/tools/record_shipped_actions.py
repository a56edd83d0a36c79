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

A policy with memory (an observation history) or a residual on the pipeline
cannot be replayed on one observation alone: what its network reads depends
on the episode so far. For those the episode is flown as the benchmark flies
it (:func:`pilot`) and what is kept is the network's own input, raw (the
stacked observations; the observation beside the pipeline's action), with its
output; the test asks the loaded network for the output on that input.
"""

from __future__ import annotations

import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import perch_gym  # noqa: F401  (registers the ids)
from perch_gym.policies import POLICY_DIR, LoadedPolicy, load_policy
from perch_gym.sb3.memory import VehicleMemory

EVERY = 10
SEEDS = range(3)


def reads_its_episode(policy: LoadedPolicy) -> bool:
    """True where the network's input is more than the current observation (history, residual)."""
    return policy.history is not None or policy.residual is not None


def pilot(policy: LoadedPolicy, env: gym.Env):
    """What flies ``env``: a residual policy with its own pipeline, a history with its own memory."""
    if policy.residual is not None:
        return policy.for_env(env)
    return VehicleMemory(policy) if policy.history is not None else policy


def record(name: str) -> tuple[np.ndarray, np.ndarray]:
    policy = load_policy(name)
    env = gym.make(policy.card["env_id"], **policy.card["env_kwargs"])
    network_inputs, normalise = [], policy.normalise

    def keep_and_normalise(x: np.ndarray) -> np.ndarray:
        network_inputs.append(np.array(x, dtype=np.float32))  # the raw input, as the test will give it
        return normalise(x)

    policy.normalise = keep_and_normalise
    observations, actions = [], []
    for seed in SEEDS:
        flyer, (obs, _) = pilot(policy, env), env.reset(seed=seed)
        step, done = 0, False
        while not done:
            action, _ = flyer.predict(obs, None, np.array([step == 0]), True)
            if step % EVERY == 0 and reads_its_episode(policy):
                observations.append(network_inputs[-1])
                actions.append(policy.model.predict(normalise(network_inputs[-1]), deterministic=True)[0])
            elif step % EVERY == 0:
                observations.append(np.array(obs, dtype=np.float32))
                actions.append(np.array(action, dtype=np.float32))
            obs, _, terminated, truncated, _ = env.step(action)
            step, done = step + 1, terminated or truncated
    env.close()
    return np.array(observations), np.array(actions, dtype=np.float32)


def main() -> None:
    """Record the policies named on the command line (default: every shipped one) into the fixture.

    Entries already in the fixture and not named are kept as they are: a newly shipped
    policy is added without re-recording the others with today's loader.
    """
    path = Path(__file__).parents[1] / "data" / "shipped_actions.npz"
    names = sys.argv[1:] or sorted(p.stem for p in POLICY_DIR.glob("*.zip"))
    arrays = dict(np.load(path)) if path.is_file() and sys.argv[1:] else {}
    for name in names:
        observations, actions = record(name)
        arrays[f"{name}/observations"], arrays[f"{name}/actions"] = observations, actions
        print(f"{name}: {len(observations)} observations")
    np.savez_compressed(path, **arrays)


if __name__ == "__main__":
    main()
