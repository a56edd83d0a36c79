"""Inner loops and mixer: allocation, one-direction rule, tracking of rates and attitude."""

import math

import numpy as np
import pytest

from perch_gym import control
from perch_gym.params import GRAVITY, RotorParams
from perch_gym.physics.rotor import thrust_fraction
from perch_gym.sim import QuadSim

LEVEL = np.array([1.0, 0.0, 0.0, 0.0])
ROTOR = RotorParams()
MAX_THRUST_N = ROTOR.max_thrust_n  # one rotor at full command, free air
# allocate's rotor limits after the mixer: max thrust, reverse/forward ratio, ESC deadband.
LIMITS = (MAX_THRUST_N, ROTOR.reverse_thrust_ratio, ROTOR.deadband)


@pytest.fixture(scope="module")
def fast_sim():
    return QuadSim(control_dt=0.002)  # one physics step per call: sample every 2 ms


def thrusts_of(commands, curve, limit):
    """Free-air thrust (N) of each motor command through the ESC curve (THR_MDL_FAC ``curve``)."""
    return np.array([math.copysign(thrust_fraction(abs(u), curve), u) for u in commands]) * limit


def start_in_front(sim, incline):
    sim.set_plane(incline)
    sim.reset(sim.plane_centre - sim.plane_rot[:, 2], LEVEL)


def test_mixer_rows_follow_the_rotor_geometry(fast_sim):
    """Roll torque = y * T, pitch torque = -x * T, yaw = spin sign * k_m/k_f * T for each rotor."""
    m = fast_sim.model
    xy = m.site_pos[fast_sim.rotor_site_ids, :2] - m.body_ipos[fast_sim.body_id, :2]
    np.testing.assert_allclose(np.abs(xy), 0.099, atol=1e-9)  # X layout, 0.14 m arms (quadrotor.xml)
    mixer = fast_sim.mixer
    np.testing.assert_array_equal(mixer[0], np.ones(4))
    np.testing.assert_allclose(mixer[1], xy[:, 1], rtol=1e-12)
    np.testing.assert_allclose(mixer[2], -xy[:, 0], rtol=1e-12)
    np.testing.assert_allclose(np.abs(mixer[3]), fast_sim.params.rotor.torque_to_thrust, rtol=1e-12)
    assert mixer[3].sum() == 0.0  # two rotors each way: no yaw from collective thrust


@pytest.mark.parametrize("collective", [0.3, -0.3, 0.5])
def test_allocation_delivers_the_wrench_inside_the_limits(fast_sim, collective):
    limit, curve = fast_sim.params.rotor.max_thrust_n, fast_sim.params.rotor.thrust_curve
    torque = np.array([0.05, -0.03, 0.01])
    out = np.empty(4)
    control.allocate(collective, torque, np.linalg.inv(fast_sim.mixer), *LIMITS, curve, out)
    wrench = fast_sim.mixer @ thrusts_of(out, curve, limit)  # the ESC curve inverted: thrust-linear
    np.testing.assert_allclose(wrench, [collective * 4 * limit, *torque], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("collective", [0.4, -0.4, 0.9, -0.9, 0.1])
def test_allocation_keeps_one_direction_and_range(fast_sim, collective):
    rng = np.random.default_rng(0)
    out = np.empty(4)
    inv = np.linalg.inv(fast_sim.mixer)
    for _ in range(200):
        torque = rng.normal(0.0, 0.5, 3)
        control.allocate(collective, torque, inv, *LIMITS, ROTOR.thrust_curve, out)
        assert np.all(np.abs(out) <= 1.0)
        assert np.all(out * np.sign(collective) >= 0.0)  # never a rotor the other way


def test_allocation_inside_range_is_exact(fast_sim):
    out = np.empty(4)
    torque = np.array([0.02, -0.01, 0.005])
    for curve in (0.0, 0.4, 1.0):  # THR_MDL_FAC's range and a middle value
        control.allocate(0.4, torque, np.linalg.inv(fast_sim.mixer), *LIMITS, curve, out)
        wrench = fast_sim.mixer @ thrusts_of(out, curve, MAX_THRUST_N)
        np.testing.assert_allclose(wrench, [0.4 * 4 * MAX_THRUST_N, *torque], rtol=1e-9, atol=1e-12)


def test_deadband_collective_stops_all_motors(fast_sim):
    out = np.ones(4)
    inv = np.linalg.inv(fast_sim.mixer)
    # Deadband and ESC curve are this test's inputs (0.06 as RotorParams, THR_MDL_FAC 0.4 for
    # round numbers): the commands below are worked out by hand from them.
    deadband, curve = 0.06, 0.4
    limits = (MAX_THRUST_N, ROTOR.reverse_thrust_ratio, deadband)
    control.allocate(0.03, np.array([0.1, 0.1, 0.1]), inv, *limits, 0.0, out)
    assert np.all(out == 0.0)
    # The deadband is on the ESC command: with THR_MDL_FAC 0.4 a 0.03 thrust fraction is a
    # 0.048 command (inside 0.06, stops) and 0.04 a 0.064 command (outside, runs).
    control.allocate(0.03, np.zeros(3), inv, *limits, curve, out)
    assert np.all(out == 0.0)
    control.allocate(0.04, np.zeros(3), inv, *limits, curve, out)
    np.testing.assert_allclose(out, 2 * 0.04 / (0.6 + math.sqrt(0.36 + 1.6 * 0.04)), rtol=1e-12)


@pytest.mark.parametrize("collective", [0.25, 0.4, 0.7])
def test_rates_collective_is_thrust_linear_in_the_sim(collective, sim):
    """Rates action: free-air thrust settles at collective x 4 x max thrust, whatever the ESC curve."""
    sim.set_plane(0.0, offset=np.array([0.0, 0.0, 50.0]))  # no surface within 5R
    sim.reset(np.array([0.0, 0.0, 20.0]), LEVEL)
    for _ in range(30):  # 0.3 s = 10 motor time constants
        sim.step(np.array([collective, 0.0, 0.0, 0.0]), control.ACTION_RATES)
    total = 4 * collective * sim.params.rotor.max_thrust_n
    assert sim.thrust_n().sum() == pytest.approx(total, rel=1e-3)
    np.testing.assert_allclose(sim.proximity_gain(), 1.0)


def test_rate_loop_step_response(fast_sim):
    start_in_front(fast_sim, 0.0)
    target = 0.5 * control.ControllerGains().max_rate_rad_s[0]  # 3 rad/s roll rate
    rates = []
    for _ in range(100):
        fast_sim.step(np.array([0.4, 0.5, 0.0, 0.0]), control.ACTION_RATES)
        rates.append(fast_sim.data.qvel[3])
    rates = np.array(rates)
    rise = (np.argmax(rates > 0.9 * target) + 1) * fast_sim.control_dt
    assert rise < 0.1  # 90% within 100 ms with a 30 ms motor lag
    assert rates.max() < 1.25 * target  # overshoot < 25%
    assert rates[-1] == pytest.approx(target, rel=0.02)


@pytest.mark.parametrize("incline, seconds", [(45.0, 0.3), (90.0, 0.5)])
def test_attitude_mode_turns_top_side_to_the_plane(fast_sim, incline, seconds):
    """Attitude action (0, 0) = perched attitude: body +z along plane +z within 5 deg."""
    start_in_front(fast_sim, incline)
    for _ in range(round(seconds / fast_sim.control_dt)):
        fast_sim.step(np.array([0.4, 0.0, 0.0, 0.0]), control.ACTION_ATTITUDE)
        cos_angle = fast_sim.body_rotation()[:, 2] @ fast_sim.plane_rot[:, 2]
        if cos_angle > math.cos(math.radians(5.0)):
            break
    assert cos_angle > math.cos(math.radians(5.0)), f"not aligned after {seconds} s"


def test_plane_thrust_axis_matches_paper_eq2():
    rot = np.eye(3)
    out = np.empty(3)
    roll, pitch = 0.3, -0.2
    control.plane_thrust_axis(roll, pitch, rot, out)
    expected = [-math.sin(pitch), math.sin(roll) * math.cos(pitch), math.cos(roll) * math.cos(pitch)]
    np.testing.assert_allclose(out, expected, rtol=1e-12)


def test_two_solution_choice_prefers_current_attitude():
    f = np.array([0.0, 3.0, GRAVITY])
    thrust, axis = control.choose_thrust_attitude(f, np.array([0.0, 0.0, 1.0]))
    assert thrust > 0 and axis @ f > 0
    thrust, axis = control.choose_thrust_attitude(f, np.array([0.0, 0.0, -1.0]))
    assert thrust < 0 and axis @ f < 0
    np.testing.assert_allclose(thrust * axis, f, rtol=1e-12)


def test_gains_layout_has_one_source():
    """as_array puts each field at its GAIN_* index, the order the inner loop has always read."""
    g = control.ControllerGains(1.5, (2.0, 3.0, 4.0), (5.0, 6.0, 7.0), 8.0, 9.0)
    packed = g.as_array()
    assert packed.dtype == np.float64 and packed.shape == (control.GAIN_SIZE,)
    np.testing.assert_array_equal(packed, [1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0])
    assert packed[control.GAIN_ATTITUDE] == g.attitude_gain
    assert tuple(packed[control.GAIN_RATE : control.GAIN_RATE_END]) == g.rate_gain
    assert tuple(packed[control.GAIN_MAX_RATE : control.GAIN_MAX_RATE_END]) == g.max_rate_rad_s
    assert packed[control.GAIN_MAX_YAW_RATE] == g.max_rate_rad_s[2]
    assert (packed[control.GAIN_MAX_ROLL], packed[control.GAIN_MAX_PITCH]) == (8.0, 9.0)


def test_inner_loop_reads_the_rate_scale_from_the_layout(fast_sim):
    """Doubling only max_rate_rad_s doubles the commanded rates (rates action) -> more torque."""
    sim = fast_sim
    args = (np.eye(3).reshape(9), np.zeros(3), np.eye(3), None, sim.inertia, sim._mixer_inv)
    r = sim.params.rotor
    limits = (r.max_thrust_n, r.reverse_thrust_ratio, r.deadband, r.thrust_curve)
    action = np.array([0.5, 0.01, 0.0, 0.0])
    spreads = []
    for scale in (1.0, 2.0):
        gains = control.ControllerGains(max_rate_rad_s=(6.0 * scale, 6.0, 3.0)).as_array()
        out = np.empty(4)
        control.inner_loop(0, action, args[0], args[1], args[2], gains, *args[4:], *limits, out)
        thrusts = thrusts_of(out, r.thrust_curve, r.max_thrust_n)  # the spread is linear in thrust
        spreads.append(thrusts.max() - thrusts.min())
    assert spreads[1] == pytest.approx(2.0 * spreads[0], rel=1e-9)


def test_thrust_sign_is_vectorised_with_ties_positive():
    up = np.array([0.0, 0.0, 1.0])
    desired = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, 0.6, -0.8]])
    np.testing.assert_array_equal(control.thrust_sign(desired, up), [1, -1, 1, -1])  # perpendicular: +1
    assert control.thrust_sign(up, -up) == -1 and control.thrust_sign(up, up).shape == ()
    grid = control.thrust_sign(desired[None, :, :], np.stack([up, -up])[:, None, :])
    np.testing.assert_array_equal(grid, [[1, -1, 1, -1], [-1, 1, 1, 1]])
