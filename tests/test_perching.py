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


def test_135_slope_with_rotors_off_needs_adhesion():
    """Coulomb mu = 1 sits exactly at the 45-deg friction limit of a 135 deg slope;
    an adhesive shear A = 0.5 m g (PHYSICS.md's fit) holds it still."""
    from perch_gym.params import VehicleParams, apply_overrides

    weight = 1.131 * GRAVITY
    sticky = QuadSim(apply_overrides(VehicleParams(), {"pad_adhesion_n": 0.5 * weight}))
    set_perched(sticky, 135.0, 0.0)
    history = hold_command(sticky, 0.0, 5.0)
    assert all(pads.all() for _, pads in history[10:])
    assert abs(history[-1][0][1] - history[10][0][1]) < 1e-3  # < 1 mm down the slope in 5 s
    # The effective coefficient stands for mu0 N + A/4 per pad.
    normal = sticky.pad_normal_forces()
    mu = sticky.model.geom_friction[sticky.pad_geom_ids, 0]
    np.testing.assert_allclose(mu * normal, 1.0 * normal + 0.5 * weight / 4, rtol=0.05)


def test_wall_adhesion_lowers_the_thrust_needed():
    from perch_gym.params import VehicleParams, apply_overrides

    weight = 1.131 * GRAVITY
    sticky = QuadSim(apply_overrides(VehicleParams(), {"pad_adhesion_n": 0.5 * weight}))
    command = command_for_thrust(sticky, 0.7 * weight, perched_gain(sticky))  # mu N + A = 1.2 W
    set_perched(sticky, 90.0, command)
    history = hold_command(sticky, command, 3.0)
    assert all(pads.all() for _, pads in history[10:])
    assert abs(history[-1][0][1] - history[10][0][1]) < 2e-3
