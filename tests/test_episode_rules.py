"""Crash and end-of-episode rules, placement, copies, reward bounds, logging, portability."""

from __future__ import annotations

import copy
import functools
import logging
import math
import pickle
import re
import subprocess
import sys
import warnings

import mujoco
import numpy as np
import pytest

import perch_gym  # noqa: F401
from perch_gym.envs.task import REWARD_TERMS, TaskConfig, term_bounds
from perch_gym.params import GRAVITY, ProximityParams, RotorParams, nominal_mass_kg
from perch_gym.physics import power
from perch_gym.physics.proximity import rotor_gain
from perch_gym.sim import MIN_START_HEIGHT_M
from tests.helpers import ANY_INCLINE, CEILING, GROUND, WALL

LIMIT = TaskConfig.crash_impact_speed_m_s
# Share of full thrust that carries the nominal vehicle (paper: T/W 2.5, so 0.4).
HOVER_COLLECTIVE = nominal_mass_kg() * GRAVITY / (4 * RotorParams().max_thrust_n)


@pytest.fixture
def make_noiseless(make_env):
    """The shared env maker with attitude actions and no reset noise: these rules need exact starts."""
    return functools.partial(make_env, action_type="attitude", reset_noise_scale=0.0)


def launch(env, gap_m: float, normal_speed: float, upside_down: bool = False):
    """Perched attitude (or its flip), pads ``gap_m`` from the board, moving into it."""
    env.reset(seed=0)
    sim = env.unwrapped.sim
    rot = sim.plane_rot.copy()
    if upside_down:
        rot = rot @ np.diag([1.0, -1.0, -1.0])  # body +z away from the board
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, rot.reshape(9))
    standoff = sim.pad_height_m if not upside_down else 0.1
    position = sim.plane_centre - sim.plane_rot[:, 2] * (standoff + gap_m)
    hover = power.hover_speed(sim.params.rotor, sim.mass_kg)
    sim.reset(position, quat, velocity=normal_speed * sim.plane_rot[:, 2], rotor_speed=hover)


def run_until_touch(env, action, steps=40):
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(action)
        if info["guard_contacts"].any() or terminated:
            return obs, reward, terminated, truncated, info
    raise AssertionError("never touched the board")


# ------------------------------------------------------------------ crash rules
@pytest.mark.parametrize("env_id", [CEILING, WALL])
@pytest.mark.parametrize("speed", [0.8, 1.3, 1.7, 2.0, 3.0, 5.0])
def test_pad_first_impact_speed_is_read_before_the_contact(env_id, speed, make_noiseless):
    # No proximity effect: no normal force before the touch.
    env = make_noiseless(env_id, ceiling_effect=False, ground_effect=False)
    launch(env, gap_m=0.02, normal_speed=speed)
    action = np.array([HOVER_COLLECTIVE, 0.0, 0.0, 0.0], dtype=np.float32)
    *_, terminated, _, info = run_until_touch(env, action)
    # Hover thrust m g balances gravity at the ceiling; at the wall it pushes into the wall (gravity
    # acts along it): over the 2 cm gap v^2 = v0^2 + 2 g sin(incline) gap.
    incline = math.radians(env.unwrapped.sim.incline_deg)
    expected = math.sqrt(speed**2 + 2 * GRAVITY * math.sin(incline) * 0.02)
    assert info["impact_speed_m_s"] == pytest.approx(expected, abs=0.03)
    assert terminated is (expected > LIMIT)
    assert info["crashed"] is (expected > LIMIT)
    if expected > LIMIT:
        assert info["reward_crash"] == pytest.approx(-TaskConfig.w_crash)


@pytest.mark.parametrize(("limit", "crash"), [(1.0, True), (1.5, False)])
def test_impact_limit_is_a_parameter(limit, crash, make_noiseless):
    env = make_noiseless(crash_impact_speed_m_s=limit, ceiling_effect=False)
    launch(env, gap_m=0.02, normal_speed=1.25)
    *_, terminated, _, info = run_until_touch(env, np.array([HOVER_COLLECTIVE, 0, 0, 0], dtype=np.float32))
    assert info["impact_speed_m_s"] == pytest.approx(1.25, abs=0.03) and terminated is crash


def test_body_contact_crashes(make_env):
    env = make_env(GROUND, action_type="motors", reset_noise_scale=0.0)
    env.reset(seed=0)
    sim = env.unwrapped.sim
    # Upright just above the ground board, rotors off: the battery side lands first.
    above = sim.plane_centre + np.array([0.0, 0.0, 0.06])
    sim.reset(above, np.array([1.0, 0.0, 0.0, 0.0]), rotor_speed=0.0)
    for _ in range(30):
        *_, terminated, _, info = env.step(np.zeros(4, dtype=np.float32))
        if terminated:
            break
    assert terminated and info["crashed"] and not info["guard_contacts"].any()


def test_pad_touching_the_floor_crashes(make_env):
    env = make_env(CEILING, action_type="motors", reset_noise_scale=0.0)
    env.reset(seed=0)
    sim = env.unwrapped.sim
    # Upside down just above the floor: the top-side pads land on the floor, not the board.
    sim.reset(np.array([0.0, 0.0, 0.08]), np.array([0.0, 1.0, 0.0, 0.0]), rotor_speed=0.0)
    for _ in range(30):
        *_, terminated, _, info = env.step(np.zeros(4, dtype=np.float32))
        if terminated:
            break
    assert terminated and info["crashed"]
    assert not info["guard_contacts"].any()  # none on the board


def test_leaving_the_flight_ball_crashes(make_noiseless):
    env = make_noiseless(flight_radius_m=1.5)
    env.reset(seed=0)
    sim = env.unwrapped.sim
    away = -sim.plane_rot[:, 2]
    sim.reset(sim.plane_centre + away * 1.45, np.array([1.0, 0, 0, 0]), velocity=away * 3.0)
    for _ in range(5):
        *_, terminated, _, info = env.step(np.array([HOVER_COLLECTIVE, 0, 0, 0], dtype=np.float32))
        if terminated:
            break
    assert terminated and info["crashed"] and not info["guard_contacts"].any()
    assert np.linalg.norm(info["position"]) > 1.5


def test_gentle_perch_is_no_crash(make_noiseless):
    env = make_noiseless()
    launch(env, gap_m=0.01, normal_speed=0.3)
    action = np.array([HOVER_COLLECTIVE * 1.1, 0.0, 0.0, 0.0], dtype=np.float32)
    for _ in range(100):
        *_, terminated, _, info = env.step(action)
        assert not terminated
    assert info["guard_contacts"].all() and info["perched"]


# -------------------------------------------------------------------- placement
@pytest.mark.parametrize("randomize", [False, True])
@pytest.mark.parametrize(("start_distance", "noise"), [(0.55, 1.0), (1.0, 10.0), (2.5, 10.0)])
def test_start_and_board_above_the_floor_at_every_incline(start_distance, noise, randomize, make_env):
    env = make_env(ANY_INCLINE, start_distance=start_distance, randomize=randomize, reset_noise_scale=noise)
    sim = env.unwrapped.sim
    board = sim.board_geom_id
    # The corners of the board's surface: the collision box's face toward the free side (plane -z).
    corners = np.array([[sx, sy, -1.0] for sx in (-1, 1) for sy in (-1, 1)]) * sim.model.geom_size[board]
    for seed in range(40):
        _, info = env.reset(seed=seed)
        assert sim.data.qpos[2] >= MIN_START_HEIGHT_M, (seed, info["incline_deg"])
        world = sim.data.geom_xpos[board] + corners @ sim.data.geom_xmat[board].reshape(3, 3).T
        assert world[:, 2].min() >= -1e-9, (seed, info["incline_deg"])
        *_, terminated, _, step_info = env.step(np.zeros(4, dtype=np.float32))
        assert not terminated and not step_info["crashed"], (seed, info["incline_deg"])


@pytest.mark.parametrize(
    ("env_id", "kwargs", "message"),
    [
        (CEILING, {"plane_offset": (0, 0, -1.5)}, r"start_distance=.*plane_offset="),
        (GROUND, {"plane_offset": (0, 0, -0.2)}, r"start_distance=.*plane_offset="),
        (ANY_INCLINE, {"plane_offset": (0, 0, -0.9)}, r"start_distance=.*plane_offset="),
        (
            WALL,
            {"start_distance": 0.25},
            r"start_distance must be in \[0.333, 2.5\] m here, got 0.25: .*noise",
        ),
        (
            CEILING,
            {"start_distance": 0.5, "reset_noise_scale": 10},
            r"start_distance must be in \[\d.\d{3}, 2.5\] m here, got 0.5: .*reset_noise_scale=10",
        ),
    ],
)
def test_placement_touching_the_board_or_under_the_floor_is_rejected(env_id, kwargs, message, make_env):
    with pytest.raises(ValueError, match=message):
        make_env(env_id, **kwargs)


# ---------------------------------------------------------------- copy / pickle
@pytest.mark.parametrize("clone", ["deepcopy", "pickle"])
def test_copy_mid_episode_is_an_independent_working_env(clone, make_env):
    env = make_env(CEILING, action_type="rates", wind_speed=3.0)
    env.reset(seed=3)
    roll = np.array([0.45, 0.5, 0.0, 0.0], dtype=np.float32)
    for _ in range(20):
        env.step(roll)
    twin = copy.deepcopy(env) if clone == "deepcopy" else pickle.loads(pickle.dumps(env))
    for _ in range(30):
        a, b = env.step(roll), twin.step(roll)
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1] == b[1]
    rotation = a[0][6:15].reshape(3, 3)
    assert rotation[2, 2] < 0.99  # the copy's attitude moved with the roll
    twin.step(np.zeros(4, dtype=np.float32))  # stepping one leaves the other alone
    assert env.unwrapped.sim.time_s != twin.unwrapped.sim.time_s


# ---------------------------------------------------------- stepping after the end
def _fall_to_crash(env):
    env.reset(seed=0)
    for _ in range(200):
        result = env.step(np.array([-1.0, 0, 0, 0], dtype=np.float32))
        if result[2]:
            return result
    raise AssertionError("did not crash")


def test_steps_after_a_crash_repeat_the_end_with_zero_reward(make_noiseless):
    env = make_noiseless()
    obs, reward, *_, info = _fall_to_crash(env)
    assert reward <= -TaskConfig.w_crash + 1.0
    with pytest.warns(UserWarning, match="after the episode ended"):
        again = env.step(np.zeros(4, dtype=np.float32))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # only once
        for _ in range(5):
            later = env.step(np.ones(4, dtype=np.float32))
    for result in (again, later):
        np.testing.assert_array_equal(result[0], obs)
        assert result[1] == 0.0 and result[2] is True and result[3] is False
        assert result[4]["time_s"] == info["time_s"] and result[4]["crashed"]
        assert all(result[4][f"reward_{t}"] == 0.0 for t in REWARD_TERMS)
    env.reset(seed=1)
    assert not env.step(np.array([HOVER_COLLECTIVE, 0, 0, 0], dtype=np.float32))[2]


def test_steps_after_a_physics_error_stay_ended(make_noiseless):
    env = make_noiseless()
    env.reset(seed=0)
    env.unwrapped.sim.data.qvel[:] = 1e9
    obs, _, terminated, _, info = env.step(np.zeros(4, dtype=np.float32))
    assert terminated and info["physics_error"]
    with pytest.warns(UserWarning, match="after the episode ended"):
        for _ in range(10):
            result = env.step(np.zeros(4, dtype=np.float32))
    assert result[1] == 0.0 and result[2] and result[4]["physics_error"]
    assert result[4]["time_s"] == info["time_s"]
    np.testing.assert_array_equal(result[0], obs)


def test_steps_after_truncation_stay_ended(make_noiseless):
    env = make_noiseless(max_episode_seconds=0.1)
    env.reset(seed=0)
    results = [env.step(np.array([HOVER_COLLECTIVE, 0, 0, 0], dtype=np.float32)) for _ in range(10)]
    assert [r[3] for r in results] == [False] * 9 + [True]
    with pytest.warns(UserWarning, match="after the episode ended"):
        after = env.step(np.zeros(4, dtype=np.float32))
    assert after[3] is True and after[1] == 0.0


# ----------------------------------------------------------------- time limit
@pytest.mark.parametrize("seconds", [0.3, 20.0])
def test_max_episode_seconds_alone_sets_the_time_limit(seconds, make_noiseless):
    env = make_noiseless(max_episode_seconds=seconds)
    assert env.spec.max_episode_steps is None  # the env truncates itself: one source
    env.reset(seed=0)
    env.unwrapped.sim.set_wind(np.zeros(3))
    steps, truncated = 0, False
    while not truncated:
        *_, terminated, truncated, info = env.step(np.array([HOVER_COLLECTIVE, 0, 0, 0], dtype=np.float32))
        assert not terminated
        steps += 1
        if seconds > 1.0 and steps == 200:
            return  # a long limit: 2 s flown untruncated is enough
    assert steps == round(seconds / TaskConfig.control_dt)
    assert info["time_s"] == pytest.approx(seconds)


# --------------------------------------------------------------- reward bounds
EXTREME_VEHICLES = [
    {"thrust_coeff": 1e-4, "max_speed_rad_s": 20000.0},
    {"thrust_coeff": 1e-9, "mass_kg": 5.0},
    {"efficiency": 0.05, "avionics_power_w": 1000.0},
    {"torque_to_thrust": 0.1, "hover_power_target_w": 10000.0, "drag_area_m2": 1.0},
]


@pytest.mark.parametrize("vehicle", EXTREME_VEHICLES, ids=lambda v: ",".join(v))
def test_every_reward_term_stays_within_its_bound(vehicle, make_env):
    env = make_env(CEILING, action_type="motors", vehicle=vehicle)
    bounds = term_bounds(TaskConfig.control_dt)
    rng = np.random.default_rng(0)
    for episode in range(3):
        env.reset(seed=episode)
        for _ in range(200):
            _, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, 4).astype(np.float32))
            for term in REWARD_TERMS:
                weight = getattr(TaskConfig, f"w_{term}")
                lo, hi = bounds[term]
                assert weight * lo - 1e-12 <= info[f"reward_{term}"] <= weight * hi + 1e-12, (term, info)
            assert reward == pytest.approx(sum(info[f"reward_{t}"] for t in REWARD_TERMS), abs=1e-9)
            if terminated or truncated:
                break


def test_power_term_is_the_steps_energy(make_noiseless):
    env = make_noiseless()
    env.reset(seed=0)
    sim = env.unwrapped.sim
    energy_before = sim.energy_j
    *_, info = env.step(np.array([0.9, 0.0, 0.0, 0.0], dtype=np.float32))  # power rising within the step
    step_energy = sim.energy_j - energy_before
    assert info["reward_power"] == pytest.approx(
        -TaskConfig.w_power * step_energy / sim.hover_power_w, rel=1e-12
    )
    assert step_energy != pytest.approx(info["power_w"] * TaskConfig.control_dt, rel=1e-3)


# ------------------------------------------------------------------- logging
def test_divergence_writes_no_log_file_and_logs_a_warning(tmp_path, monkeypatch, caplog, make_noiseless):
    monkeypatch.chdir(tmp_path)
    env = make_noiseless()
    env.reset(seed=0)
    env.unwrapped.sim.data.qvel[:] = 1e12
    with caplog.at_level(logging.WARNING, logger="perch_gym"):
        *_, terminated, _, info = env.step(np.zeros(4, dtype=np.float32))
    assert terminated and info["physics_error"]
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert any("unstable" in r.getMessage() for r in caplog.records)


# --------------------------------------------------------------- portability
_FALLBACK = """
import glob, warnings
glob.glob = lambda pattern: []  # as on a platform whose library name we do not know
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    import perch_gym.util.jit as j
import gymnasium as gym, numpy as np, perch_gym
assert not j.COMPILED
assert [str(w.message) for w in caught if "interpreted" in str(w.message)], caught
env = gym.make("perch_gym/PerchCeiling-v0", action_type="attitude")
env.reset(seed=0)
for _ in range(3):
    obs, *_ = env.step(np.array([0.45, 0.1, 0.0, 0.0], dtype=np.float32))
print(repr(obs.tolist()))
"""


def test_unlinkable_library_falls_back_to_the_interpreted_loop(make_env):
    result = subprocess.run([sys.executable, "-c", _FALLBACK], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    interpreted = np.array(eval(result.stdout.strip().splitlines()[-1]), dtype=np.float32)
    env = make_env(CEILING, action_type="attitude")
    env.reset(seed=0)
    for _ in range(3):
        obs, *_ = env.step(np.array([0.45, 0.1, 0.0, 0.0], dtype=np.float32))
    np.testing.assert_allclose(interpreted, obs, atol=1e-6)


# -------------------------------------------------------------- render settings
@pytest.mark.parametrize(("control_dt", "fps"), [(0.01, 100), (0.02, 50)])
def test_render_fps_matches_the_control_period(control_dt, fps, make_env):
    env = make_env(CEILING, control_dt=control_dt)
    assert env.metadata["render_fps"] == fps == round(1 / env.unwrapped.dt)


def test_render_larger_than_the_default_framebuffer(make_env):
    env = make_env(CEILING, render_mode="rgb_array", width=1600, height=1200)
    env.reset(seed=0)
    assert env.render().shape == (1200, 1600, 3)


def test_gymnasium_mujoco_attributes(make_env):
    env = make_env(CEILING)
    inner = env.unwrapped
    assert inner.dt == TaskConfig.control_dt
    assert isinstance(inner.model, mujoco.MjModel) and isinstance(inner.data, mujoco.MjData)
    assert inner.data is inner.sim.data


# ------------------------------------------------------------- smaller defects
def test_adhesive_friction_does_not_survive_reset(make_noiseless):
    env = make_noiseless(vehicle={"pad_adhesion_n": 8.0})
    launch(env, gap_m=0.005, normal_speed=0.2)
    sim = env.unwrapped.sim
    for _ in range(50):
        env.step(np.array([HOVER_COLLECTIVE * 1.1, 0, 0, 0], dtype=np.float32))
    assert np.any(sim.model.geom_friction[sim.pad_geom_ids, 0] > 1.0 + 1e-9)
    env.reset(seed=1)
    np.testing.assert_array_equal(
        sim.model.geom_friction[sim.pad_geom_ids, 0], sim.params.contact.pad_friction
    )


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"vehicle": 5}, "vehicle must be None or a dict"),
        ({"physics_dt": float("nan")}, "physics_dt must be in [0.0001, 0.01]"),
        ({"alignment_length_m": -1}, "alignment_length_m"),
        ({"flight_radius_m": -1}, "flight_radius_m"),
        ({"perch_tilt_deg": -5}, "perch_tilt_deg"),
        ({"crash_impact_speed_m_s": -1}, "crash_impact_speed_m_s"),
        ({"start_position_noise_m": 5.0}, "start_position_noise_m"),
        ({"start_rate_noise_rad_s": 100.0}, "start_rate_noise_rad_s"),
        ({"w_crash": -1.0}, "w_crash"),
        ({"ceiling_effect": "no"}, "ceiling_effect must be True or False"),
        ({"ground_effect": 1}, "ground_effect must be True or False"),
        ({"randomize": "yes"}, "randomize must be True or False"),
    ],
    ids=lambda v: repr(v) if isinstance(v, dict) else None,
)
def test_bad_values_name_the_parameter(kwargs, message, make_env):
    with pytest.raises(ValueError, match=re.escape(message)):
        make_env(CEILING, **kwargs)


def test_every_task_field_has_a_range():
    from perch_gym.envs import task

    for field in TaskConfig.__dataclass_fields__:
        default = getattr(TaskConfig, field)
        assert task.check_task_value(field, default) == default  # defaults are inside their ranges


@pytest.mark.parametrize("omega", [0.0, -0.0])
def test_stopped_rotor_has_no_proximity_gain(omega):
    # Close to the ground below (0.04 m) and a ceiling above: a spinning rotor would read > 1.
    p = ProximityParams()
    model = (
        RotorParams().prop_radius_m, p.ceiling_a0, p.ceiling_min_h_ratio, p.ground_min_h_ratio,
        p.max_h_ratio, p.taper_start_h_ratio, True, True,
    )  # fmt: skip
    assert rotor_gain(omega, 0.04, 0.04, *model) == 1.0
    assert rotor_gain(1.0, 0.04, 0.04, *model) > 1.0
    assert math.copysign(1.0, omega) in (1.0, -1.0)


# --------------------------------------------------- ducts: the guards' frame
def _tilted_drop(env, over_board: bool, tilt_deg: float, gap_m: float, speed: float):
    """Upside down (pads down) and tilted about body x so that a duct rim is lowest; ``gap_m`` above."""
    env.reset(seed=0)
    sim = env.unwrapped.sim
    m, d = sim.model, sim.data
    half = math.radians(180.0 + tilt_deg) / 2
    quat = np.array([math.cos(half), math.sin(half), 0.0, 0.0])
    centre = sim.plane_centre.copy() if over_board else np.array([2.0, 0.0, 0.0])  # floor, off the board
    target = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "board" if over_board else "floor")
    ducts = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"duct{i}") for i in range(4)]
    pads = sim.pad_geom_ids
    sim.reset(centre + np.array([0.0, 0.0, 0.3]), quat, rotor_speed=0.0)
    distance = [mujoco.mj_geomDistance(m, d, g, target, 1.0, None) for g in ducts]
    pad_distance = min(mujoco.mj_geomDistance(m, d, g, target, 1.0, None) for g in pads)
    assert min(distance) < pad_distance  # a duct rim leads
    drop = min(distance) - gap_m
    start = centre + np.array([0.0, 0.0, 0.3 - drop])
    sim.reset(start, quat, velocity=np.array([0.0, 0.0, -speed]), rotor_speed=0.0)


def _fall(env, steps=25):
    for _ in range(steps):
        *_, terminated, _, info = env.step(np.zeros(4, dtype=np.float32))
        if terminated:
            break
    return terminated, info


def test_a_duct_rim_on_the_board_is_a_guard_contact_not_a_crash(make_env):
    env = make_env(GROUND, action_type="motors", reset_noise_scale=0.0)
    _tilted_drop(env, over_board=True, tilt_deg=40.0, gap_m=0.005, speed=0.3)
    terminated, info = _fall(env)
    # Touched at about sqrt(0.3^2 + 2 g 5 mm) = 0.45 m/s: rim first, then the pads; no crash.
    assert not terminated and not info["crashed"] and info["guard_contacts"].any()
    assert info["impact_speed_m_s"] == pytest.approx(0.0) or info["impact_speed_m_s"] < LIMIT


def test_a_hard_duct_first_impact_crashes_by_the_impact_rule(make_env):
    env = make_env(GROUND, action_type="motors", reset_noise_scale=0.0)
    _tilted_drop(env, over_board=True, tilt_deg=40.0, gap_m=0.003, speed=2.0)
    terminated, info = _fall(env, steps=1)
    assert terminated and info["crashed"]
    assert info["impact_speed_m_s"] == pytest.approx(2.0, abs=0.05)  # read at the rim's first touch


def test_a_duct_on_anything_but_the_board_crashes(make_env):
    env = make_env(CEILING, action_type="motors", reset_noise_scale=0.0)
    _tilted_drop(env, over_board=False, tilt_deg=40.0, gap_m=0.005, speed=0.3)
    terminated, info = _fall(env)
    assert terminated and info["crashed"] and not info["guard_contacts"].any()
