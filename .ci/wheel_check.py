"""Check an installed perch_gym wheel, run from outside the checkout.

Makes and steps every registered id, imports the baselines, tools and
training packages under their installed names, checks that nothing is
imported from the source tree and that the data files (schema, MJCF,
hyperparameters, shipped policies) are inside the package.
"""

import pathlib
import sys

import gymnasium as gym
import numpy as np

import perch_gym
import perch_gym.baselines.benchmark.runner
import perch_gym.baselines.scripted
import perch_gym.baselines.scripted.minco
import perch_gym.baselines.scripted.perch_planner
import perch_gym.baselines.scripted.perch_problem
import perch_gym.tools.calibration
import perch_gym.train
from perch_gym.baselines.benchmark.flights import nominal_episode
from perch_gym.baselines.benchmark.tasks import SCRIPTED_SOURCE

site = pathlib.Path(perch_gym.__file__).resolve().parent
for module in (
    perch_gym.baselines.scripted.minco,
    perch_gym.baselines.scripted.perch_problem,
    perch_gym.baselines.scripted.perch_planner,
    perch_gym.baselines.scripted,
    perch_gym.baselines.benchmark.runner,
    perch_gym.tools.calibration,
    perch_gym.train,
):
    if site not in pathlib.Path(module.__file__).resolve().parents:
        sys.exit(f"{module.__name__} imported from {module.__file__}, not the installed package at {site}")
if not (site / "baselines" / "benchmark" / "benchmark_schema.json").is_file():
    sys.exit(f"the wheel ships no baselines/benchmark/benchmark_schema.json under {site}")
if not (site / "envs_assets" / "scene.xml").is_file():
    sys.exit(f"the wheel ships no envs_assets/scene.xml under {site}")
if not (site / "train" / "hyperparams" / "ppo.yml").is_file():
    sys.exit(f"the wheel ships no train/hyperparams/ppo.yml under {site}")
if not list((site / "train" / "policies").glob("*.zip")):
    sys.exit(f"the wheel ships no train/policies/*.zip under {site}")
for env_id in perch_gym.ENV_IDS:
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    for _ in range(20):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            obs, _ = env.reset()
    if not np.all(np.isfinite(obs)):
        sys.exit(f"{env_id}: non-finite observation")
    env.close()
    print(f"{env_id}: made and stepped from {site}")

# The scripted pipeline perches from the installed package.
trace, _, _ = nominal_episode(SCRIPTED_SOURCE, 0, 0.0, max_episode_seconds=8.0)
info = trace.final_info
if not info["is_success"]:
    sys.exit("the scripted pipeline did not perch on the ceiling from the installed package")
print("scripted pipeline: perched on the ceiling from the installed package")
