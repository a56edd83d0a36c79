"""The scripted pipeline end to end, one perch per paper case, and its policy interface."""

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


def test_case_b_ceiling_perches_with_the_papers_throttle_search(make_env):
    env = make_env("perch_gym/PerchCeiling-v0", randomize=True)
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


def test_case_a_wall_perches_and_holds_by_friction(make_env):
    env = make_env("perch_gym/PerchWall-v0")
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


def test_case_a_past_the_vertical_flies_reversed_then_presses_in_with_positive_thrust(make_env):
    # 112 deg (randomised): the reversed-thrust plan ends 3 cm short, still moving in at 0.8-1.0 m/s
    # (the steep slopes' bounds) and at no more than the capped reversed thrust; the MPC then
    # flies positive thrust.
    env = make_env("perch_gym/Perch-v0", incline_deg=112.0, randomize=True)
    policy = ScriptedPerchPolicy(env)
    config = policy.config
    info = fly(env, policy, seed=3)
    assert info["is_success"] and not info["crashed"]
    assert policy.trajectory_sign == -1 and policy.problem_case == "a" and policy.mpc.sign == 1
    phases = [r["phase"] for r in policy.diagnostics]
    assert [p for p in sequence(phases) if p != "rise"][:3] == ["flip", "settle", "trajectory"]
    end = policy.plan.sample(policy.plan.duration)
    normal = float(end.v @ (policy.rotation @ np.array([0.0, 0.0, 1.0])))
    assert config.steep_min_normal_speed_m_s - 1e-6 <= normal <= config.steep_max_normal_speed_m_s + 1e-6
    assert abs(end.thrust) <= config.reversed_max_terminal_thrust_m_s2 + 1e-6
    # The reversed hover after the flip lasts from settle_seconds to max_settle_seconds.
    settle = policy.dt * phases.count("settle")
    assert config.settle_seconds <= settle <= config.max_settle_seconds + policy.dt


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_just_past_the_vertical_the_reversed_plan_arrives_fast_enough_to_touch(seed, make_env):
    # At 96 deg gravity pulls a stopped vehicle toward the board at only 0.1 g while it slides
    # down at g: plans ending at 0.4-0.6 m/s left a lagging vehicle short of the board, and
    # it fell along it (0 of 20 perched on seeds 5000-5019). Ending at 0.8-1.0 m/s, it touches.
    env = make_env("perch_gym/Perch-v0", incline_deg=96.0, randomize=True)
    policy = ScriptedPerchPolicy(env)
    config = policy.config
    info = fly(env, policy, seed=seed)
    assert info["is_success"] and not info["crashed"]
    assert policy.trajectory_sign == -1
    end = policy.plan.sample(policy.plan.duration)
    normal = float(end.v @ (policy.rotation @ np.array([0.0, 0.0, 1.0])))
    assert config.steep_min_normal_speed_m_s - 1e-6 <= normal <= config.steep_max_normal_speed_m_s + 1e-6


def test_a_start_too_low_for_the_flip_climbs_first_and_perches(make_env):
    # Seed 9106 at 96 deg starts 0.67 m over the floor; the flip and the reversed hover lose
    # 0.59-0.75 m, and this start reached the floor 0.67 s in before the climb. The climb's
    # test is the height over the board's lowest edge, which the floor is never above.
    env = make_env("perch_gym/Perch-v0", incline_deg=96.0, randomize=True)
    policy = ScriptedPerchPolicy(env)
    sim = env.unwrapped.sim
    obs, _ = env.reset(seed=9106)
    assert sim.data.qpos[2] < 0.7
    alpha = np.radians(96.0)
    edge_height = sim.plane_centre[2] - sim.board_half_size_m * np.sin(alpha)  # the board's lowest edge
    heights, phases, done = [], [], False
    while not done:
        action, _ = policy.predict(obs)
        phases.append(policy.diagnostics[-1]["phase"])
        heights.append(float(sim.data.qpos[2]))
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    assert info["is_success"] and not info["crashed"]
    first_flip = phases.index("flip")
    assert phases[0] == "rise" and first_flip > 0
    assert heights[first_flip] - edge_height >= policy.config.min_flip_height_m - 0.02  # one step's climb
    assert min(heights) > 0.1


def test_the_brake_slows_a_fast_approach_to_the_arrival_limit_by_kinematics(make_env):
    # 112 deg, reversed trajectory then positive MPC: the MPC cannot slow an approach, so the
    # brake's reversed thrust T must leave a normal acceleration (pull - T) that takes the
    # speed from v to the limit over the gap: limit^2 = v^2 + 2 (pull - T) gap.
    env = make_env("perch_gym/Perch-v0", incline_deg=112.0)
    policy = ScriptedPerchPolicy(env)
    obs, _ = env.reset(seed=0)
    policy.predict(obs)
    assert policy.trajectory_sign == -1 and policy.mpc_sign == 1
    pull = 9.81 * np.cos(np.radians(180.0 - 112.0))  # gravity toward a board past the vertical
    limit, gap = policy.config.max_arrival_speed_m_s, 0.2
    p = np.array([0.0, 0.0, -(gap + policy.pad_height_m)])
    thrust = policy._braking_thrust(p, np.array([0.0, -0.7, 0.85]))
    assert thrust == pytest.approx(pull - (limit**2 - 0.85**2) / (2 * gap), rel=1e-3)
    # Slow enough that gravity and the MPC's least push arrive under the limit: no braking.
    near = np.array([0.0, 0.0, -(0.05 + policy.pad_height_m)])  # 5 cm to go
    slow = np.sqrt(limit**2 - 2 * (pull + policy.config.mpc.min_thrust) * 0.05) - 0.01
    assert policy._braking_thrust(near, np.array([0.0, 0.0, slow])) is None
    assert policy._braking_thrust(near, np.array([0.0, 0.0, slow + 0.02])) is not None
    assert policy._braking_thrust(p, np.array([0.0, 0.0, -0.3])) is None  # moving away


def test_a_vehicle_behind_its_reversed_plan_brakes_and_perches_at_112_degrees(make_env):
    # Seed 9009: the plan's end finds the vehicle 25 cm out at 0.8 m/s; pressed on by gravity and
    # the MPC's least thrust it touched at 1.5 m/s (a crash) with the steep slopes' faster plan
    # ends and no arrival brake.
    env = make_env("perch_gym/Perch-v0", incline_deg=112.0, randomize=True)
    policy = ScriptedPerchPolicy(env)
    info = fly(env, policy, seed=9009)
    assert info["is_success"] and not info["crashed"]
    brake_steps = [r for r in policy.diagnostics if r["phase"] == "brake"]
    assert len(brake_steps) * policy.dt > policy.config.max_brake_seconds - 1e-9  # braked past the turn


def test_case_c_ground_flips_lands_on_the_guards_and_stops_the_rotors(make_env):
    env = make_env("perch_gym/PerchGround-v0", randomize=True)
    policy = ScriptedPerchPolicy(env)
    info = fly(env, policy, seed=5)
    assert info["is_success"] and not info["crashed"]
    phases = sequence([r["phase"] for r in policy.diagnostics])
    assert phases == ["flip", "settle", "trajectory", "mpc", "throttle"]
    assert policy.throttle.phase == "rotors_off" and policy.throttle.t_min is None
    avionics = env.unwrapped.sim.params.power.avionics_power_w
    assert info["power_w"] == pytest.approx(avionics, abs=0.5)  # rotors off: avionics only


def test_sb3_evaluate_policy_takes_it_unchanged(make_env):
    from stable_baselines3.common.evaluation import evaluate_policy

    env = make_env("perch_gym/PerchCeiling-v0", max_episode_seconds=3.0)
    mean, _ = evaluate_policy(ScriptedPerchPolicy(env), env, n_eval_episodes=2)
    assert np.isfinite(mean) and mean > 0.0  # progress and contact pay; no crash penalty


def test_attitude_actions_perch_on_the_ceiling(make_env):
    env = make_env("perch_gym/PerchCeiling-v0", action_type="attitude")
    assert fly(env, ScriptedPerchPolicy(env), seed=2)["is_success"]


def test_attitude_actions_perch_on_a_45_degree_slope(make_env):
    """The attitude action's target is set ahead so that the env's attitude loop turns at the plan's rates.

    Aimed at the plan's axis itself, the turn lagged about 19 deg at the touch and the vehicle came
    to rest on its duct rims: 0 of 3 perched (seeds 100-102).
    """
    env = make_env("perch_gym/Perch-v0", incline_deg=45.0, action_type="attitude", randomize=True)
    assert fly(env, ScriptedPerchPolicy(env), seed=100)["is_success"]


@pytest.mark.parametrize("seed", [9200, 9201])
def test_attitude_actions_perch_on_the_wall(seed, make_env):
    # With the target on the plan's axis plus a 1/k lead, the wall's last turn lagged 56 deg at the
    # plan's end and every episode crashed (0 of 4, seeds 9200-9203).
    env = make_env("perch_gym/Perch-v0", incline_deg=90.0, action_type="attitude", randomize=True)
    info = fly(env, ScriptedPerchPolicy(env), seed=seed)
    assert info["is_success"] and not info["crashed"]


def test_bad_use_is_a_clear_error(make_env):
    with pytest.raises(ValueError, match="action_type"):
        ScriptedPerchPolicy(make_env("perch_gym/PerchCeiling-v0", action_type="motors"))
    policy = ScriptedPerchPolicy(make_env("perch_gym/PerchCeiling-v0"))
    with pytest.raises(ValueError, match="observation"):
        policy.predict(np.zeros((2, 32), dtype=np.float32))
