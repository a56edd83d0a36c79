"""sim.py's start power and board pose against the formulas they stand for, not the helpers sim.py calls."""

import math

import mujoco
import numpy as np
import pytest

from perch_gym.params import GRAVITY


@pytest.mark.parametrize(
    "speeds", [0.0, [1500.0, -1450.0, 1620.5, 3.0], [-2100.0] * 4, [0.0, 1800.0, 0.0, -900.0]]
)
def test_reset_power_is_the_power_model_written_out(sim, speeds):
    """P = avionics + sum over spinning rotors of (P0 + k_m |w|^3 / eta) (docs/physics.md, "Power")."""
    sim.set_plane(0.0)
    sim.reset(np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0, 0.0]), rotor_speed=speeds)
    pw, k_m = sim.params.power, sim.params.rotor.torque_coeff
    omegas = np.broadcast_to(np.asarray(speeds, dtype=float), (4,))
    spinning = omegas != 0.0
    expected = pw.avionics_power_w + np.sum(
        spinning * (pw.no_load_power_w + k_m * np.abs(omegas) ** 3 / sim.efficiency)
    )
    assert sim.power_w() == pytest.approx(expected, rel=1e-12)


def test_reset_at_the_default_speed_draws_the_hover_power_target(sim):
    """No rotor speed given: free-air hover speed, so the calibration anchor's power (paper: 517 W)."""
    sim.set_plane(0.0)
    sim.reset(np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0, 0.0]))
    assert sim.power_w() == pytest.approx(sim.params.power.hover_power_target_w, rel=1e-9)
    thrust = 4 * sim.params.rotor.thrust_coeff * sim.rotor_state[0] ** 2
    np.testing.assert_allclose(thrust, sim.mass_kg * GRAVITY, rtol=1e-12)  # the speed carries the weight


@pytest.mark.parametrize("incline, yaw", [(0.0, 0.0), (37.0, 15.0), (90.0, -40.0), (180.0, 120.0)])
def test_board_pose_is_the_documented_plane_frame(sim, incline, yaw):
    """The board body's axes in MuJoCo are the plane frame of docs/environments.md, "Frames".

    Plane x horizontal (world x at yaw 0), plane z from the free side into the
    surface (world up at 0 deg, horizontal at 90, down at 180), plane y down the
    slope (gravity along it +g sin(incline)).
    """
    sim.set_plane(incline, yaw)
    mujoco.mj_kinematics(sim.model, sim.data)
    axes = sim.data.xmat[sim.model.body("board").id].reshape(3, 3)
    a, y = math.radians(incline), math.radians(yaw)
    np.testing.assert_allclose(axes[:, 0], [math.cos(y), math.sin(y), 0.0], atol=1e-12)
    np.testing.assert_allclose(
        axes[:, 2], [-math.sin(y) * math.sin(a), math.cos(y) * math.sin(a), math.cos(a)], atol=1e-12
    )
    assert axes[:, 1] @ [0.0, 0.0, -GRAVITY] == pytest.approx(GRAVITY * math.sin(a), abs=1e-12)
    assert np.linalg.det(axes) == pytest.approx(1.0)
