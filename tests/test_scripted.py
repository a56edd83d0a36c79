"""The scripted pipeline end to end, one perch per paper case, and its policy interface."""

import gymnasium as gym
import numpy as np
import pytest

from perch_gym.baselines.scripted import ScriptedPerchPolicy


def fly(env, policy, seed):
    obs, info = env.reset(seed=seed)
    start, done = True, False
    while not done:
        action, _ = policy.predict(obs, episode_start=start)
        obs, _, terminated, truncated, info = env.step(action)
        start, done = False, terminated or truncated
    return info


def sequence(values):
    """Distinct consecutive values, in order."""
    return [v for i, v in enumerate(values) if i == 0 or values[i - 1] != v]


def test_case_b_ceiling_perches_with_the_papers_throttle_search():
    env = gym.make("perch_gym/PerchCeiling-v0", randomize=True)
    policy = ScriptedPerchPolicy(env)
    info = fly(env, policy, seed=11)
    assert info["is_success"] and not info["crashed"]
    d = policy.diagnostics
    assert sequence([r["phase"] for r in d]) == ["trajectory", "mpc", "throttle"]
    assert {r["case"] for r in d} == {"b"}
    throttle_phases = sequence([r["throttle_phase"] for r in d if "throttle_phase" in r])
    assert throttle_phases == ["push", "search", "recover", "settle", "hold"]
    # The paper's shape: a drop at T_min, a push to recover, a hold at T_min + 0.05.
    t_min = policy.throttle.t_min
    assert 0.15 < t_min < policy.throttle.hover_throttle
    assert d[-1]["throttle"] == pytest.approx(t_min + 0.05)
    assert info["power_w"] < 0.8 * info["hover_power_w"]  # the ceiling effect pays
    assert all(r["mpc_status"] in ("solved", "solved inaccurate") for r in d if "mpc_status" in r)
    assert "plan_solve_time_s" in d[0]


def test_case_a_wall_perches_and_holds_by_friction():
    env = gym.make("perch_gym/PerchWall-v0")
    policy = ScriptedPerchPolicy(env)
    info = fly(env, policy, seed=0)
    assert info["is_success"] and not info["crashed"]
    phases = sequence([r["phase"] for r in policy.diagnostics])
    # The guards may touch while the brake still holds the plane's attitude, before the MPC runs.
    assert (
        phases[0] == "trajectory"
        and phases[-1] == "throttle"
        and set(phases) <= {"trajectory", "brake", "mpc", "throttle"}
    )
    assert {r["case"] for r in policy.diagnostics} == {"a"}
    assert policy.mpc.sign == -1  # case a adjusts with reversed thrust
    assert info["power_w"] < info["hover_power_w"]


def test_case_a_past_the_vertical_flies_reversed_then_presses_in_with_positive_thrust():
    # 112 deg (randomised): the reversed-thrust plan ends 3 cm short, still moving in at >= 0.4 m/s
    # and at no more than the capped reversed thrust; the MPC then flies positive thrust.
    env = gym.make("perch_gym/Perch-v0", incline_deg=112.0, randomize=True)
    policy = ScriptedPerchPolicy(env)
    config = policy.config
    info = fly(env, policy, seed=3)
    assert info["is_success"] and not info["crashed"]
    assert policy.trajectory_sign == -1 and policy.problem_case == "a" and policy.mpc.sign == 1
    phases = [r["phase"] for r in policy.diagnostics]
    assert sequence(phases)[:3] == ["flip", "settle", "trajectory"]
    end = policy.plan.sample(policy.plan.duration)
    normal = float(end.v @ (policy.rotation @ np.array([0.0, 0.0, 1.0])))
    assert normal >= config.reversed_min_normal_speed_m_s - 1e-6
    assert abs(end.thrust) <= config.reversed_max_terminal_thrust_m_s2 + 1e-6
    # The reversed hover after the flip lasts from settle_seconds to max_settle_seconds.
    settle = policy.dt * phases.count("settle")
    assert config.settle_seconds <= settle <= config.max_settle_seconds + policy.dt


def test_case_c_ground_flips_lands_on_the_guards_and_stops_the_rotors():
    env = gym.make("perch_gym/PerchGround-v0", randomize=True)
    policy = ScriptedPerchPolicy(env)
    info = fly(env, policy, seed=5)
    assert info["is_success"] and not info["crashed"]
    phases = sequence([r["phase"] for r in policy.diagnostics])
    assert phases == ["flip", "settle", "trajectory", "mpc", "throttle"]
    assert policy.throttle.phase == "rotors_off" and policy.throttle.t_min is None
    avionics = env.unwrapped.sim.params.power.avionics_power_w
    assert info["power_w"] == pytest.approx(avionics, abs=0.5)  # rotors off: avionics only


def test_sb3_evaluate_policy_takes_it_unchanged():
    from stable_baselines3.common.evaluation import evaluate_policy

    env = gym.make("perch_gym/PerchCeiling-v0", max_episode_seconds=3.0)
    mean, _ = evaluate_policy(ScriptedPerchPolicy(env), env, n_eval_episodes=2)
    assert np.isfinite(mean) and mean > 0.0  # progress and contact pay; no crash penalty


def test_attitude_actions_perch_on_the_ceiling():
    env = gym.make("perch_gym/PerchCeiling-v0", action_type="attitude")
    assert fly(env, ScriptedPerchPolicy(env), seed=2)["is_success"]


def test_attitude_actions_perch_on_a_45_degree_slope():
    """The attitude action has no rate feed-forward; the plan's attitude leads by 1/k to make up for it.

    Without the lead the turn lagged about 19 deg at the touch and the vehicle came to rest on its duct
    rims: 0 of 3 perched (seeds 100-102); with it 4 of 4 (seeds 200-203).
    """
    env = gym.make("perch_gym/Perch-v0", incline_deg=45.0, action_type="attitude", randomize=True)
    assert fly(env, ScriptedPerchPolicy(env), seed=100)["is_success"]


def test_bad_use_is_a_clear_error():
    with pytest.raises(ValueError, match="action_type"):
        ScriptedPerchPolicy(gym.make("perch_gym/PerchCeiling-v0", action_type="motors"))
    policy = ScriptedPerchPolicy(gym.make("perch_gym/PerchCeiling-v0"))
    with pytest.raises(ValueError, match="observation"):
        policy.predict(np.zeros((2, 32), dtype=np.float32))
