"""Perching physics: held by the ceiling effect, by friction on a wall, resting on the ground."""

import numpy as np
import pytest

from perch_gym.params import GRAVITY, VehicleParams, apply_overrides, nominal_mass_kg
from perch_gym.physics import proximity
from perch_gym.physics.rotor import command_for_fraction, thrust_fraction
from perch_gym.sim import QuadSim
from tests.helpers import hold_command, set_perched


def perched_gain(sim):
    """Ceiling gain at the guard gap h_g read from the compiled model (pads flush on the board)."""
    p, radius = sim.params.proximity, sim.params.rotor.prop_radius_m
    return proximity.ceiling_gain(
        sim.guard_gap_m, radius, p.ceiling_a0, p.ceiling_min_h_ratio, p.max_h_ratio, p.taper_start_h_ratio
    )


def command_for_thrust(sim, total_thrust_n, gain):
    """Command whose four rotors push ``total_thrust_n`` at proximity gain ``gain`` (ESC curve inverted)."""
    fraction = total_thrust_n / (4 * sim.params.rotor.max_thrust_n * gain)
    return command_for_fraction(fraction, sim.params.rotor.thrust_curve)


def free_air_thrust(sim, command):
    return 4 * sim.params.rotor.max_thrust_n * thrust_fraction(command, sim.params.rotor.thrust_curve)


def friction_capacity(sim, normal_n):
    """Tangential limit of the pads: mu0 N + A (Coulomb plus adhesive shear, ContactParams)."""
    c = sim.params.contact
    return c.pad_friction * normal_n + c.pad_adhesion_n


def test_ceiling_holds_at_a_throttle_that_cannot_hover(sim):
    weight = sim.mass_kg * GRAVITY
    command = command_for_thrust(sim, 1.05 * weight, perched_gain(sim))  # 5% margin with the gain
    assert free_air_thrust(sim, command) < 0.85 * weight  # free air: would sink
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


def wall_command(sim, capacity_over_weight):
    """Command whose normal force N gives mu0 N + A = ``capacity_over_weight`` x weight on a wall."""
    c, weight = sim.params.contact, sim.mass_kg * GRAVITY
    normal = (capacity_over_weight * weight - c.pad_adhesion_n) / c.pad_friction
    assert normal > 0.0
    return command_for_thrust(sim, normal, perched_gain(sim))


def test_wall_holds_when_friction_exceeds_weight(sim):
    weight = sim.mass_kg * GRAVITY
    command = wall_command(sim, 1.3)
    set_perched(sim, 90.0, command)
    history = hold_command(sim, command, 5.0)
    assert friction_capacity(sim, sim.board_normal_force()) >= weight
    assert all(pads.all() for _, pads in history[10:])
    creep = history[-1][0][1] - history[10][0][1]  # along plane +y = down the wall
    assert abs(creep) < 1e-3  # static friction really static: < 1 mm in 5 s


def test_wall_slides_down_when_friction_well_below_weight(sim):
    command = wall_command(sim, 0.6)
    set_perched(sim, 90.0, command)
    history = hold_command(sim, command, 1.0)
    assert history[-1][0][1] - history[0][0][1] > 0.3  # slid > 0.3 m down in 1 s (0.4 g net)


def test_ground_rests_with_rotors_off(sim):
    set_perched(sim, 180.0, 0.0)
    history = hold_command(sim, 0.0, 5.0)
    assert all(pads.all() for _, pads in history[10:])
    assert np.linalg.norm(history[-1][0] - history[10][0]) < 1e-3
    assert sim.power_w() == pytest.approx(sim.params.power.avionics_power_w)
    assert sim.board_normal_force() == pytest.approx(sim.mass_kg * GRAVITY, rel=0.02)


def test_135_slope_with_rotors_off_needs_adhesion(sim):
    """Plain Coulomb friction at the fitted mu0 (< 1) cannot hold a 135 deg slope with the rotors
    off (tan 45 deg = 1 needed); the adhesive shear does, and mu_eff stands for mu0 N + A/4 per pad."""
    weight = nominal_mass_kg() * GRAVITY
    c = VehicleParams().contact
    assert c.pad_friction < 1.0 < c.pad_friction + c.pad_adhesion_n / (weight * np.cos(np.pi / 4))
    coulomb = QuadSim(apply_overrides(VehicleParams(), {"pad_adhesion_n": 0.0}))
    set_perched(coulomb, 135.0, 0.0)
    slid = hold_command(coulomb, 0.0, 1.0)
    assert slid[-1][0][1] - slid[0][0][1] > 0.05  # slides down the slope
    sticky = sim  # the module's nominal vehicle, posed by set_perched
    set_perched(sticky, 135.0, 0.0)
    history = hold_command(sticky, 0.0, 5.0)
    assert all(pads.all() for _, pads in history[10:])
    assert abs(history[-1][0][1] - history[10][0][1]) < 1e-3  # < 1 mm down the slope in 5 s
    normal = sticky.pad_normal_forces()
    mu = sticky.model.geom_friction[sticky.pad_geom_ids, 0]
    np.testing.assert_allclose(mu * normal, c.pad_friction * normal + c.pad_adhesion_n / 4, rtol=0.05)


def test_wall_adhesion_lowers_the_thrust_needed():
    weight = nominal_mass_kg() * GRAVITY
    sticky = QuadSim(apply_overrides(VehicleParams(), {"pad_friction": 1.0, "pad_adhesion_n": 0.5 * weight}))
    command = command_for_thrust(sticky, 0.7 * weight, perched_gain(sticky))  # mu N + A = 1.2 W
    set_perched(sticky, 90.0, command)
    history = hold_command(sticky, command, 3.0)
    assert all(pads.all() for _, pads in history[10:])
    assert abs(history[-1][0][1] - history[10][0][1]) < 2e-3
