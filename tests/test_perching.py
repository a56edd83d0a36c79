"""Perching physics: held by the ceiling effect, by friction on a wall, resting on the ground."""

import numpy as np
import pytest

from perch_gym.params import GRAVITY
from perch_gym.physics import proximity
from perch_gym.sim import QuadSim
from tests.helpers import hold_command, set_perched

GUARD_GAP_M = 0.018  # rotor disk to pad surface (quadrotor.xml, PHYSICS.md h_g)


@pytest.fixture(scope="module")
def sim():
    return QuadSim()


def perched_gain(sim):
    p, radius = sim.params.proximity, sim.params.rotor.prop_radius_m
    return proximity.ceiling_gain(GUARD_GAP_M, radius, p.ceiling_a0, p.ceiling_min_h_ratio, p.max_h_ratio)


def command_for_thrust(sim, total_thrust_n, gain):
    return total_thrust_n / (4 * sim.params.rotor.max_thrust_n * gain)


def test_ceiling_holds_at_a_throttle_that_cannot_hover(sim):
    weight = sim.mass_kg * GRAVITY
    command = command_for_thrust(sim, 1.05 * weight, perched_gain(sim))  # 5% margin with the gain
    assert 4 * command * sim.params.rotor.max_thrust_n < 0.85 * weight  # free air: would sink
    set_perched(sim, 0.0, command)
    history = hold_command(sim, command, 5.0)
    drift = np.linalg.norm(history[-1][0] - history[10][0])
    assert all(pads.all() for _, pads in history[10:])
    assert drift < 1e-3
    assert sim.power_w() < 0.9 * sim.hover_power_w
    np.testing.assert_allclose(sim.proximity_gain(), perched_gain(sim), rtol=0.02)


def test_ceiling_drops_below_the_ceiling_effect_limit(sim):
    weight = sim.mass_kg * GRAVITY
    command = command_for_thrust(sim, 0.9 * weight, perched_gain(sim))
    set_perched(sim, 0.0, command)
    history = hold_command(sim, command, 1.0)
    assert not history[-1][1].any()  # fell off the board


def test_wall_holds_when_friction_exceeds_weight(sim):
    mu, weight = sim.params.contact.pad_friction, sim.mass_kg * GRAVITY
    command = command_for_thrust(sim, 1.3 * weight / mu, perched_gain(sim))  # mu N = 1.3 W
    set_perched(sim, 90.0, command)
    history = hold_command(sim, command, 5.0)
    assert sim.board_normal_force() * mu >= weight
    assert all(pads.all() for _, pads in history[10:])
    creep = history[-1][0][1] - history[10][0][1]  # along plane +y = down the wall
    assert abs(creep) < 1e-3  # static friction really static: < 1 mm in 5 s


def test_wall_slides_down_when_friction_well_below_weight(sim):
    mu, weight = sim.params.contact.pad_friction, sim.mass_kg * GRAVITY
    command = command_for_thrust(sim, 0.6 * weight / mu, perched_gain(sim))
    set_perched(sim, 90.0, command)
    history = hold_command(sim, command, 1.0)
    assert history[-1][0][1] - history[0][0][1] > 0.3  # slid > 0.3 m down in 1 s


def test_ground_rests_with_rotors_off(sim):
    set_perched(sim, 180.0, 0.0)
    history = hold_command(sim, 0.0, 5.0)
    assert all(pads.all() for _, pads in history[10:])
    assert np.linalg.norm(history[-1][0] - history[10][0]) < 1e-3
    assert sim.power_w() == pytest.approx(sim.params.power.avionics_power_w)
    assert sim.board_normal_force() == pytest.approx(sim.mass_kg * GRAVITY, rel=0.02)
