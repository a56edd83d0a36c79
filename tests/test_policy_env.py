"""A loaded policy makes the env its card describes, and only that env flies it well."""

from __future__ import annotations

import json
import shutil

import gymnasium as gym
import pytest

pytest.importorskip("stable_baselines3")

from perch_gym.policies import POLICY_DIR, load_policy  # noqa: E402
from perch_gym.train.evaluate import evaluate  # noqa: E402

SHIPPED = sorted(p.stem for p in POLICY_DIR.glob("*.zip"))


def successes_over_seeds(policy, env, seeds) -> int:
    """Episodes flown by ``policy`` from each seed that end in ``is_success``."""
    successes = 0
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        terminated = truncated = False
        while not (terminated or truncated):
            obs, _, terminated, truncated, info = env.step(policy.predict(obs)[0])
        successes += bool(info["is_success"])
    return successes


@pytest.mark.parametrize("name", SHIPPED)
def test_make_env_builds_the_cards_env(name):
    policy = load_policy(name)
    card = json.loads((POLICY_DIR / f"{name}.json").read_text())
    env = policy.make_env()
    base = env.unwrapped
    assert env.spec.id == card["env_id"]
    assert base.action_type == card["env_kwargs"]["action_type"]
    assert base.randomize == card["env_kwargs"]["randomize"]
    incline = gym.spec(card["env_id"]).kwargs.get("incline_deg")
    assert base.incline_range_deg == ((incline, incline) if incline is not None else (0.0, 180.0))
    env.close()


def test_make_env_overrides_replace_the_cards_kwargs():
    policy = load_policy("ppo_PerchCeiling-v0")
    env = policy.make_env("perch_gym/Perch-v0", incline_deg=45.0, randomize=False)
    assert env.spec.id == "perch_gym/Perch-v0"
    assert env.unwrapped.incline_range_deg == (45.0, 45.0) and not env.unwrapped.randomize
    assert env.unwrapped.action_type == "attitude"  # the card's, not overridden
    vector = policy.make_vector_env(3, randomize=False)
    assert vector.num_envs == 3 and vector.envs[0].action_type == "attitude"
    env.close()
    vector.close()


def test_a_policy_without_a_card_asks_for_its_env(tmp_path):
    shutil.copy(POLICY_DIR / "ppo_PerchCeiling-v0.zip", tmp_path / "model.zip")
    policy = load_policy(tmp_path / "model.zip")
    with pytest.raises(ValueError, match="env_id"):
        policy.make_env()
    with pytest.raises(ValueError, match="env_id"):
        evaluate(policy, None, 1, 0)
    env = policy.make_env("perch_gym/PerchCeiling-v0", action_type="attitude")
    assert env.unwrapped.action_type == "attitude"
    env.close()


def test_the_cards_env_perches_where_the_default_env_crashes(make_env):
    """The ceiling PPO was trained on attitude actions; flown on the id's default (rates) it crashes."""
    policy = load_policy("ppo_PerchCeiling-v0")
    # At the card's 92%, fewer than 3 of 4 seeded episodes is a 3% event.
    assert successes_over_seeds(policy, policy.make_env(), range(4)) >= 3
    # Rates read as attitude: 0 of 10 perched when measured; one in 4 would already be no accident.
    assert successes_over_seeds(policy, make_env("perch_gym/PerchCeiling-v0", randomize=True), range(4)) == 0


def test_evaluate_flies_a_loaded_policy_on_its_cards_env():
    result = evaluate(load_policy("ppo_PerchCeiling-v0"), None, 2, seed=5, n_envs=2)
    assert result["env_kwargs"]["action_type"] == "attitude" and result["episodes"] == 2
