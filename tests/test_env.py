"""Tests of the Gymnasium envs (perch_gym/envs/perch.py) against their contract in docs/environments.md.

Checklist after dm_control's suite_test and Gymnasium v5's env tests: check_env with a
warning whitelist, determinism, observation hygiene, reward == sum of terms, the nominal
start, no MuJoCo warnings under random control, observations that vary under a hover
controller, input validation, a diverging simulation, rendering and domain randomisation.
"""

from __future__ import annotations

import math
import os
import re
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import perch_gym
from perch_gym.control import ACTION_TYPES
from perch_gym.control.hover import HoverController
from perch_gym.envs.observation import OBS_SIZE, OBS_SLICES
from perch_gym.envs.task import REWARD_TERMS, TaskConfig
from perch_gym.params import RandomizationRanges, nominal_mass_kg
from perch_gym.sim.frames import plane_rotation
from tests.helpers import ANY_INCLINE, CEILING, FIXED_INCLINE_IDS, GROUND

ENV_IDS = list(perch_gym.ENV_IDS)

HAS_DISPLAY = not sys.platform.startswith("linux") or bool(
    os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
)
# (category, message regex) of the only warnings check_env may raise. check_env re-makes
# the env in each of metadata["render_modes"]; with render_mode="human" and no display
# PerchEnv warns once instead of letting GLFW abort the process. With a display that
# warning must not appear, so the whitelist is empty.
TOLERATED_WARNINGS: list[tuple[type[Warning], str]] = (
    [] if HAS_DISPLAY else [(UserWarning, r"render_mode='human' needs a display")]
)

# Keys docs/environments.md promises in info on reset and every step, with their shapes (() = scalar).
INFO_SHAPES: dict[str, tuple[int, ...]] = {
    "time_s": (),
    "incline_deg": (),
    "position": (3,),
    "velocity": (3,),
    "thrust_n": (4,),
    "rotor_speed_rad_s": (4,),
    "proximity_gain": (4,),
    "guard_contacts": (4,),
    "perched": (),
    "crashed": (),
    "power_w": (),
    "energy_j": (),
    "hover_power_w": (),
    "wind_m_s": (3,),
    "is_success": (),
    **{f"reward_{term}": () for term in REWARD_TERMS},
}
BOOL_INFO = ("guard_contacts", "perched", "crashed", "is_success")


# --------------------------------------------------------------------------- helpers
def action_sequence(seed: int, n: int, scale: float = 1.0) -> np.ndarray:
    """Seeded uniform actions in [-scale, scale]^4 (float32)."""
    return (np.random.default_rng(seed).uniform(-1.0, 1.0, (n, 4)) * scale).astype(np.float32)


def rollout(env: gym.Env, seed: int, actions: np.ndarray) -> dict[str, list]:
    """Reset with ``seed``, play ``actions`` (reset without a seed on episode end), record all."""
    obs, info = env.reset(seed=seed)
    record: dict[str, list] = {
        "obs": [obs.copy()],
        "reward": [],
        "terminated": [],
        "truncated": [],
        "power_w": [info["power_w"]],
    }
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        record["obs"].append(obs.copy())
        record["reward"].append(reward)
        record["terminated"].append(terminated)
        record["truncated"].append(truncated)
        record["power_w"].append(info["power_w"])
        if terminated or truncated:
            obs, info = env.reset()
            record["obs"].append(obs.copy())
            record["power_w"].append(info["power_w"])
    return record


def assert_same_rollout(a: dict[str, list], b: dict[str, list]) -> None:
    assert len(a["obs"]) == len(b["obs"])
    np.testing.assert_array_equal(np.array(a["obs"]), np.array(b["obs"]))
    np.testing.assert_array_equal(np.array(a["reward"]), np.array(b["reward"]))
    assert a["terminated"] == b["terminated"]
    assert a["truncated"] == b["truncated"]
    np.testing.assert_array_equal(np.array(a["power_w"]), np.array(b["power_w"]))


def check_warnings(caught: list[warnings.WarningMessage]) -> None:
    unexpected = [
        w
        for w in caught
        if not any(
            issubclass(w.category, cat) and re.search(rx, str(w.message)) for cat, rx in TOLERATED_WARNINGS
        )
    ]
    assert not unexpected, "unexpected warnings:\n" + "\n".join(
        f"{w.category.__name__}: {w.message} ({w.filename}:{w.lineno})" for w in unexpected
    )


def check_info(info: dict, env: gym.Env) -> None:
    missing = sorted(set(INFO_SHAPES) - set(info))
    assert not missing, f"info lacks {missing}"
    for key, shape in INFO_SHAPES.items():
        value = info[key]
        assert np.shape(value) == shape, f"info[{key!r}] has shape {np.shape(value)}, want {shape}"
        if key in BOOL_INFO:
            assert np.asarray(value).dtype == np.bool_, f"info[{key!r}] is not bool: {value!r}"
        else:
            assert np.all(np.isfinite(value)), f"info[{key!r}] not finite: {value!r}"
    terms = sum(info[f"reward_{t}"] for t in REWARD_TERMS)
    assert math.isfinite(terms)


def hover_controller(env: gym.Env, target: np.ndarray) -> HoverController:
    """A HoverController for this env's vehicle that holds plane-frame ``target``."""
    sim = env.unwrapped.sim
    return HoverController(sim.mass_kg, sim.params.rotor.max_thrust_n, np.asarray(target, dtype=np.float64))


def hover_action(controller: HoverController, obs: np.ndarray) -> np.ndarray:
    obs = obs.astype(np.float64)
    sin_incline, cos_incline = obs[OBS_SLICES["incline"]]
    up_in_plane = np.array([0.0, -sin_incline, cos_incline])  # world up in the plane frame
    return controller.action(
        obs[OBS_SLICES["position"]],
        obs[OBS_SLICES["velocity"]],
        obs[OBS_SLICES["rotation"]].reshape(3, 3),
        up_in_plane,
    )


def internal_arrays(env: gym.Env) -> list[np.ndarray]:
    """Every ndarray the env and its sim hold as attributes, plus MjData's state arrays."""
    inner, sim = env.unwrapped, env.unwrapped.sim
    arrays = [v for obj in (inner, sim) for v in vars(obj).values() if isinstance(v, np.ndarray)]
    return arrays + [sim.data.qpos, sim.data.qvel, sim.data.sensordata, sim.data.ctrl]


# --------------------------------------------------------------- 0. registration
def test_registered_ids_and_their_inclines():
    assert set(ENV_IDS) == {*FIXED_INCLINE_IDS, ANY_INCLINE}
    for env_id in ENV_IDS:
        env = gym.make(env_id)  # gym.make itself under test: the registration, with no TimeLimit of its own
        assert not any(isinstance(w, gym.wrappers.TimeLimit) for w in _wrappers(env))  # the env truncates
        lo, hi = FIXED_INCLINE_IDS.get(env_id, 0.0), FIXED_INCLINE_IDS.get(env_id, 180.0)
        inclines = {env.reset(seed=seed)[1]["incline_deg"] for seed in range(8)}
        assert all(lo <= a <= hi for a in inclines)
        assert len(inclines) == (1 if env_id in FIXED_INCLINE_IDS else 8)


def _wrappers(env):
    while isinstance(env, gym.Wrapper):
        yield env
        env = env.env


# ----------------------------------------------------------------- 1. check_env
@pytest.mark.parametrize("action_type", ACTION_TYPES)
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_check_env(env_id, action_type, make_env):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = make_env(env_id, action_type=action_type)
        gym_check_env(env.unwrapped)
        env.close()
        try:
            from stable_baselines3.common.env_checker import check_env as sb3_check_env
        except ImportError:  # SB3 is an optional extra; its own checks live in test_sb3.py
            sb3_check_env = None
        if sb3_check_env is not None:
            env = make_env(env_id, action_type=action_type)
            sb3_check_env(env, warn=True)
            env.close()
    check_warnings(caught)


# --------------------------------------------------------------- 2. determinism
@pytest.mark.parametrize("action_type", ACTION_TYPES)
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_same_rollout(env_id, action_type, make_env):
    actions = action_sequence(seed=7, n=200)
    a = rollout(make_env(env_id, action_type=action_type), seed=3, actions=actions)
    b = rollout(make_env(env_id, action_type=action_type), seed=3, actions=actions)
    assert_same_rollout(a, b)


@pytest.mark.parametrize("action_type", ACTION_TYPES)
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_different_seed_different_rollout(env_id, action_type, make_env):
    actions = action_sequence(seed=7, n=200)
    env = make_env(env_id, action_type=action_type)
    a = rollout(env, seed=3, actions=actions)
    b = rollout(env, seed=4, actions=actions)
    assert not np.array_equal(a["obs"][0], b["obs"][0]), "different seeds gave the same initial obs"
    n = min(len(a["obs"]), len(b["obs"]))
    assert all(not np.array_equal(x, y) for x, y in zip(a["obs"][:n], b["obs"][:n])), (
        "different seeds gave an identical observation somewhere in the rollout"
    )
    assert a["reward"] != b["reward"]


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_reset_seed_repeats_and_unseeded_resets_differ(env_id, make_env):
    env = make_env(env_id)
    first, _ = env.reset(seed=11)
    for action in action_sequence(seed=0, n=20):
        env.step(action)
    again, _ = env.reset(seed=11)
    np.testing.assert_array_equal(first, again)
    one, _ = env.reset()
    two, _ = env.reset()
    assert not np.array_equal(one, two)
    assert not np.array_equal(one, first)


# ------------------------------------------------------------------ 3. vector envs
@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec(mode):
    envs = gym.make_vec(CEILING, num_envs=2, vectorization_mode=mode)
    try:
        obs, info = envs.reset(seed=0)
        assert obs.shape == (2, OBS_SIZE) and obs.dtype == np.float32
        assert not np.array_equal(obs[0], obs[1]), "sub-envs must get different seeds"
        for _ in range(20):
            obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
            assert obs.shape == (2, OBS_SIZE) and np.all(np.isfinite(obs))
            assert reward.shape == (2,) and np.all(np.isfinite(reward))
            assert terminated.shape == truncated.shape == (2,)
    finally:
        envs.close()


# ------------------------------------------------------------------ 4. observations
@pytest.mark.parametrize("action_type", ACTION_TYPES)
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_observation_and_info_contract(env_id, action_type, make_env):
    env = make_env(env_id, action_type=action_type)
    space = env.observation_space
    assert space.shape == (OBS_SIZE,) and space.dtype == np.float32
    obs, info = env.reset(seed=5)
    check_info(info, env)
    previous = obs
    steps = 0
    for action in action_sequence(seed=1, n=200):
        obs, reward, terminated, truncated, info = env.step(action)
        steps += 1
        assert obs.shape == (OBS_SIZE,) and obs.dtype == np.float32
        assert np.all(np.isfinite(obs)) and space.contains(obs)
        assert not np.shares_memory(obs, previous)
        check_info(info, env)
        terms = sum(info[f"reward_{t}"] for t in REWARD_TERMS)
        assert reward == pytest.approx(terms, abs=1e-9)
        assert isinstance(terminated, bool) and isinstance(truncated, bool)
        np.testing.assert_array_equal(obs[OBS_SLICES["previous_action"]], action)
        previous = obs
        if terminated or truncated:
            obs, info = env.reset()
            check_info(info, env)
            previous = obs
    assert steps == 200


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_observation_not_shared(env_id, make_env):
    """Scribbling on returned obs and info arrays changes nothing the env does next."""
    actions = action_sequence(seed=2, n=60, scale=0.5)
    clean = rollout(make_env(env_id), seed=9, actions=actions)
    env = make_env(env_id)
    obs, info = env.reset(seed=9)
    seen = [obs.copy()]
    assert not any(np.shares_memory(obs, a) for a in internal_arrays(env)), "reset obs is a view of env state"
    obs[:] = 1.0
    for key in ("position", "velocity", "thrust_n", "rotor_speed_rad_s", "proximity_gain", "guard_contacts"):
        info[key][...] = 0
    for action in actions:
        previous = obs
        obs, _, terminated, truncated, info = env.step(action)
        assert not np.shares_memory(obs, previous)
        assert not any(np.shares_memory(obs, a) for a in internal_arrays(env)), (
            "step obs is a view of env state"
        )
        seen.append(obs.copy())
        obs[:] = -1.0
        for key in ("position", "velocity", "thrust_n", "rotor_speed_rad_s", "proximity_gain"):
            info[key][...] = 1e3
        if terminated or truncated:
            obs, info = env.reset()
            seen.append(obs.copy())
            obs[:] = 1.0
    np.testing.assert_array_equal(np.array(seen), np.array(clean["obs"]))


# ------------------------------------------------------------------- 5. the start
@pytest.mark.parametrize("start_distance", [0.5, 1.0, 1.7])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_zero_noise_nominal_start(env_id, start_distance, make_env):
    env = make_env(env_id, reset_noise_scale=0.0, start_distance=start_distance)
    obs, info = env.reset(seed=0)
    incline = float(info["incline_deg"])
    if env_id in FIXED_INCLINE_IDS:
        assert incline == FIXED_INCLINE_IDS[env_id]
    np.testing.assert_allclose(obs[OBS_SLICES["position"]], [0.0, 0.0, -start_distance], atol=1e-6)
    np.testing.assert_allclose(info["position"], [0.0, 0.0, -start_distance], atol=1e-9)
    np.testing.assert_array_equal(obs[OBS_SLICES["velocity"]], 0.0)
    np.testing.assert_array_equal(info["velocity"], 0.0)
    np.testing.assert_array_equal(obs[OBS_SLICES["body_rates"]], 0.0)
    # Level, nose along world x: plane-from-body rotation = plane_rot^T.
    rotation = obs[OBS_SLICES["rotation"]].reshape(3, 3)
    np.testing.assert_allclose(rotation, plane_rotation(incline, 0.0).T, atol=1e-6)
    if incline == 0.0:
        np.testing.assert_allclose(rotation, np.eye(3), atol=1e-6)
    np.testing.assert_allclose(env.unwrapped.sim.body_rotation(), np.eye(3), atol=1e-9)
    rotor = obs[OBS_SLICES["rotor_speed"]]
    assert np.all(rotor > 0.2) and np.ptp(rotor) == 0.0, "rotors should all start at hover speed"
    np.testing.assert_array_equal(obs[OBS_SLICES["guard_contacts"]], 0.0)
    np.testing.assert_allclose(
        obs[OBS_SLICES["incline"]],
        [math.sin(math.radians(incline)), math.cos(math.radians(incline))],
        atol=1e-6,
    )
    np.testing.assert_array_equal(obs[OBS_SLICES["previous_action"]], 0.0)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_default_noise_start_within_amplitudes(env_id, make_env):
    cfg = TaskConfig()
    env = make_env(env_id)
    sim = env.unwrapped.sim
    for seed in range(5):
        obs, info = env.reset(seed=seed)
        nominal_world = sim.plane_centre - cfg.start_distance * sim.plane_rot[:, 2]
        dp = sim.data.qpos[:3] - nominal_world  # noise is drawn per world axis
        assert np.linalg.norm(dp) > 1e-6, "default reset noise left the start at nominal"
        assert np.all(np.abs(dp) <= cfg.start_position_noise_m + 1e-12)
        plane_dp = info["position"] - np.array([0.0, 0.0, -cfg.start_distance])
        assert np.linalg.norm(plane_dp) <= math.sqrt(3) * cfg.start_position_noise_m + 1e-9
        velocity = sim.data.qvel[:3]
        assert np.linalg.norm(velocity) > 0.0
        assert np.all(np.abs(velocity) <= cfg.start_velocity_noise_m_s + 1e-12)
        rates = sim.data.qvel[3:6]
        assert np.all(np.abs(rates) <= cfg.start_rate_noise_rad_s + 1e-12)
        # Tilt: roll and pitch noise each within +-amplitude, so the angle <= sqrt(2) amplitude.
        body_z_world = sim.body_rotation()[:, 2]
        tilt = math.acos(min(1.0, float(body_z_world[2])))
        assert 0.0 < tilt <= math.sqrt(2) * cfg.start_tilt_noise_rad + 1e-9


# -------------------------------------------------------------- 6. MuJoCo warnings
@pytest.mark.parametrize("action_type", ACTION_TYPES)
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_random_control_raises_no_mujoco_warning(env_id, action_type, make_env):
    env = make_env(env_id, action_type=action_type)
    data = env.unwrapped.sim.data
    env.reset(seed=0)
    counts = np.zeros_like(data.warning.number)
    for action in action_sequence(seed=3, n=100):  # 1 s at 100 Hz
        _, _, terminated, truncated, info = env.step(action)
        assert not info["physics_error"]
        if terminated or truncated:
            counts += data.warning.number  # reset clears them: read first
            env.reset()
    counts += data.warning.number
    assert not counts.any(), f"MuJoCo warnings raised: {dict(enumerate(counts.tolist()))}"


# -------------------------------------------------------- 7. varying obs, hovering
# Observation elements that may legitimately stay constant while hovering 1 m off the board.
CONSTANT_WHILE_HOVERING = {
    # No guard pad touches the board (or anything) in free-air hover.
    # (test_ceiling_perch_under_hover_controller shows these elements do change on contact.)
    **dict.fromkeys(range(OBS_SIZE)[OBS_SLICES["guard_contacts"]], "guard_contacts"),
    # The incline is fixed for an episode (sampled once at reset for Perch-v0).
    **dict.fromkeys(range(OBS_SIZE)[OBS_SLICES["incline"]], "incline"),
}


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_no_observation_element_constant_under_hover(env_id, make_env):
    env = make_env(env_id, action_type="rates")  # HoverController speaks the rates action
    obs, _ = env.reset(seed=1)
    controller = hover_controller(env, obs[OBS_SLICES["position"]])
    history = [obs]
    for _ in range(200):
        obs, _, terminated, truncated, _ = env.step(hover_action(controller, obs))
        assert not (terminated or truncated)
        history.append(obs)
    spread = np.ptp(np.array(history), axis=0)
    names = {i: name for name, s in OBS_SLICES.items() for i in range(s.start, s.stop)}
    constant = [
        f"{i} ({names[i]})" for i in range(OBS_SIZE) if spread[i] == 0.0 and i not in CONSTANT_WHILE_HOVERING
    ]
    assert not constant, f"observation elements constant over 200 steps: {constant}"
    for i in CONSTANT_WHILE_HOVERING:  # the exceptions really are constant here
        assert spread[i] == 0.0, f"obs[{i}] ({names[i]}) unexpectedly varies"


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_hover_controller_holds_start(env_id, make_env):
    env = make_env(env_id, action_type="rates")
    obs, info = env.reset(seed=2)
    start = info["position"].copy()
    controller = hover_controller(env, obs[OBS_SLICES["position"]])
    worst = 0.0
    for _ in range(300):  # 3 s
        obs, _, terminated, truncated, info = env.step(hover_action(controller, obs))
        assert not (terminated or truncated), info
        assert not info["crashed"]
        worst = max(worst, float(np.linalg.norm(info["position"] - start)))
    assert worst < 0.05, f"drifted {worst:.3f} m from the start"
    assert np.linalg.norm(info["velocity"]) < 0.05


def test_ceiling_perch_under_hover_controller(make_env):
    """Pushing up into the ceiling board: pads touch, perched, contact terms pay, success at the end."""
    env = make_env(CEILING, start_distance=0.4, max_episode_seconds=3.0, hold_seconds=1.0)
    obs, _ = env.reset(seed=0)
    controller = hover_controller(env, [0.0, 0.0, 0.0])  # the board plane: pads stop the vehicle short
    touched = perched = False
    for step in range(1, 301):
        obs, reward, terminated, truncated, info = env.step(hover_action(controller, obs))
        assert not terminated, info
        assert reward == pytest.approx(sum(info[f"reward_{t}"] for t in REWARD_TERMS), abs=1e-9)
        pads = info["guard_contacts"]
        np.testing.assert_array_equal(obs[OBS_SLICES["guard_contacts"]], pads.astype(np.float32))
        if pads.all():
            touched = True
            assert info["reward_contact"] > 0.0
            assert np.all(info["proximity_gain"] > 1.0), "ceiling effect should raise thrust near the board"
        if info["perched"]:
            perched = True
            assert info["reward_perched"] > 0.0
        assert truncated == (step == 300)
    assert touched and perched
    assert info["is_success"] is True
    assert info["position"][2] == pytest.approx(-0.0409, abs=0.005)  # pads 40.9 mm above the centre of mass


# ------------------------------------------------------------------- 8. bad input
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_non_finite_action_raises(env_id, bad, make_env):
    env = make_env(env_id)
    env.reset(seed=0)
    for index in (0, 3):
        action = np.zeros(4, dtype=np.float32)
        action[index] = bad
        with pytest.raises(ValueError, match="finite"):
            env.step(action)


@pytest.mark.parametrize(
    "shape",
    [
        (3,),
        (5,),
        (),
        (8,),
        (2, 2),
        (4, 1),
    ],
)
def test_wrong_action_shape_raises(shape, make_env):
    env = make_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(shape, dtype=np.float32))


@pytest.mark.parametrize("action_type", ACTION_TYPES)
def test_out_of_range_actions_are_clipped(action_type, make_env):
    actions = action_sequence(seed=4, n=100, scale=5.0)
    assert np.abs(actions).max() > 1.0
    wild = rollout(make_env(action_type=action_type), seed=6, actions=actions)
    tame = rollout(make_env(action_type=action_type), seed=6, actions=np.clip(actions, -1.0, 1.0))
    assert_same_rollout(wild, tame)
    env = make_env(action_type=action_type)
    env.reset(seed=0)
    obs, *_ = env.step(np.full(4, 5.0, dtype=np.float32))
    np.testing.assert_array_equal(obs[OBS_SLICES["previous_action"]], 1.0)


_BOGUS_RENDER = pytest.mark.filterwarnings("ignore:.*not in the possible render_modes")  # Gymnasium's own


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"incline_deg": 200}, "incline_deg"),
        ({"incline_deg": -1.0}, "incline_deg"),
        ({"incline_deg": (100, 50)}, "incline_deg"),
        ({"action_type": "foo"}, "action_type"),
        ({"start_distance": -1}, "start_distance"),
        ({"vehicle": {"mass_kg": -1}}, "mass_kg"),
        ({"vehicle": {"nonsense": 1}}, "nonsense"),
        ({"wind_speed": float("nan")}, "wind_speed"),
        ({"turbulence": "gusty"}, "turbulence"),
        ({"turbulence_intensity": 1.5}, "turbulence_intensity"),
        ({"turbulence_intensity": float("nan")}, "turbulence_intensity"),
        ({"turbulence_length_m": 0.0}, "turbulence_length_m"),
        ({"turbulence": "dryden"}, "wind_speed"),  # no mean wind to carry it
        ({"plane_offset": (0, 0)}, "plane_offset"),
        ({"foo": 1}, "foo"),
        pytest.param({"render_mode": "bogus"}, "render_mode", marks=_BOGUS_RENDER),
        ({"control_dt": 0.011}, "control_dt"),
    ],
    ids=lambda v: repr(v) if isinstance(v, dict) else None,
)
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_bad_kwargs_raise(env_id, kwargs, name, make_env):
    with pytest.raises(ValueError, match=re.escape(name)):
        make_env(env_id, **kwargs)


# --------------------------------------------------------------- 9. divergence
@pytest.mark.parametrize("corrupt", ["qvel_huge", "qpos_nan"])
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_diverging_simulation_terminates(env_id, corrupt, make_env):
    env = make_env(env_id)
    env.reset(seed=0)
    data = env.unwrapped.sim.data
    if corrupt == "qvel_huge":
        data.qvel[:] = 1e9
    else:
        data.qpos[:] = np.nan
    obs, reward, terminated, truncated, info = env.step(np.zeros(4, dtype=np.float32))
    assert terminated is True and truncated is False
    assert info["physics_error"] is True
    assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
    assert math.isfinite(reward)
    assert reward == pytest.approx(sum(info[f"reward_{t}"] for t in REWARD_TERMS), abs=1e-9)
    assert info["reward_crash"] < 0.0
    check_info(info, env)
    obs, info = env.reset(seed=0)  # the env recovers
    assert not info["physics_error"]
    obs, *_, info = env.step(np.zeros(4, dtype=np.float32))
    assert not info["physics_error"] and np.all(np.isfinite(obs))


# ------------------------------------------------------------------- 10. render
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_render_rgb_and_depth(env_id, make_env):
    env = make_env(env_id, render_mode="rgb_array", width=64, height=48)
    env.reset(seed=0)
    image = env.render()
    env.close()
    assert image.shape == (48, 64, 3) and image.dtype == np.uint8
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 1, "image is one colour"
    env = make_env(env_id, render_mode="depth_array", width=64, height=48)
    env.reset(seed=0)
    depth = env.render()
    env.close()
    assert depth.shape == (48, 64) and np.issubdtype(depth.dtype, np.floating)
    assert np.all(np.isfinite(depth)) and np.ptp(depth) > 0.0


# -------------------------------------------------------------- 11. randomize
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_randomize(env_id, make_env):
    ranges = RandomizationRanges()
    env = make_env(env_id, randomize=True)
    sim = env.unwrapped.sim
    draws = []
    for seed in range(6):
        env.reset(seed=seed)
        yaw = math.degrees(math.atan2(sim.plane_rot[1, 0], sim.plane_rot[0, 0]))  # Rz(yaw) Rx(-incline)
        np.testing.assert_allclose(sim.plane_rot, plane_rotation(sim.incline_deg, yaw), atol=1e-12)
        offset = sim.plane_centre - sim.nominal_plane_centre(sim.incline_deg)
        assert np.all(np.abs(offset) <= ranges.plane_offset_m + 1e-12)
        lo, hi = ranges.mass_scale
        assert lo * nominal_mass_kg() - 1e-9 <= sim.mass_kg <= hi * nominal_mass_kg() + 1e-9
        draws.append((sim.mass_kg, yaw, offset))
    for (m1, y1, o1), (m2, y2, o2) in zip(draws, draws[1:]):
        assert m1 != m2 and y1 != y2 and not np.allclose(o1, o2)
    # The same seed draws the same vehicle and board again.
    env.reset(seed=0)
    assert sim.mass_kg == draws[0][0]
    np.testing.assert_array_equal(sim.plane_centre - sim.nominal_plane_centre(sim.incline_deg), draws[0][2])


def test_a_randomised_ground_board_never_lies_within_a_centimetre_of_the_floor(make_env):
    # The nominal ground board is 1 cm up; a shift down of less than that used to pass the
    # "board above the floor" check, and guards on it touched the floor too (a crash).
    env = make_env(GROUND, randomize=True)
    sim = env.unwrapped.sim
    heights = []
    for seed in range(300):
        env.reset(seed=seed)
        heights.append(sim.plane_centre[2])
    assert min(heights) >= 0.01 - 1e-9
    assert max(heights) > 0.2  # the shifts still spread (up to +0.3 m)
    with pytest.raises(ValueError, match=r"board's edge 0\.005 m \(must be >= 0\.01 m\)"):
        make_env(GROUND, plane_offset=(0.0, 0.0, -0.005))


def test_a_yaw_that_randomize_redraws_is_not_dropped_silently(make_env):
    with pytest.warns(UserWarning, match=r"plane_yaw_deg=37\.0 is not used with randomize=True"):
        env = make_env(CEILING, randomize=True, plane_yaw_deg=37.0)
    env.reset(seed=0)
    sim = env.unwrapped.sim
    yaw = math.degrees(math.atan2(sim.plane_rot[1, 0], sim.plane_rot[0, 0]))
    assert yaw != pytest.approx(37.0, abs=1e-6)  # drawn, as the warning says
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        make_env(CEILING, plane_yaw_deg=37.0)  # without randomize the yaw is used: no warning
        make_env(CEILING, randomize=True)


def test_no_randomize_keeps_nominal_vehicle_and_board(make_env):
    env = make_env(CEILING)
    sim = env.unwrapped.sim
    for seed in range(3):
        env.reset(seed=seed)
        assert sim.mass_kg == pytest.approx(nominal_mass_kg(), rel=1e-12)
        np.testing.assert_allclose(sim.plane_rot, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(sim.plane_centre, sim.nominal_plane_centre(0.0), atol=1e-12)


# ------------------------------------------------------------- docstring table
def test_docstring_arguments_table_matches_the_signature():
    import inspect

    from perch_gym.envs.perch import PerchEnv

    rows = re.findall(r"^\s*\| `(\w+)` \| [^|]* \| `([^`]*)` \|", PerchEnv.__doc__, flags=re.M)
    documented = dict(rows)
    signature = inspect.signature(PerchEnv.__init__).parameters
    named = [n for n, p in signature.items() if n != "self" and p.kind is not p.VAR_KEYWORD]
    assert list(documented) == named
    for name, text in documented.items():
        default = signature[name].default
        assert eval(text) == default, name
    for name in ("start_distance", "reset_noise_scale", "start_attitude", "max_episode_seconds"):
        assert signature[name].default == getattr(TaskConfig, name)
