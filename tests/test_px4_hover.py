"""PX4HoverController: PX4's position loops hold a point against wind, as their equations say."""

import numpy as np
import pytest

import perch_gym  # noqa: F401
from perch_gym.baselines.benchmark import gust
from perch_gym.control.px4_hover import PX4HoverController, PX4PositionGains
from perch_gym.params import AIR_DENSITY, DragParams
from tests.helpers import CEILING

# PX4's defaults (src/modules/mc_pos_control): MPC_XY_P, MPC_XY_VEL_P_ACC, _I_ACC, _D_ACC.
XY_P, VEL_P, VEL_I, VEL_D = 0.95, 1.8, 0.4, 0.2


def fly(make_env, seconds, wind, seed=0):
    """Hold the start point under a steady horizontal ``wind`` (m/s along world x); positions, env."""
    env = make_env(CEILING, max_episode_seconds=seconds + 1.0)
    obs, info = env.reset(seed=seed)
    controller = gust.hover_reference(env, np.array(info["position"]))
    env.unwrapped.sim.set_wind(np.array([wind, 0.0, 0.0]))
    positions, first = [], True
    for _ in range(round(seconds / env.unwrapped.dt)):
        action, _ = controller.predict(obs, None, np.array([first]))
        first = False
        obs, _, terminated, truncated, info = env.step(action)
        assert not (terminated or truncated)
        positions.append(info["position"])
    return np.array(positions), env


def closed_loop_rmse(mass_kg, wind, seconds, dt=5e-4):
    """RMSE about the mean of x'' under PX4's velocity PID (the inner loops taken as instant) and the drag."""
    half_rho_cda = 0.5 * AIR_DENSITY * DragParams().drag_area_m2
    x = v = integral = 0.0
    xs = []
    for _ in range(round(seconds / dt)):
        error = -XY_P * x - v
        integral += error * dt
        drag = half_rho_cda * abs(wind - v) * (wind - v)
        accel = (VEL_P * error + VEL_I * integral + drag / mass_kg) / (1.0 + VEL_D)  # a = cmd - D a + F/m
        v += accel * dt
        x += v * dt
        xs.append(x)
    xs = np.array(xs)
    return float(np.sqrt(np.mean((xs - xs.mean()) ** 2)))


def test_the_defaults_are_px4s():
    g = PX4PositionGains()
    assert (g.xy_p, g.xy_vel_p, g.xy_vel_i, g.xy_vel_d) == (XY_P, VEL_P, VEL_I, VEL_D)
    assert (g.z_p, g.z_vel_p, g.z_vel_i, g.z_vel_d, g.derivative_cutoff_hz) == (1.0, 4.0, 2.0, 0.0, 5.0)


def test_the_integrator_removes_the_steady_wind_offset(make_env):
    positions, _ = fly(make_env, 30.0, 3.0)
    drift = positions - positions[0]
    assert np.abs(drift[:, 0]).max() > 0.02  # the gust pushed it first...
    assert np.linalg.norm(drift[-1]) < 0.005  # ...and the velocity integral took it back


def test_the_steady_gust_rmse_matches_the_closed_loop_equations(make_env):
    positions, env = fly(make_env, 25.0, 5.0)
    rmse = float(np.sqrt(np.mean(np.sum((positions - positions.mean(axis=0)) ** 2, axis=1))))
    # about 53 mm: inside the paper's 60 mm +- 25%, where the stiffer PD hold gives 14 mm
    assert rmse == pytest.approx(closed_loop_rmse(env.unwrapped.sim.mass_kg, 5.0, 25.0), rel=0.05)


def test_episode_start_clears_the_loops_state(make_env):
    env = make_env(CEILING)
    obs, info = env.reset(seed=0)
    controller = gust.hover_reference(env, np.array(info["position"]) + [0.3, 0.0, 0.0])
    first, _ = controller.predict(obs, None, np.array([True]))
    for _ in range(50):
        controller.predict(obs, None, np.array([False]))  # the integral grows
    assert not np.allclose(controller.predict(obs, None, np.array([False]))[0], first)
    np.testing.assert_array_equal(controller.predict(obs, None, np.array([True]))[0], first)


@pytest.mark.parametrize(
    ("field", "value"), [("xy_p", -1.0), ("z_vel_i", float("nan")), ("derivative_cutoff_hz", 0.0)]
)
def test_bad_gains_are_refused_by_name(field, value):
    with pytest.raises(ValueError, match=field):
        PX4PositionGains(**{field: value})


def test_bad_period_and_observation_are_refused():
    with pytest.raises(ValueError, match="dt_s"):
        PX4HoverController(1.1, 7.0, np.zeros(3), 0.0)
    controller = PX4HoverController(1.1, 7.0, np.zeros(3), 0.01)
    with pytest.raises(ValueError, match="observation"):
        controller.predict(np.zeros(5))
