"""The env's wind: info["wind_m_s"], the Dryden kwargs through the env, determinism, the drag it drives."""

import math

import numpy as np
import pytest

import perch_gym  # noqa: F401
from perch_gym.physics.wind import wind_vector
from tests.helpers import ANY_INCLINE, CEILING

HOVER = np.array([0.4, 0.0, 0.0, 0.0], dtype=np.float32)  # near hover under the ceiling (rates)


def winds(env, steps, seed, action=HOVER):
    """info["wind_m_s"] over ``steps`` steps from a reset with ``seed``, resetting when an episode ends."""
    _, info = env.reset(seed=seed)
    out = [info["wind_m_s"]]
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(action)
        out.append(info["wind_m_s"])
        if terminated or truncated:
            env.reset()
    return np.array(out)


def test_steady_wind_is_reported_every_step_and_follows_set_wind(make_env):
    env = make_env(CEILING, wind_speed=3.0, wind_dir_deg=30.0)
    np.testing.assert_array_equal(winds(env, 20, seed=0), np.tile(wind_vector(3.0, 30.0), (21, 1)))
    env.unwrapped.sim.set_wind(np.array([0.0, -2.0, 0.5]))  # as the gust tests do by hand
    _, _, _, _, info = env.step(HOVER)
    np.testing.assert_array_equal(info["wind_m_s"], [0.0, -2.0, 0.5])


def test_zero_intensity_dryden_is_the_steady_env_to_the_bit(make_env):
    """The turbulence's generator is spawned: the env's own draws and the episode are untouched."""
    steady = make_env(ANY_INCLINE, wind_speed=4.0, randomize=True)
    still = make_env(
        ANY_INCLINE, wind_speed=4.0, randomize=True, turbulence="dryden", turbulence_intensity=0.0
    )
    rng = np.random.default_rng(2)
    for seed in (1, None):
        a, info_a = steady.reset(seed=seed)
        b, info_b = still.reset(seed=seed)
        np.testing.assert_array_equal(a, b)
        for _ in range(60):
            action = np.clip(HOVER + rng.normal(0.0, 0.3, 4), -1, 1).astype(np.float32)
            a, ra, *_, info_a = steady.step(action)
            b, rb, *_, info_b = still.step(action)
            np.testing.assert_array_equal(a, b)
            assert ra == rb
            np.testing.assert_array_equal(info_a["wind_m_s"], info_b["wind_m_s"])


def test_same_seed_same_turbulence_and_the_same_start(make_env):
    kwargs = dict(wind_speed=5.0, turbulence="dryden")
    first = winds(make_env(CEILING, **kwargs), 700, seed=3)  # past one block of values (512)
    again = winds(make_env(CEILING, **kwargs), 700, seed=3)
    other = winds(make_env(CEILING, **kwargs), 700, seed=4)
    np.testing.assert_array_equal(first, again)
    assert np.abs(first - other).max() > 0.5
    turbulent, steady = make_env(CEILING, **kwargs), make_env(CEILING, wind_speed=5.0)
    np.testing.assert_array_equal(turbulent.reset(seed=9)[0], steady.reset(seed=9)[0])


@pytest.mark.parametrize(("physics_dt", "control_dt"), [(0.002, 0.01), (0.001, 0.02)])
def test_realised_sigma_through_the_env(physics_dt, control_dt, make_env):
    speed, intensity, length = 5.0, 0.25, 1.0
    env = make_env(
        CEILING,
        wind_speed=speed,
        wind_dir_deg=90.0,  # along world y
        turbulence="dryden",
        turbulence_intensity=intensity,
        turbulence_length_m=length,
        physics_dt=physics_dt,
        control_dt=control_dt,
    )
    wind = winds(env, round(200.0 / control_dt), seed=0)  # 200 s: 1,000 correlation times L / V
    params = env.unwrapped.episode_wind.series.turbulence
    np.testing.assert_allclose(wind.mean(axis=0), [0.0, speed, 0.0], atol=0.05 * speed)
    sigma = intensity * speed
    np.testing.assert_allclose(wind[:, 1].std(), sigma, rtol=0.10)  # along the wind
    np.testing.assert_allclose(wind[:, 0].std(), params.sigma_m_s[1], rtol=0.10)  # across it
    np.testing.assert_allclose(wind[:, 2].std(), params.sigma_m_s[2], rtol=0.10)  # vertical


def test_the_drag_follows_the_turbulent_wind(make_env):
    """After each step, the body force is the drag of the wind that step held (the previous info's)."""
    env = make_env(
        CEILING, wind_speed=6.0, turbulence="dryden", turbulence_intensity=0.3, turbulence_length_m=2.0
    )
    _, info = env.reset(seed=5)
    sim = env.unwrapped.sim
    half_rho_cda = 0.5 * sim.params.drag.air_density * sim.params.drag.drag_area_m2
    errors, mean_errors = [], []
    for _ in range(150):
        held = info["wind_m_s"]
        *_, terminated, truncated, info = env.step(HOVER)
        if terminated or truncated:
            break
        force = sim.data.xfrc_applied[sim.body_id, :3]
        for wind, out in ((held, errors), (env.unwrapped.episode_wind.mean_m_s, mean_errors)):
            relative = sim.data.qvel[:3] - wind
            drag = -half_rho_cda * np.linalg.norm(relative) * relative
            out.append(np.linalg.norm(force - drag) / np.linalg.norm(force))
    assert len(errors) == 150
    assert max(errors) < 0.03  # the last substep's velocity differs from the final one by a dt's acceleration
    assert np.median(mean_errors) > 0.1  # the steady mean would not explain the force


def test_turbulence_needs_a_mean_wind(make_env):
    with pytest.raises(ValueError, match=r"wind_speed > 0"):
        make_env(CEILING, turbulence="dryden", wind_speed=0.0)
    assert math.isfinite(make_env(CEILING, turbulence="none", turbulence_intensity=0.5).reset(seed=0)[0][0])
