"""Tests for perch_gym.baselines.scripted.perch_problem: plane frame, geometry, cases and limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from perch_gym.baselines.scripted.perch_problem import PerchLimits, PerchProblem
from perch_gym.params import GRAVITY, RotorParams, nominal_mass_kg
from perch_gym.sim.frames import plane_rotation

MASS_KG = nominal_mass_kg()  # the vehicle's, from quadrotor.xml (paper: 1.131 kg); passed explicitly


def test_plane_frame_matches_design() -> None:
    a = math.radians(30.0)
    rot = plane_rotation(30.0)
    np.testing.assert_allclose(rot[:, 2], [0.0, math.sin(a), math.cos(a)], atol=1e-15)
    np.testing.assert_allclose(rot[:, 1], [0.0, math.cos(a), -math.sin(a)], atol=1e-15)
    np.testing.assert_allclose(rot[:, 0], [1.0, 0.0, 0.0], atol=1e-15)
    # Gravity's component along plane y is +g sin(alpha) (paper's MPC model).
    assert rot[:, 1] @ np.array([0.0, 0.0, -GRAVITY]) == pytest.approx(GRAVITY * math.sin(a))


def test_problem_geometry_and_cases() -> None:
    wall = PerchProblem(incline_deg=90.0, mass_kg=MASS_KG)
    np.testing.assert_allclose(wall.start_position(), [0.0, -1.0, 0.0], atol=1e-12)
    # End: 0.2 m back from the wall and 0.3 m up-slope (world up for a wall).
    np.testing.assert_allclose(wall.end_position(), [0.0, -0.2, 0.3], atol=1e-12)
    assert [PerchProblem(incline_deg=a, mass_kg=MASS_KG).case for a in (0, 59, 60, 120, 121, 180)] == list(
        "bbaacc"
    )
    assert wall.max_thrust() == pytest.approx(4 * RotorParams().max_thrust_n / MASS_KG, rel=1e-3)  # ~24.5
    with pytest.raises(ValueError, match="incline_deg"):
        PerchProblem(incline_deg=190.0)
    with pytest.raises(ValueError, match="mass_kg"):
        PerchProblem(incline_deg=90.0, mass_kg=-1.0)
    with pytest.raises(ValueError, match="max_speed_m_s"):
        PerchLimits(max_speed_m_s=0.0)


def test_terminal_normal_speed_floor_must_lie_below_its_bound() -> None:
    with pytest.raises(ValueError, match="min_terminal_normal_speed_m_s"):
        # 1.2 m/s: above the default bound of 1.0 m/s.
        PerchProblem(incline_deg=120.0, mass_kg=MASS_KG, min_terminal_normal_speed_m_s=1.2)
    with pytest.raises(ValueError, match="min_terminal_normal_speed_m_s"):
        PerchProblem(incline_deg=120.0, mass_kg=MASS_KG, min_terminal_normal_speed_m_s=-0.1)


def test_terminal_thrust_cap_must_lie_between_the_thrust_floor_and_100() -> None:
    for bad in (1.0, 120.0, float("nan")):  # the default floor is 2 m/s^2
        with pytest.raises(ValueError, match="max_terminal_thrust_m_s2"):
            PerchProblem(incline_deg=112.0, mass_kg=MASS_KG, max_terminal_thrust_m_s2=bad)
    assert (
        PerchProblem(
            incline_deg=112.0, mass_kg=MASS_KG, max_terminal_thrust_m_s2=4.0
        ).max_terminal_thrust_m_s2
        == 4.0
    )
