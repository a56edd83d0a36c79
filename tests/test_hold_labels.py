"""Hindsight hold labels: a timer-free perched rule that holds where the pipeline's search ends."""

from __future__ import annotations

import numpy as np
import pytest

import perch_gym  # noqa: F401
from perch_gym.baselines.scripted import ScriptedPerchPolicy
from perch_gym.envs.observation import OBS_SIZE, OBS_SLICES
from perch_gym.train.hold_labels import relabel_still, still_on_four_pads
from perch_gym.train.imitation import held_fraction

STILL = 0.05  # m/s, the throttle search's still speed


def _observations(pads: list[int], speeds: list[float]) -> np.ndarray:
    obs = np.zeros((len(pads), OBS_SIZE), dtype=np.float32)
    for row, (n, speed) in enumerate(zip(pads, speeds)):
        obs[row, OBS_SLICES["guard_contacts"].start : OBS_SLICES["guard_contacts"].start + n] = 1.0
        obs[row, OBS_SLICES["velocity"].start + 1] = speed
    return obs


def test_only_still_states_on_four_pads_are_relabelled():
    obs = _observations([4, 4, 3, 0, 4], [0.0, 0.049, 0.0, 0.0, 0.051])
    labels = np.full((5, 4), 0.9, dtype=np.float32)
    out = relabel_still(obs, labels, 0.25, STILL)
    np.testing.assert_array_equal(still_on_four_pads(obs, STILL), [True, True, False, False, False])
    np.testing.assert_array_equal(out[:2], [[0.25, 0.0, 0.0, 0.0]] * 2)
    np.testing.assert_array_equal(out[2:], labels[2:])
    assert np.all(labels == 0.9)  # the input is left alone
    assert relabel_still(obs, labels, None, STILL) is labels  # no hold known: the pipeline's labels


def test_with_a_slide_gain_the_hold_rises_with_the_speed_on_four_pads():
    obs = _observations([4, 4, 4, 3], [0.0, 0.1, 0.31, 0.1])
    labels = np.full((4, 4), 0.9, dtype=np.float32)
    out = relabel_still(obs, labels, 0.25, STILL, slide_gain=3.0)
    # 0.25 + 3 per m/s x speed below 0.3 m/s; faster, or off a pad, the pipeline's label.
    np.testing.assert_allclose(out[:2], [[0.25, 0, 0, 0], [0.55, 0, 0, 0]], atol=1e-6)
    np.testing.assert_array_equal(out[2:], labels[2:])


class _TimerFreeRule:
    """The labelling rule as a policy: the held fraction when still on four pads, else the pipeline."""

    def __init__(self, expert: ScriptedPerchPolicy, fraction: float) -> None:
        self.expert, self.fraction = expert, fraction

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        action, _ = self.expert.predict(obs)
        if still_on_four_pads(obs[None, :], STILL)[0]:
            return np.array([self.fraction, 0.0, 0.0, 0.0], dtype=np.float32)
        return action


def _fly(env, policy, seed: int) -> tuple[bool, float]:
    """Success and the mean electrical power over the last 2 s."""
    obs, _ = env.reset(seed=seed)
    powers = []
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        powers.append(info["power_w"])
        if terminated or truncated:
            return bool(info["is_success"]), float(np.mean(powers[-200:]))


@pytest.mark.parametrize("incline", [0.0, 90.0])
def test_the_timer_free_rule_holds_at_the_pipelines_power(incline, make_env):
    env = make_env("perch_gym/Perch-v0", incline_deg=incline, action_type="rates", randomize=True)
    expert = ScriptedPerchPolicy(env)
    fraction = held_fraction(env, expert, seed=3)
    expert.reset()
    pipeline_power = _fly(env, lambda o: expert.predict(o)[0], seed=3)[1]
    # The hold is the search's T_min plus its margin (paper, nominal vehicle: 34% saved on the
    # ceiling, 33% on the wall; this one is randomised).
    assert fraction is not None and fraction < expert.hover_fraction
    assert pipeline_power < 0.85 * env.unwrapped.sim.hover_power_w
    expert.reset()
    perched, power = _fly(env, _TimerFreeRule(expert, fraction), seed=3)
    assert perched
    assert power == pytest.approx(pipeline_power, rel=0.03)  # the same throttle, no timers


def test_the_ground_holds_with_the_rotors_off(make_env):
    env = make_env("perch_gym/PerchGround-v0", action_type="rates", randomize=True)
    assert held_fraction(env, ScriptedPerchPolicy(env), seed=3) == 0.0
