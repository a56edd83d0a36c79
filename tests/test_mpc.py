"""The perching MPC (paper eqs. (1)-(7)): model, constraints (7b)-(7j), graceful infeasibility.

Its solve time is a measurement of the machine, not a test: ``perch-gym perf``
reports it (the "Perching MPC solve time per cycle" table; tests/test_cli.py).
"""

import math

import numpy as np
import pytest

from perch_gym.baselines.scripted.mpc import MpcConfig, PerchMpc, discrete_model, input_attitude
from perch_gym.params import GRAVITY

TOL = 2e-3  # OSQP at eps 1e-4 on inputs of ~10 m/s^2: constraints hold to a few 1e-3


def test_discrete_model_is_exact_constant_acceleration_kinematics():
    incline, dt = 37.0, 0.02
    a, b, d = discrete_model(incline, dt)
    x = np.array([-0.3, 0.8, 0.1, -0.2, 0.05, 0.3])  # d_z v_z d_y v_y d_x v_x
    u = np.array([4.0, -1.0, 0.5])  # along plane z, y, x
    alpha = math.radians(incline)
    accel = np.array([u[0] - GRAVITY * math.cos(alpha), u[1] + GRAVITY * math.sin(alpha), u[2]])  # eq. (3)
    expected = np.empty(6)
    for k in range(3):
        p, v = x[2 * k], x[2 * k + 1]
        expected[2 * k] = p + v * dt + 0.5 * accel[k] * dt * dt
        expected[2 * k + 1] = v + accel[k] * dt
    np.testing.assert_allclose(a @ x + b @ u + d, expected, atol=1e-12)


def _rollout(mpc: PerchMpc, state: np.ndarray, inputs: np.ndarray) -> np.ndarray:
    for u in inputs:
        state = mpc.a @ state + mpc.b @ u + mpc.d
    return state


@pytest.mark.parametrize(("incline", "sign"), [(0.0, 1), (45.0, 1), (90.0, -1), (135.0, -1)])
def test_solution_meets_every_constraint_7b_to_7j(incline, sign):
    config = MpcConfig()
    mpc = PerchMpc(incline, sign, config)
    alpha = math.radians(incline)
    # A start as the trajectory leaves one: a little short of the plane, moving up the slope
    # so that gravity's pull brings it back over the horizon. Which normal speeds the boxes
    # can be met from depends on the case (reversed thrust brakes all the way): take the
    # first of a grid that the MPC reports feasible, then check the solution itself.
    up_slope = -0.5 * GRAVITY * math.sin(alpha) * config.horizon * config.dt
    grid = [(gap, speed) for gap in (0.15, 0.2, 0.25) for speed in np.linspace(0.2, 1.4, 25)]
    for gap, speed in grid:
        mpc.start()
        state = np.array([-gap, speed, -0.1, up_slope, 0.05, 0.0])
        result = mpc.solve(state)
        if result.feasible:
            break
    else:
        pytest.fail("no feasible start on the grid")
    assert result.status == "solved"
    inputs = result.inputs
    assert inputs.shape == (config.horizon, 3)
    end = _rollout(mpc, state, inputs)
    np.testing.assert_allclose(end, result.predicted_end, atol=1e-9)
    lo, hi = mpc.terminal_box()
    terminal = end[[0, 1, 2, 4]]
    assert np.all(terminal >= lo - TOL) and np.all(terminal <= hi + TOL), (terminal, lo, hi)  # (7b)-(7e)
    for j, u in enumerate(inputs):
        thrust, roll, pitch = input_attitude(u, sign)
        assert np.sign(thrust) == sign  # the case's fixed thrust direction
        assert config.min_thrust - TOL <= abs(thrust) <= config.max_thrust + TOL  # (7h)
        assert (
            abs(roll) <= config.max_roll_rad + TOL and abs(pitch) <= config.max_pitch_rad + TOL
        )  # (7i)-(7j)
        if j >= config.horizon - config.level_cycles:
            assert abs(u[1]) < TOL and abs(u[2]) < TOL  # (7f)-(7g), over the last inputs


def test_horizon_shrinks_then_holds_its_floor_with_warm_start():
    config = MpcConfig(horizon=20, min_horizon=5)
    mpc = PerchMpc(0.0, 1, config)
    mpc.start()
    state = np.array([-0.2, 0.6, 0.0, 0.0, 0.0, 0.0])
    remaining = []
    for _ in range(25):
        result = mpc.solve(state)
        remaining.append(result.remaining)
        state = mpc.a @ state + mpc.b @ result.u + mpc.d
    assert remaining[:16] == list(range(20, 4, -1))
    assert set(remaining[15:]) == {5}


def test_infeasible_start_degrades_gracefully():
    mpc = PerchMpc(90.0, -1)
    mpc.start()
    # 2 m from the wall and flying away from it at 3 m/s: no input reaches the box in 0.4 s.
    result = mpc.solve(np.array([-2.0, -3.0, 0.0, 1.0, 0.0, 0.0]))
    assert not result.feasible
    assert result.slack.max() > 0.5
    assert np.all(np.isfinite(result.u)) and np.sign(result.thrust) == -1
    # A state with NaN gives a safe input and says why, never an exception.
    bad = mpc.solve(np.array([np.nan, 0.0, 0.0, 0.0, 0.0, 0.0]))
    assert bad.status.startswith("fallback") and not bad.feasible
    assert np.all(np.isfinite(bad.u))


@pytest.mark.parametrize(
    ("field", "value"),
    [("dt", 0.0), ("horizon", 1), ("vz_max", -0.1), ("max_roll_rad", 2.0), ("min_horizon", 0)],
)
def test_bad_settings_name_the_parameter(field, value):
    with pytest.raises(ValueError, match=field):
        MpcConfig(**{field: value})
    with pytest.raises(ValueError, match="thrust_sign"):
        PerchMpc(0.0, 0)
