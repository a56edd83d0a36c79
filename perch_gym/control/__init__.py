"""PX4-style cascade for a bidirectional-thrust quadrotor.

Outer (Python, control rate): position/velocity -> acceleration -> (signed
thrust, attitude), choosing between the normal-attitude/positive-thrust and the
reversed-attitude/negative-thrust solution by the one rule ``thrust_sign``
(also used by ``perch_gym.baselines.scripted.flatness``): the solution closer to the
current attitude (paper Sec. II-A-2). Inner (compiled, physics rate): attitude ->
body rates -> torques -> mixer -> motor commands, used by the ``attitude``
and ``rates`` action types of the env.

All four thrusts always point the same way (the paper's constraint): the
mixer clips every rotor to the side of the collective command.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from perch_gym.physics.rotor import command_for_fraction
from perch_gym.util.jit import jit

ACTION_TYPES = ("rates", "attitude", "motors")
# The index of each action type in ACTION_TYPES: what the compiled kernel reads.
# Plain ints, so numba compiles them in as constants.
ACTION_RATES, ACTION_ATTITUDE, ACTION_MOTORS = 0, 1, 2
assert ACTION_TYPES[ACTION_RATES] == "rates" and ACTION_TYPES[ACTION_ATTITUDE] == "attitude"
assert ACTION_TYPES[ACTION_MOTORS] == "motors"


def action_index(action_type: str) -> int:
    """The kernel's index of ``action_type`` (one of ``ACTION_TYPES``).

    Raises:
        ValueError: ``action_type`` is not one of ``ACTION_TYPES``.

    """
    if action_type not in ACTION_TYPES:
        raise ValueError(f"action_type must be one of {ACTION_TYPES}, got {action_type!r}")
    return ACTION_TYPES.index(action_type)


# Layout of ControllerGains.as_array(), the ``gains`` that inner_loop reads:
# its one source. Plain ints, so numba compiles them in as constants.
GAIN_ATTITUDE = 0  # attitude_gain, 1/s
GAIN_RATE, GAIN_RATE_END = 1, 4  # rate_gain (roll, pitch, yaw), 1/s
GAIN_MAX_RATE, GAIN_MAX_RATE_END = 4, 7  # max_rate_rad_s (roll, pitch, yaw)
GAIN_MAX_YAW_RATE = GAIN_MAX_RATE + 2  # max_rate_rad_s[2]: the attitude action's yaw-rate scale
GAIN_MAX_ROLL = 7  # max_roll_rad
GAIN_MAX_PITCH = 8  # max_pitch_rad
GAIN_SIZE = 9


@dataclass(frozen=True)
class ControllerGains:
    """Inner-loop gains and the action scaling of the env's action types."""

    attitude_gain: float = 10.0  # 1/s, tilt error (rad) -> body rate (rad/s)
    rate_gain: tuple[float, float, float] = (30.0, 30.0, 12.0)  # 1/s, rate error -> ang. acc.
    max_rate_rad_s: tuple[float, float, float] = (6.0, 6.0, 3.0)  # action +-1 in rates mode
    max_roll_rad: float = math.pi  # attitude action +-1 (plane-relative roll)
    max_pitch_rad: float = math.pi / 2  # attitude action +-1 (plane-relative pitch)

    def as_array(self) -> np.ndarray:
        """Packed for the compiled inner loop, at the ``GAIN_*`` indices."""
        packed = np.empty(GAIN_SIZE, dtype=np.float64)
        packed[GAIN_ATTITUDE] = self.attitude_gain
        packed[GAIN_RATE:GAIN_RATE_END] = self.rate_gain
        packed[GAIN_MAX_RATE:GAIN_MAX_RATE_END] = self.max_rate_rad_s
        packed[GAIN_MAX_ROLL] = self.max_roll_rad
        packed[GAIN_MAX_PITCH] = self.max_pitch_rad
        return packed


def mixer_matrix(rotor_xy: np.ndarray, yaw_sign: np.ndarray, torque_to_thrust: float) -> np.ndarray:
    """Map four rotor thrusts (N) to [collective (N), torque x, y, z (N m)].

    Args:
        rotor_xy: (4, 2) rotor positions relative to the centre of mass, m.
        yaw_sign: (4,) sign of each rotor's yaw reaction torque per unit
            positive thrust (the MJCF's spin actuator gear).
        torque_to_thrust: k_m / k_f, m.

    """
    return np.vstack([np.ones(4), rotor_xy[:, 1], -rotor_xy[:, 0], yaw_sign * torque_to_thrust]).astype(
        np.float64
    )


@jit
def plane_thrust_axis(roll: float, pitch: float, plane_rot: np.ndarray, out: np.ndarray) -> None:
    """World direction of body +z for plane-relative (roll, pitch), paper eq. (2).

    In the plane frame the axis is ``(-sin(pitch), sin(roll) cos(pitch),
    cos(roll) cos(pitch))``; roll = pitch = 0 is the perched attitude.
    """
    ax = -math.sin(pitch)
    ay = math.sin(roll) * math.cos(pitch)
    az = math.cos(roll) * math.cos(pitch)
    for i in range(3):
        out[i] = plane_rot[i, 0] * ax + plane_rot[i, 1] * ay + plane_rot[i, 2] * az


@jit
def rates_from_attitude(
    body_rot: np.ndarray, axis_des: np.ndarray, yaw_rate: float, gain: float, out: np.ndarray
) -> None:
    """Body rates (rad/s) that turn body +z toward ``axis_des`` (world, unit).

    Reduced-attitude control: rotate about ``z_body x z_des`` at ``gain`` times
    the angle between them; yaw rate passes through. ``body_rot`` is the
    row-major world-from-body rotation (MuJoCo ``xmat``).
    """
    zx, zy, zz = body_rot[2], body_rot[5], body_rot[8]
    cx = zy * axis_des[2] - zz * axis_des[1]
    cy = zz * axis_des[0] - zx * axis_des[2]
    cz = zx * axis_des[1] - zy * axis_des[0]
    sin_angle = math.sqrt(cx * cx + cy * cy + cz * cz)
    cos_angle = zx * axis_des[0] + zy * axis_des[1] + zz * axis_des[2]
    angle = math.atan2(sin_angle, cos_angle)
    if sin_angle < 1e-9:
        if cos_angle > 0.0:
            out[0] = 0.0
            out[1] = 0.0
            out[2] = yaw_rate
            return
        # Exactly upside down: any horizontal axis works; flip about body x.
        cx, cy, cz, sin_angle = body_rot[0], body_rot[3], body_rot[6], 1.0
    scale = gain * angle / sin_angle
    # World axis -> body frame: multiply by R^T.
    out[0] = scale * (body_rot[0] * cx + body_rot[3] * cy + body_rot[6] * cz)
    out[1] = scale * (body_rot[1] * cx + body_rot[4] * cy + body_rot[7] * cz)
    out[2] = yaw_rate


@jit
def torque_from_rates(
    omega: np.ndarray, rates_des: np.ndarray, inertia: np.ndarray, rate_gain: np.ndarray, out: np.ndarray
) -> None:
    """Body torque (N m): ``J k (w_des - w) + w x J w`` (gyroscopic feed-forward)."""
    jx, jy, jz = inertia[0] * omega[0], inertia[1] * omega[1], inertia[2] * omega[2]
    out[0] = inertia[0] * rate_gain[0] * (rates_des[0] - omega[0]) + omega[1] * jz - omega[2] * jy
    out[1] = inertia[1] * rate_gain[1] * (rates_des[1] - omega[1]) + omega[2] * jx - omega[0] * jz
    out[2] = inertia[2] * rate_gain[2] * (rates_des[2] - omega[2]) + omega[0] * jy - omega[1] * jx


@jit
def allocate(
    collective: float,
    torque: np.ndarray,
    mixer_inv: np.ndarray,
    max_thrust: float,
    reverse_ratio: float,
    deadband: float,
    curve: float,
    out: np.ndarray,
) -> None:
    """Motor commands in [-1, 1] for a signed collective thrust fraction and torques.

    ``collective`` is the fraction of the four rotors' maximum thrust (sign =
    direction): thrust-linear, whatever the ESC curve. Each rotor's thrust is
    turned into its ESC command through the inverse of the ESC curve
    (``curve`` = THR_MDL_FAC; :func:`perch_gym.physics.rotor.command_for_fraction`),
    as PX4's mixer does. When the collective's command falls inside the ESC
    deadband all motors stop. When a rotor would leave its range the torques
    are scaled down and the set shifted, keeping every thrust on the
    collective's side (the paper's one-direction rule).
    """
    if command_for_fraction(min(abs(collective), 1.0), curve) < deadband:
        for i in range(4):
            out[i] = 0.0
        return
    limit = max_thrust if collective > 0.0 else max_thrust * reverse_ratio
    lo, hi = (0.0, limit) if collective > 0.0 else (-limit, 0.0)
    wrench = np.empty(4)
    wrench[0] = collective * 4.0 * limit
    wrench[1:] = torque
    thrusts = mixer_inv @ wrench
    mean = wrench[0] / 4.0
    spread = thrusts.max() - thrusts.min()
    if spread > hi - lo:
        thrusts = mean + (thrusts - mean) * ((hi - lo) / spread)
    shift = 0.0
    if thrusts.max() > hi:
        shift = hi - thrusts.max()
    elif thrusts.min() < lo:
        shift = lo - thrusts.min()
    for i in range(4):
        fraction = min(max(thrusts[i] + shift, lo), hi) / limit  # signed, in [-1, 1]
        out[i] = math.copysign(command_for_fraction(abs(fraction), curve), fraction)


@jit
def inner_loop(
    action_type: int,
    action: np.ndarray,
    body_rot: np.ndarray,
    omega: np.ndarray,
    plane_rot: np.ndarray,
    gains: np.ndarray,
    inertia: np.ndarray,
    mixer_inv: np.ndarray,
    max_thrust: float,
    reverse_ratio: float,
    deadband: float,
    curve: float,
    out: np.ndarray,
) -> None:
    """Motor commands for one physics step from an env action in [-1, 1]^4.

    ``action_type``: ``ACTION_RATES`` [collective, p, q, r],
    ``ACTION_ATTITUDE`` [collective, plane roll, plane pitch, yaw rate],
    ``ACTION_MOTORS`` [u0..u3]. ``gains`` is
    ``ControllerGains.as_array()`` (indices ``GAIN_*``); ``curve`` the ESC
    curve (THR_MDL_FAC) that :func:`allocate` inverts.
    """
    if action_type == ACTION_MOTORS:
        for i in range(4):
            out[i] = action[i]
        return
    rates = np.empty(3)
    if action_type == ACTION_RATES:
        for i in range(3):
            rates[i] = action[i + 1] * gains[GAIN_MAX_RATE + i]
    else:
        axis = np.empty(3)
        plane_thrust_axis(
            action[1] * gains[GAIN_MAX_ROLL], action[2] * gains[GAIN_MAX_PITCH], plane_rot, axis
        )
        rates_from_attitude(body_rot, axis, action[3] * gains[GAIN_MAX_YAW_RATE], gains[GAIN_ATTITUDE], rates)
        for i in range(3):
            rates[i] = min(max(rates[i], -gains[GAIN_MAX_RATE + i]), gains[GAIN_MAX_RATE + i])
    torque = np.empty(3)
    torque_from_rates(omega, rates, inertia, gains[GAIN_RATE:GAIN_RATE_END], torque)
    allocate(action[0], torque, mixer_inv, max_thrust, reverse_ratio, deadband, curve, out)


def thrust_sign(desired_axis: np.ndarray, current_axis: np.ndarray) -> np.ndarray:
    """Which of the two solutions to fly: +1 positive thrust, -1 reversed (paper Sec. II-A-2).

    A required specific force ``f`` is produced by positive thrust with body +z
    along ``desired_axis = f / |f|`` and by negative thrust with body +z along
    ``-desired_axis``. The rule, the one place it is written: fly the solution
    whose body +z is closer to the current body +z, ``current_axis``, that is
    +1 where ``desired_axis . current_axis >= 0`` (ties positive), else -1.
    Yaw plays no part: the two solutions differ by a half turn of body +z, and
    the chosen axis is never more than 90 deg from the current one, so the
    vehicle never flips needlessly.

    Args:
        desired_axis: ``(..., 3)`` body +z of the positive solution (world frame).
        current_axis: ``(..., 3)`` current body +z, same frame; broadcast
            against ``desired_axis``.

    Returns:
        ``(...)`` integer array of +1 / -1.

    """
    desired = np.asarray(desired_axis, dtype=np.float64)
    current = np.asarray(current_axis, dtype=np.float64)
    # matmul of (1, 3) by (3, 1) is numpy's dot: the same bits as np.dot on one pair.
    dot = np.matmul(desired[..., None, :], current[..., :, None])[..., 0, 0]
    return np.where(dot >= 0.0, 1, -1)


def choose_thrust_attitude(thrust_vector: np.ndarray, current_axis: np.ndarray) -> tuple[float, np.ndarray]:
    """Split a required specific-thrust vector into (signed magnitude, body +z).

    Both (|f|, f/|f|) and (-|f|, -f/|f|) produce ``thrust_vector``; return the
    one :func:`thrust_sign` picks for the current body +z ``current_axis``.
    """
    magnitude = float(np.linalg.norm(thrust_vector))
    if magnitude < 1e-9:
        return 0.0, np.asarray(current_axis, dtype=np.float64)
    axis = thrust_vector / magnitude
    if thrust_sign(axis, current_axis) > 0:
        return magnitude, axis
    return -magnitude, -axis
