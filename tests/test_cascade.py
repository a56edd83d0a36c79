"""The cascade's outer loops: two-solution choice, collective, attitude action, hover estimate."""

import math

import numpy as np
import pytest

from perch_gym import control
from perch_gym.control.cascade import CascadeController, hover_fraction_from_rotors, plane_roll_pitch
from perch_gym.params import GRAVITY
from perch_gym.sim.frames import up_in_plane_from

UP = up_in_plane_from(0.0, 1.0)  # ceiling: world up is plane +z


def rotation_about_x(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def test_upright_vehicle_flies_the_positive_solution():
    cascade = CascadeController(0.4)
    action = cascade.force_action(GRAVITY * UP, np.eye(3))
    assert action[0] == pytest.approx(0.4)  # hover: the hover fraction, positive
    np.testing.assert_allclose(action[1:], 0.0, atol=1e-9)


def test_inverted_vehicle_flies_the_reversed_solution_without_flipping():
    cascade = CascadeController(0.4)
    inverted = rotation_about_x(math.pi - 0.2)  # body +z 0.2 rad from straight down
    action = cascade.force_action(GRAVITY * UP, inverted)
    assert action[0] < 0.0  # reversed thrust holds it up
    # The attitude target is body +z straight down (0.2 rad away), not a half turn back up.
    assert abs(action[1]) * cascade.gains.max_rate_rad_s[0] == pytest.approx(
        0.2 * cascade.gains.attitude_gain
    )
    assert action[0] == pytest.approx(-0.4 * math.cos(0.2), rel=1e-6)  # the part along the current axis


def test_the_rule_is_the_controls_one_rule():
    rng = np.random.default_rng(3)
    for _ in range(50):
        force = rng.normal(size=3)
        body_z = rng.normal(size=3)
        body_z /= np.linalg.norm(body_z)
        thrust, axis = control.choose_thrust_attitude(force, body_z)
        assert np.sign(thrust) == control.thrust_sign(force / np.linalg.norm(force), body_z)
        np.testing.assert_allclose(thrust * axis, force, atol=1e-12)


def test_reversed_collective_uses_the_reverse_thrust_limit():
    cascade = CascadeController(0.4, reverse_ratio=0.8)
    assert cascade.collective(-GRAVITY) == pytest.approx(-0.4 / 0.8)
    assert cascade.collective(GRAVITY) == pytest.approx(0.4)


def test_attitude_action_inverts_the_plane_thrust_axis():
    cascade = CascadeController(0.4, action_type="attitude")
    for roll, pitch in [(0.3, -0.2), (2.5, 0.4), (-1.0, 1.2)]:
        axis = np.empty(3)
        control.plane_thrust_axis(roll, pitch, np.eye(3), axis)
        assert plane_roll_pitch(axis) == pytest.approx((roll, pitch))
        action = cascade.axis_action(GRAVITY, axis, np.eye(3))
        assert action[1] * cascade.gains.max_roll_rad == pytest.approx(roll, abs=1e-6)
        assert action[2] * cascade.gains.max_pitch_rad == pytest.approx(pitch, abs=1e-6)


def test_the_attitude_action_turns_the_env_loop_at_the_rates_actions_rates():
    # The env's attitude loop turns body +z at attitude_gain x (angle to its target): the attitude
    # action's target must give the tilt rates that the rates action commands, feed-forward included.
    rates_cascade = CascadeController(0.4, action_type="rates")
    attitude_cascade = CascadeController(0.4, action_type="attitude")
    gains = attitude_cascade.gains
    max_tilt_rates = np.asarray(gains.max_rate_rad_s[:2])
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(20):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        rotation = q * np.sign(np.linalg.det(q))  # plane-from-body, a proper rotation
        axis = rotation[:, 2] + rng.normal(scale=0.3, size=3)  # within the rates' range of body +z
        axis /= np.linalg.norm(axis)
        feedforward = rng.uniform(-1.5, 1.5, 3)
        wanted = rates_cascade.axis_action(GRAVITY, axis, rotation, feedforward)[1:3] * max_tilt_rates
        action = attitude_cascade.axis_action(GRAVITY, axis, rotation, feedforward)
        target = np.empty(3)
        roll, pitch = action[1] * gains.max_roll_rad, action[2] * gains.max_pitch_rad
        control.plane_thrust_axis(roll, pitch, np.eye(3), target)
        flown = np.empty(3)
        control.rates_from_attitude(rotation.reshape(9), target, 0.0, gains.attitude_gain, flown)
        if np.all(np.abs(wanted) < max_tilt_rates - 1e-6):  # the rates action is not clipped
            np.testing.assert_allclose(flown[:2], wanted, atol=1e-6)
            checked += 1
    assert checked >= 10


def test_hover_fraction_read_from_the_start_hover_matches_the_vehicle(make_env):
    for vehicle in (None, {"mass_kg": 1.27}):
        env = make_env("perch_gym/PerchCeiling-v0", vehicle=vehicle)
        obs, _ = env.reset(seed=0)
        sim = env.unwrapped.sim
        expected = sim.mass_kg * GRAVITY / (4.0 * sim.params.rotor.max_thrust_n)  # thrust ~ speed^2
        assert hover_fraction_from_rotors(obs) == pytest.approx(expected, rel=1e-4)


def test_bad_arguments_name_the_parameter():
    with pytest.raises(ValueError, match="action_type"):
        CascadeController(0.4, action_type="motors")
    with pytest.raises(ValueError, match="hover_fraction"):
        CascadeController(1.2)
