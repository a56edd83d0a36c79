"""QuadSim physics against formulas: hover, free fall, proximity by ray casts, reversal, power."""

import math

import numpy as np
import pytest

from perch_gym.control import ACTION_MOTORS
from perch_gym.params import GRAVITY, VehicleParams, apply_overrides, nominal_mass_kg
from perch_gym.physics import power, proximity
from perch_gym.physics.rotor import command_for_fraction
from perch_gym.sim import QuadSim, compute_n_substeps
from tests.helpers import place_facing_plane, speed_for_command

LEVEL = np.array([1.0, 0.0, 0.0, 0.0])


def vertical_acceleration(sim, command, seconds=0.5):
    sim.set_plane(0.0)
    sim.reset(np.array([0.0, 0.0, 1.0]), LEVEL, rotor_speed=speed_for_command(sim, command))
    v0, t0 = sim.data.qvel[2], sim.time_s
    for _ in range(round(seconds / sim.control_dt)):
        sim.step(np.full(4, command), ACTION_MOTORS)
    return (sim.data.qvel[2] - v0) / (sim.time_s - t0)


def hover_command(sim):
    """Motor command of free-air hover: thrust fraction m g / (4 T_max) through the inverse ESC curve."""
    r = sim.params.rotor
    return command_for_fraction(sim.mass_kg * GRAVITY / (4 * r.max_thrust_n), r.thrust_curve)


def test_free_air_hover_thrust_mg_holds(sim):
    hover = hover_command(sim)
    assert abs(vertical_acceleration(sim, hover)) < 0.01 * GRAVITY  # issue: < 1% g
    assert sim.thrust_n().sum() == pytest.approx(sim.mass_kg * GRAVITY, rel=1e-3)


def test_rotors_off_free_fall():
    # Drag off so the fall is the pure gravity check (drag is tested separately).
    sim = QuadSim(apply_overrides(VehicleParams(), {"drag_area_m2": 0.0}))
    sim.set_plane(0.0)
    sim.reset(np.array([0.0, 0.0, 1.5]), LEVEL, rotor_speed=0.0)
    for _ in range(30):
        sim.step(np.zeros(4), ACTION_MOTORS)
    assert sim.data.qvel[2] / sim.time_s == pytest.approx(-GRAVITY, rel=1e-3)
    assert np.all(sim.thrust_n() == 0.0)


def test_drag_slows_a_falling_vehicle(sim):
    plain, draggy = QuadSim(apply_overrides(VehicleParams(), {"drag_area_m2": 0.0})), sim
    for vehicle in (plain, draggy):
        vehicle.set_plane(0.0)
        vehicle.reset(np.array([0.0, 0.0, 1.5]), LEVEL, velocity=np.array([0.0, 0.0, -3.0]), rotor_speed=0.0)
        vehicle.step(np.zeros(4), ACTION_MOTORS)
    d = draggy.params.drag
    expected = 0.5 * d.air_density * d.drag_area_m2 * 9.0 / draggy.mass_kg  # m/s^2 at 3 m/s
    dv = (draggy.data.qvel[2] - plain.data.qvel[2]) / draggy.time_s
    assert dv == pytest.approx(expected, rel=0.05)


def _gain_at(incline, h_over_r, ceiling_effect=True, ground_effect=True, reversed_spin=False):
    # One physics step per call so the gain is the one at the placed distance.
    sim = QuadSim(
        physics_dt=0.002, control_dt=0.002, ceiling_effect=ceiling_effect, ground_effect=ground_effect
    )
    radius = sim.params.rotor.prop_radius_m
    speed = -2000.0 if reversed_spin else 2000.0
    place_facing_plane(sim, incline, h_over_r * radius, rotor_speed=speed)
    up, _ = sim.rotor_ranges()
    np.testing.assert_allclose(up, h_over_r * radius, rtol=1e-6, atol=1e-9)  # the ray cast saw the board
    sim.step(np.full(4, -0.5 if reversed_spin else 0.5), ACTION_MOTORS)
    return sim.proximity_gain(), radius


@pytest.mark.parametrize("incline", [0.0, 45.0, 90.0])
@pytest.mark.parametrize("h_over_r", [0.25, 0.5, 1.0, 2.0])
def test_ceiling_gain_from_ray_casts_any_incline(incline, h_over_r):
    gain, _ = _gain_at(incline, h_over_r)
    a0 = VehicleParams().proximity.ceiling_a0  # the default vehicle's (1.6, calibration prior)
    expected = 0.5 + 0.5 * math.sqrt(1.0 + a0 * (1.0 / h_over_r) ** 2 / 8.0)
    np.testing.assert_allclose(gain, expected, rtol=1e-3)  # 1e-3: 2 ms of motion before the cast


@pytest.mark.parametrize("incline", [0.0, 45.0, 90.0])
def test_ceiling_gain_switched_off(incline):
    gain, _ = _gain_at(incline, 1.0, ceiling_effect=False)
    np.testing.assert_allclose(gain, 1.0)


def test_reversed_spin_sees_the_board_as_ground():
    # Body +z toward the board but thrust reversed: the board is on the outflow side.
    gain, _ = _gain_at(45.0, 1.0, reversed_spin=True)
    np.testing.assert_allclose(gain, 1.0 / (1.0 - (1.0 / 4.0) ** 2), rtol=1e-3)
    gain_off, _ = _gain_at(45.0, 1.0, ground_effect=False, reversed_spin=True)
    np.testing.assert_allclose(gain_off, 1.0)


def test_ground_effect_over_the_floor():
    sim = QuadSim(physics_dt=0.002, control_dt=0.002)
    radius = sim.params.rotor.prop_radius_m
    sim.set_plane(0.0)
    floor_top = -0.001  # scene.xml
    height = floor_top + 2.0 * radius - sim.rotor_height_m  # rotor disks (above the CoM) 2 R above the floor
    sim.reset(np.array([0.0, 0.0, height]), LEVEL, rotor_speed=2000.0)
    _, down = sim.rotor_ranges()
    np.testing.assert_allclose(down, 2.0 * radius, rtol=1e-9)
    sim.step(np.full(4, 0.4), ACTION_MOTORS)
    expected = np.array([proximity.ground_gain(h, radius, 0.5, 5.0, 3.0) for h in down])
    np.testing.assert_allclose(sim.proximity_gain(), expected, rtol=1e-3)
    assert np.all(sim.proximity_gain() > 1.015)  # 1/(1 - 1/64) = 1.0159


def test_reversal_through_the_sim():
    """+1 -> -1 in the full sim: no reversed thrust in the dead time, >= 90% by dead time + 3 tau."""
    sim = QuadSim(physics_dt=0.002, control_dt=0.002)
    rotor = sim.params.rotor
    sim.set_plane(0.0)
    sim.reset(np.array([0.0, 0.0, 1.0]), LEVEL, rotor_speed=rotor.max_speed_rad_s)
    steps_dead = round(rotor.reversal_dead_time_s / sim.physics_dt)
    steps_total = round((rotor.reversal_dead_time_s + 3 * rotor.motor_time_constant_s) / sim.physics_dt)
    thrust = []
    for _ in range(steps_total):
        sim.step(-np.ones(4), ACTION_MOTORS)
        thrust.append(sim.thrust_n())
    thrust = np.array(thrust)
    assert thrust[:steps_dead].min() >= 0.0
    assert np.all(thrust[-1] <= -0.9 * rotor.reverse_thrust_ratio * rotor.max_thrust_n * 0.999)


def test_free_air_hover_power_is_517_w(sim):
    hover = hover_command(sim)
    vertical_acceleration(sim, hover, seconds=0.2)
    # The point of the test: the paper's free-air hover power, 517 W (docs/physics.md: +-2%).
    assert sim.power_w() == pytest.approx(517.0, rel=0.02)
    assert sim.hover_power_w == pytest.approx(517.0, rel=1e-9)


def test_rotors_off_power_is_avionics(sim):
    sim.set_plane(0.0)
    sim.reset(np.array([0.0, 0.0, 1.0]), LEVEL, rotor_speed=0.0)
    sim.step(np.zeros(4), ACTION_MOTORS)
    assert sim.power_w() == pytest.approx(sim.params.power.avionics_power_w, abs=1e-12)


def test_energy_integrates_power(sim):
    hover = hover_command(sim)
    vertical_acceleration(sim, hover, seconds=1.0)
    assert sim.energy_j == pytest.approx(sim.hover_power_w * 1.0, rel=0.02)  # 1 s at hover power


def test_mass_override_scales_mass_inertia_and_hover_power():
    nominal, sim = QuadSim(), QuadSim(mass_kg=1.3)
    scale = 1.3 / nominal_mass_kg()
    assert sim.model.body_subtreemass[sim.body_id] == pytest.approx(1.3)
    np.testing.assert_allclose(sim.inertia, nominal.inertia * scale, rtol=1e-9)
    # Shaft power ~ thrust^1.5 at the same drivetrain efficiency; avionics and no-load losses fixed.
    pw = sim.params.power
    fixed = pw.avionics_power_w + 4 * pw.no_load_power_w
    assert nominal.hover_power_w == pytest.approx(pw.hover_power_target_w, rel=1e-9)
    rotors = pw.hover_power_target_w - fixed  # the nominal vehicle's shaft power / efficiency
    assert sim.hover_power_w == pytest.approx(fixed + rotors * scale**1.5, rel=1e-6)


def test_hover_speed_formula():
    rotor = VehicleParams().rotor
    # The point of the test: the documented hover speed (docs/physics.md, RotorParams: ~2,000 rad/s).
    assert power.hover_speed(rotor, nominal_mass_kg()) == pytest.approx(2005.0, rel=0.01)


@pytest.mark.parametrize("control_dt, physics_dt", [(0.011, 0.002), (0.01, 0.0), (0.001, 0.002)])
def test_substeps_must_be_whole(control_dt, physics_dt):
    with pytest.raises(ValueError, match="dt"):
        compute_n_substeps(control_dt, physics_dt)


def test_wind_pushes_a_vehicle_at_rest():
    sim = QuadSim()  # its own: set_wind outlives reset, and the module's sim is shared
    sim.set_plane(0.0)
    sim.set_wind(np.array([5.0, 0.0, 0.0]))  # the paper's 5 m/s fan
    sim.reset(np.array([0.0, 0.0, 1.0]), LEVEL, rotor_speed=0.0)
    sim.step(np.zeros(4), ACTION_MOTORS)
    d = sim.params.drag
    expected = 0.5 * d.air_density * d.drag_area_m2 * 25.0 / sim.mass_kg  # m/s^2 along the wind
    assert sim.data.qvel[0] / sim.time_s == pytest.approx(expected, rel=0.02)


def test_vehicle_overrides_reach_the_model_and_the_physics():
    params = apply_overrides(VehicleParams(), {"pad_friction": 0.6, "ceiling_a0": 1.6})
    sim = QuadSim(params, physics_dt=0.002, control_dt=0.002)
    np.testing.assert_allclose(sim.model.geom_friction[sim.pad_geom_ids, 0], 0.6)
    radius = sim.params.rotor.prop_radius_m
    place_facing_plane(sim, 0.0, 0.5 * radius, rotor_speed=2000.0)
    sim.step(np.full(4, 0.5), ACTION_MOTORS)
    np.testing.assert_allclose(sim.proximity_gain(), 0.5 + 0.5 * math.sqrt(1.0 + 1.6 * 4.0 / 8.0), rtol=1e-3)
