"""Domain randomisation of the perching envs: the vehicle's parameters and the board's pose.

Every draw comes from the generator passed in (the env's ``np_random``), so
a seeded reset repeats its draws. Ranges: :class:`perch_gym.params.RandomizationRanges`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from perch_gym.params import RandomizationRanges, VehicleParams
from perch_gym.sim import BOARD_FLOOR_CLEARANCE_M, QuadSim


def randomize_vehicle(
    sim: QuadSim,
    base: VehicleParams,
    nominal_mass_kg: float,
    ranges: RandomizationRanges,
    rng: np.random.Generator,
) -> None:
    """Draw k_f, motor lag, ceiling a0, pad friction and adhesion, mass and inertia into ``sim``."""
    # Draw order as it has always been: k_f, motor lag, a0, pad friction (then mass, inertia).
    thrust_coeff = base.rotor.thrust_coeff * rng.uniform(*ranges.thrust_coeff_scale)
    time_constant = base.rotor.motor_time_constant_s * rng.uniform(*ranges.motor_time_constant_scale)
    a0 = rng.uniform(*ranges.ceiling_a0)
    friction = rng.uniform(*ranges.pad_friction)
    # The adhesive shear scales with the friction drawn (tape wear or dust change both):
    # one draw for the pad surface, so every later draw is what it always was.
    c = base.contact
    adhesion = c.pad_adhesion_n * friction / c.pad_friction if c.pad_friction > 0.0 else c.pad_adhesion_n
    params = dataclasses.replace(
        base,
        rotor=dataclasses.replace(base.rotor, thrust_coeff=thrust_coeff, motor_time_constant_s=time_constant),
        proximity=dataclasses.replace(base.proximity, ceiling_a0=a0),
        contact=dataclasses.replace(c, pad_friction=friction, pad_adhesion_n=adhesion),
    )
    sim.set_params(
        params,
        mass_kg=nominal_mass_kg * rng.uniform(*ranges.mass_scale),
        inertia_scale=rng.uniform(*ranges.inertia_scale),
    )


def randomize_plane(
    sim: QuadSim,
    incline_deg: float,
    offset: np.ndarray,
    start_distance: float,
    lowest_start_m: float,
    ranges: RandomizationRanges,
    rng: np.random.Generator,
) -> tuple[float, np.ndarray]:
    """Draw the board's yaw (deg) and a shift of ``offset`` (m); return (yaw, offset).

    A shift that would put the start below ``lowest_start_m`` or the board's
    lowest edge within ``BOARD_FLOOR_CLEARANCE_M`` of the floor is turned
    upward: raising the board is always safe (the env checks the unshifted
    placement at construction).
    """
    yaw = float(rng.uniform(*ranges.plane_yaw_deg))
    shift = rng.uniform(-1.0, 1.0, 3) * ranges.plane_offset_m
    start, board = sim.placement_clearances(incline_deg, start_distance, offset[2] + shift[2])
    if start < lowest_start_m or board < BOARD_FLOOR_CLEARANCE_M - 1e-9:
        shift[2] = abs(shift[2])
    return yaw, offset + shift
