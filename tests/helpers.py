"""Shared set-ups for the simulation tests."""

from __future__ import annotations

import numpy as np

from perch_gym.control import ACTION_MOTORS
from perch_gym.physics import rotor
from perch_gym.sim import QuadSim
from perch_gym.sim.frames import plane_quaternion

# The registered ids as docs/environments.md lists them, typed once for every test;
# tests/test_env.py checks that perch_gym.ENV_IDS registers exactly these.
CEILING = "perch_gym/PerchCeiling-v0"
WALL = "perch_gym/PerchWall-v0"
GROUND = "perch_gym/PerchGround-v0"
ANY_INCLINE = "perch_gym/Perch-v0"
FIXED_INCLINE_IDS = {CEILING: 0.0, WALL: 90.0, GROUND: 180.0}


def plane_quat(sim: QuadSim) -> np.ndarray:
    """Quaternion that puts body +z along the plane's +z (the perched attitude)."""
    return plane_quaternion(sim.plane_rot)


def place_facing_plane(sim: QuadSim, incline: float, rotor_gap: float, rotor_speed=None) -> None:
    """Body +z along plane +z with the rotor disks ``rotor_gap`` (m) from the surface."""
    sim.set_plane(incline)
    position = sim.plane_centre - sim.plane_rot[:, 2] * (rotor_gap + sim.rotor_height_m)
    sim.reset(position, plane_quat(sim), rotor_speed=rotor_speed)


def speed_for_command(sim: QuadSim, command: float) -> float:
    """The ESC's target speed (rad/s) for a motor command, through the vehicle's ESC curve."""
    r = sim.params.rotor
    return float(rotor.target_speed(command, r.max_speed_rad_s, r.deadband, r.thrust_curve))


def set_perched(sim: QuadSim, incline: float, command: float) -> None:
    """Pads on the board, rotors already at the speed of ``command``."""
    sim.set_plane(incline)
    position = sim.plane_centre - sim.plane_rot[:, 2] * (sim.pad_height_m - 2e-4)
    sim.reset(position, plane_quat(sim), rotor_speed=speed_for_command(sim, command))


def hold_command(sim: QuadSim, command: float, seconds: float) -> list:
    """Run ``seconds`` at a constant motor command; return per-step (position, pads on board)."""
    history = []
    for _ in range(round(seconds / sim.control_dt)):
        assert not sim.step(np.full(4, command), ACTION_MOTORS)
        history.append((sim.plane_frame_state()[0].copy(), sim.contacts().pads_on_board.copy()))
    return history


class SleepingPolicy:
    """Takes a second per action: keeps a benchmark worker busy without using the CPU."""

    action_type = "rates"

    def __init__(self, env) -> None:
        del env

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        import time

        time.sleep(1.0)
        return np.zeros(4, dtype=np.float32), state
