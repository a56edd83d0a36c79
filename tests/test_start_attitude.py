"""The turned start (``start_attitude``): the reverse curriculum's near starts.

Checked against geometry: at ``start_attitude=1`` the body frame is the plane
frame (the perched attitude), at a fraction f the body +z is f of the incline
away from world up, and the placement rule's reach bound is no smaller than a
brute-force maximum over directions.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import perch_gym  # noqa: F401  (registers the ids)
from perch_gym.envs.observation import OBS_SLICES
from perch_gym.envs.task import TaskConfig
from perch_gym.sim import QuadSim
from perch_gym.sim.frames import plane_rotation
from tests.helpers import ANY_INCLINE, GROUND, WALL


def _plane_from_body(obs: np.ndarray) -> np.ndarray:
    return obs[OBS_SLICES["rotation"]].reshape(3, 3)


@pytest.mark.parametrize("incline", [0.0, 45.0, 90.0, 135.0, 180.0])
def test_start_attitude_one_is_the_perched_attitude(incline, make_env):
    env = make_env(ANY_INCLINE, incline_deg=incline, start_attitude=1.0, reset_noise_scale=0.0)
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(_plane_from_body(obs), np.eye(3), atol=1e-6)


@pytest.mark.parametrize("fraction", [0.0, 0.3, 0.5, 0.8])
def test_body_axis_turns_that_fraction_of_the_incline_about_plane_x(fraction, make_env):
    incline = 120.0
    env = make_env(ANY_INCLINE, incline_deg=incline, start_attitude=fraction, reset_noise_scale=0.0)
    obs, _ = env.reset(seed=0)
    rotation = _plane_from_body(obs)
    world_from_body = plane_rotation(incline, 0.0) @ rotation
    angle = math.radians(fraction * incline)
    # Body +z leaves world up by f x incline, toward plane +z; body +x stays plane x (horizontal).
    np.testing.assert_allclose(world_from_body[:, 2] @ np.array([0.0, 0.0, 1.0]), math.cos(angle), atol=1e-6)
    np.testing.assert_allclose(world_from_body[:, 0], plane_rotation(incline, 0.0)[:, 0], atol=1e-6)
    np.testing.assert_allclose(rotation[2, 2], math.cos(math.radians((1 - fraction) * incline)), atol=1e-6)


def test_reach_bound_is_no_less_than_a_brute_force_maximum():
    sim = QuadSim()
    m = sim.model
    colliding = sim.vehicle_geom & ((m.geom_contype | m.geom_conaffinity) > 0)
    centres = m.geom_pos[colliding] - m.body_ipos[sim.body_id]
    bounds = m.geom_rbound[colliding]
    rng = np.random.default_rng(0)
    for lo, hi in [(0.0, 0.05), (0.3, 0.5), (1.2, 1.7), (2.9, math.pi)]:
        polar = rng.uniform(lo, hi, 4000)
        azimuth = rng.uniform(0.0, 2 * math.pi, 4000)
        directions = np.column_stack(
            (np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth), np.cos(polar))
        )
        brute = (directions @ centres.T + bounds).max()
        bound = sim.reach_along(lo, hi)
        assert brute <= bound + 1e-12
        assert bound <= brute + 0.01  # and tight: within 1 cm of the sampled maximum
    assert sim.reach_along(0.0, math.pi) == pytest.approx(sim.vehicle_radius_m)


@pytest.mark.parametrize("env_id", [WALL, GROUND])
def test_a_turned_start_can_be_near_where_a_level_one_cannot(env_id, make_env):
    # Level at the wall, the rotor guards (radius about 0.2 m) face the board edge-on.
    refused = r"start_distance must be in \[0.2[0-9]*, 2.5\] m here, got 0.2: .*start_attitude=0.0"
    with pytest.raises(ValueError, match=refused):
        make_env(WALL, start_distance=0.2, reset_noise_scale=0.3)
    env = make_env(env_id, start_distance=0.2, start_attitude=1.0, reset_noise_scale=0.3)
    for seed in range(5):
        obs, info = env.reset(seed=seed)
        np.testing.assert_array_equal(obs[OBS_SLICES["guard_contacts"]], 0.0)
        assert env.unwrapped.sim.data.ncon == 0, "the start must not touch the board"
        noise = 0.3 * TaskConfig.start_position_noise_m  # reset_noise_scale x the per-axis amplitude
        assert info["position"][2] == pytest.approx(-0.2, abs=math.sqrt(3) * noise + 1e-9)


def test_configure_start_checks_every_knob_and_leaves_a_bad_request_undone(make_env):
    env = make_env(WALL, randomize=True).unwrapped
    before = env.config, env.randomize
    with pytest.raises(ValueError, match="start_attitude"):
        env.configure_start(start_attitude=1.5)
    with pytest.raises(ValueError, match="randomize"):
        env.configure_start(randomize="yes")
    with pytest.raises(ValueError, match=r"\[0.3[0-9]*, 2.5\] m here, got 0.2"):  # randomised: too near
        env.configure_start(start_distance=0.2, start_attitude=1.0)
    assert (env.config, env.randomize) == before
    env.configure_start(start_distance=0.2, start_attitude=1.0, reset_noise_scale=0.3, randomize=False)
    assert env.config.start_attitude == 1.0 and env.randomize is False
