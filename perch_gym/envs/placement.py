"""Where an episode may start: clear of the board and above the floor, at every incline the env draws.

The env checks its start settings here once, in its constructor and in
``configure_start``, so that a start which could touch the board or lie under
the floor is refused before any episode runs.
"""

from __future__ import annotations

import math

import numpy as np

from perch_gym.envs.task import TaskConfig, start_quaternion
from perch_gym.params import RandomizationRanges
from perch_gym.sim import BOARD_FLOOR_CLEARANCE_M, MIN_START_HEIGHT_M, QuadSim

START_CLEARANCE_M = 0.05  # m, least gap between the vehicle (any geom) and the board at the start


def draw_start(
    sim: QuadSim,
    config: TaskConfig,
    incline_deg: float,
    yaw_deg: float,
    ranges: RandomizationRanges,
    randomize: bool,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The episode's start (position, quaternion, velocity, body rates) in front of the posed board.

    ``start_distance`` out along plane -z from the board's centre, turned
    ``start_attitude`` of the way to the perched attitude, each part with
    uniform noise (scaled by ``reset_noise_scale``, widened by ``ranges`` when
    randomised); drawn from ``rng`` in that order.
    """
    noise = config.reset_noise_scale
    start_extra = ranges.start_position_m if randomize else 0.0
    vel_extra = ranges.start_velocity_m_s if randomize else 0.0
    position = sim.plane_centre - config.start_distance * sim.plane_rot[:, 2]
    position += rng.uniform(-1, 1, 3) * (config.start_position_noise_m * noise + start_extra)
    velocity = rng.uniform(-1, 1, 3) * (config.start_velocity_noise_m_s * noise + vel_extra)
    tilt = rng.uniform(-1, 1, 2) * config.start_tilt_noise_rad * noise
    rates = rng.uniform(-1, 1, 3) * config.start_rate_noise_rad_s * noise
    turn = config.start_attitude * math.radians(incline_deg)
    return position, start_quaternion(math.radians(yaw_deg), tilt, turn), velocity, rates


def start_noise_m(config: TaskConfig, ranges: RandomizationRanges, randomize: bool) -> float:
    """Largest start-position noise per axis, m."""
    extra = ranges.start_position_m if randomize else 0.0
    return config.start_position_noise_m * config.reset_noise_scale + extra


def reach_toward_board(sim: QuadSim, config: TaskConfig, incline_deg: float) -> float:
    """How far the vehicle reaches from its centre of mass toward the board at the start, m.

    At the start attitude (``start_attitude``: level, or turned toward the
    plane) with its largest tilt noise: :meth:`QuadSim.reach_along`.
    """
    tilt_noise = math.sqrt(2.0) * config.start_tilt_noise_rad * config.reset_noise_scale
    off_normal = (1.0 - config.start_attitude) * math.radians(incline_deg)  # body +z from plane +z
    return sim.reach_along(off_normal - tilt_noise, off_normal + tilt_noise)


def inclines_drawn(incline_range: tuple[float, float]) -> np.ndarray:
    """The inclines checked for a range: every degree of it and its ends."""
    lo, hi = incline_range
    return np.unique(np.append(np.linspace(lo, hi, 181), [lo, hi]))


def min_start_distance(
    sim: QuadSim, config: TaskConfig, ranges: RandomizationRanges, randomize: bool, incline_range
) -> float:
    """The least ``start_distance`` accepted, m (see :meth:`PerchEnv.min_start_distance`)."""
    noise_along_normal = math.sqrt(3.0) * start_noise_m(config, ranges, randomize)
    reach = max(reach_toward_board(sim, config, incline) for incline in inclines_drawn(incline_range))
    return START_CLEARANCE_M + noise_along_normal + reach


def check_placement(
    sim: QuadSim,
    config: TaskConfig,
    ranges: RandomizationRanges,
    randomize: bool,
    incline_range: tuple[float, float],
    plane_offset: np.ndarray,
) -> None:
    """Reject a start that can touch the board or lie under the floor.

    The start, with its largest noise, must keep the whole vehicle off the
    board (``START_CLEARANCE_M``, see :func:`min_start_distance`) and
    ``MIN_START_HEIGHT_M`` above the floor, and the board must stay above
    the floor, at every incline the env can draw.

    Raises:
        ValueError: naming ``start_distance`` (or ``plane_offset``) and the range it must lie in.

    """
    least = min_start_distance(sim, config, ranges, randomize, incline_range)
    if config.start_distance < least:
        stated = math.ceil(least * 1000.0) / 1000.0  # rounded up: the value shown is accepted
        raise ValueError(
            f"start_distance must be in [{stated:.3f}, 2.5] m here, got {config.start_distance}: "
            f"{START_CLEARANCE_M} m clearance, the vehicle's reach toward the board at "
            f"start_attitude={config.start_attitude} and the start noise along the normal "
            f"(reset_noise_scale={config.reset_noise_scale}, randomize={randomize}); "
            "raise start_distance or lower reset_noise_scale"
        )
    lowest = MIN_START_HEIGHT_M + start_noise_m(config, ranges, randomize)
    for incline in inclines_drawn(incline_range):
        start, board = sim.placement_clearances(incline, config.start_distance, plane_offset[2])
        if start < lowest or board < BOARD_FLOOR_CLEARANCE_M - 1e-9:
            raise ValueError(
                f"start_distance={config.start_distance} with "
                f"plane_offset={tuple(float(x) for x in plane_offset)} "
                f"at incline_deg={incline:.1f} puts the start {start:.2f} m (must be >= {lowest:.2f} m "
                f"with its noise) or the board's edge {board:.3f} m "
                f"(must be >= {BOARD_FLOOR_CLEARANCE_M} m) above the floor; "
                "raise plane_offset[2] or shorten start_distance"
            )
