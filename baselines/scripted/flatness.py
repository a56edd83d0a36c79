"""Differential flatness of a quadrotor with bidirectional thrust.

Maps the flat outputs (position derivatives and yaw) to collective thrust,
attitude and body rates. World frame: z up, gravity along -z. Body frame:
x forward, y left, z up along the rotor axes. Thrust is *mass-normalised*
(m/s^2) and signed: the specific force is ``thrust * z_body``, so a positive
thrust pushes along body +z and a negative one (3D-mode, reversed rotors)
along body -z.

For one desired acceleration there are two solutions (paper Sec. II-A):

* positive: body +z along ``a + g e_z`` (drag-free), thrust ``+|a + g e_z|``;
* negative: body +z along ``-(a + g e_z)``, thrust ``-|a + g e_z|``. With the
  same yaw it is the positive attitude rolled 180 deg about body x.

:func:`closest_solution` chooses between them by the controller's one rule,
:func:`perch_gym.control.thrust_sign` (body +z closer to the current body +z).

Quaternions are ``(w, x, y, z)`` (scalar first), rotating body vectors into
the world frame, returned with ``w >= 0``. The heading convention follows
Mellinger & Kumar (ICRA 2011): body y is normal to both body z and the yaw
direction ``(cos yaw, sin yaw, 0)``; where body z is (nearly) parallel to that
direction, body x is taken normal to ``(-sin yaw, cos yaw, 0)`` instead.

All functions broadcast over leading dimensions: vectors are ``(..., 3)``,
yaw and yaw rate ``(...)`` or scalars.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from perch_gym.control import thrust_sign
from perch_gym.params import GRAVITY

# Below this |z_body x heading| the heading is treated as parallel to body z.
_HEADING_EPS = 1e-6
# Below this |a + g e_z| (m/s^2) the attitude is undefined (free fall).
_THRUST_EPS = 1e-9


@dataclass(frozen=True)
class FlatState:
    """Thrust, attitude and body rates for a batch of flat-output samples.

    Attributes:
        thrust: ``(...)`` signed mass-normalised collective thrust, m/s^2.
        quaternion: ``(..., 4)`` attitude, order ``(w, x, y, z)``, ``w >= 0``.
        rotation: ``(..., 3, 3)`` body-to-world rotation matrix (columns are
            body x, y, z in the world frame).
        body_rates: ``(..., 3)`` angular velocity in the body frame
            ``(p, q, r)``, rad/s.

    """

    thrust: np.ndarray
    quaternion: np.ndarray
    rotation: np.ndarray
    body_rates: np.ndarray


def _check_sign(thrust_sign: int) -> int:
    if thrust_sign not in (1, -1):
        raise ValueError(f"thrust_sign must be +1 or -1, got {thrust_sign!r}")
    return int(thrust_sign)


def _as_vectors(name: str, value: np.ndarray | list[float]) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.ndim == 0 or array.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (..., 3), got {array.shape}")
    return array


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", a, b)


def rotation_to_quaternion(rotation: np.ndarray) -> np.ndarray:
    """Convert rotation matrices to unit quaternions ``(w, x, y, z)``, ``w >= 0``.

    Uses Shepperd's method: the largest of the four squared components is
    taken from the diagonal and the others from off-diagonal sums, which keeps
    the conversion accurate for every rotation, upside-down ones included.

    Args:
        rotation: ``(..., 3, 3)`` rotation matrices.

    Returns:
        ``(..., 4)`` quaternions.

    """
    r = np.asarray(rotation, dtype=float)
    if r.shape[-2:] != (3, 3):
        raise ValueError(f"rotation must have shape (..., 3, 3), got {r.shape}")
    trace = r[..., 0, 0] + r[..., 1, 1] + r[..., 2, 2]
    # Four times the squares of w, x, y, z.
    squares = np.stack(
        [
            1.0 + trace,
            1.0 + 2.0 * r[..., 0, 0] - trace,
            1.0 + 2.0 * r[..., 1, 1] - trace,
            1.0 + 2.0 * r[..., 2, 2] - trace,
        ],
        axis=-1,
    )
    wx = r[..., 2, 1] - r[..., 1, 2]  # 4 w x
    wy = r[..., 0, 2] - r[..., 2, 0]  # 4 w y
    wz = r[..., 1, 0] - r[..., 0, 1]  # 4 w z
    xy = r[..., 0, 1] + r[..., 1, 0]  # 4 x y
    xz = r[..., 0, 2] + r[..., 2, 0]  # 4 x z
    yz = r[..., 1, 2] + r[..., 2, 1]  # 4 y z
    # Row k holds 4 * q_k * q for pivot k (before dividing by 2 sqrt(square_k)).
    candidates = np.stack(
        [
            np.stack([squares[..., 0], wx, wy, wz], axis=-1),
            np.stack([wx, squares[..., 1], xy, xz], axis=-1),
            np.stack([wy, xy, squares[..., 2], yz], axis=-1),
            np.stack([wz, xz, yz, squares[..., 3]], axis=-1),
        ],
        axis=-2,
    )
    pivot = np.argmax(squares, axis=-1)
    chosen = np.take_along_axis(candidates, pivot[..., None, None], axis=-2)[..., 0, :]
    scale = np.take_along_axis(squares, pivot[..., None], axis=-1)
    quat = chosen / (2.0 * np.sqrt(np.maximum(scale, 1e-300)))
    quat = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
    return np.where(quat[..., :1] < 0.0, -quat, quat)


def quaternion_to_rotation(quaternion: np.ndarray) -> np.ndarray:
    """Convert quaternions ``(w, x, y, z)`` to body-to-world rotation matrices.

    Args:
        quaternion: ``(..., 4)``; normalised here.

    Returns:
        ``(..., 3, 3)`` rotation matrices.

    """
    q = np.asarray(quaternion, dtype=float)
    if q.ndim == 0 or q.shape[-1] != 4:
        raise ValueError(f"quaternion must have shape (..., 4), got {q.shape}")
    w, x, y, z = np.moveaxis(q / np.linalg.norm(q, axis=-1, keepdims=True), -1, 0)
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


def attitude_distance(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Rotation angle (rad, in [0, pi]) between two attitudes ``(w, x, y, z)``."""
    q1 = np.asarray(q1, dtype=float)
    q2 = np.asarray(q2, dtype=float)
    cos_half = np.abs(_dot(q1, q2)) / (np.linalg.norm(q1, axis=-1) * np.linalg.norm(q2, axis=-1))
    return 2.0 * np.arccos(np.clip(cos_half, 0.0, 1.0))


def thrust_acceleration(thrust: np.ndarray, quaternion: np.ndarray, gravity: float = GRAVITY) -> np.ndarray:
    """Acceleration produced by a signed thrust at an attitude (the inverse map).

    Args:
        thrust: ``(...)`` signed mass-normalised thrust along body +z, m/s^2.
        quaternion: ``(..., 4)`` attitude ``(w, x, y, z)``.
        gravity: gravitational acceleration, m/s^2 (acts along world -z).

    Returns:
        ``(..., 3)`` world acceleration ``thrust * z_body - g e_z`` (drag-free).

    """
    z_body = quaternion_to_rotation(quaternion)[..., :, 2]
    acc = np.asarray(thrust, dtype=float)[..., None] * z_body
    acc[..., 2] -= gravity
    return acc


def _frame_from_heading(z_body: np.ndarray, yaw: np.ndarray) -> tuple[np.ndarray, ...]:
    """Body x, y from body z and yaw; also the helper vectors for the yaw rate."""
    heading = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=-1)
    lateral = np.stack([-np.sin(yaw), np.cos(yaw), np.zeros_like(yaw)], axis=-1)
    y_raw = np.cross(z_body, heading)
    y_norm = np.linalg.norm(y_raw, axis=-1)
    regular = y_norm > _HEADING_EPS
    # Regular convention: y ~ z x heading. Fallback: x ~ lateral x z.
    x_alt_raw = np.cross(lateral, z_body)
    # Never zero where it is used (body z cannot be parallel to both axes).
    x_alt_norm = np.maximum(np.linalg.norm(x_alt_raw, axis=-1), _HEADING_EPS)
    y_body = np.where(regular[..., None], y_raw / np.where(regular, y_norm, 1.0)[..., None], 0.0)
    x_body = np.where(regular[..., None], np.cross(y_body, z_body), x_alt_raw / x_alt_norm[..., None])
    y_body = np.where(regular[..., None], y_body, np.cross(z_body, x_body))
    return x_body, y_body, heading, lateral, regular, y_norm, x_alt_norm


def _yaw_body_rate(frame: tuple[np.ndarray, ...], z_dot: np.ndarray, yaw_rate: np.ndarray) -> np.ndarray:
    """Body rate r from the derivative of the heading construction."""
    x_body, y_body, heading, lateral, regular, y_norm, x_alt_norm = frame
    # Regular: r = [psi_dot (lateral . y) - z_dot . (heading x x)] / |z x heading|.
    r_reg = (yaw_rate * _dot(lateral, y_body) - _dot(z_dot, np.cross(heading, x_body))) / np.where(
        regular, y_norm, 1.0
    )
    # Fallback: r = [psi_dot (heading . x) + y . (lateral x z_dot)] / |lateral x z|.
    r_alt = (yaw_rate * _dot(heading, x_body) + _dot(y_body, np.cross(lateral, z_dot))) / x_alt_norm
    return np.where(regular, r_reg, r_alt)


def flat_to_state(
    acceleration: np.ndarray,
    jerk: np.ndarray,
    yaw: np.ndarray | float = 0.0,
    yaw_rate: np.ndarray | float = 0.0,
    thrust_sign: int = 1,
    velocity: np.ndarray | None = None,
    drag_per_mass: float = 0.0,
    gravity: float = GRAVITY,
) -> FlatState:
    """Thrust, attitude and body rates from the flat outputs.

    The specific force the rotors must supply is
    ``u = a + g e_z + drag_per_mass * v`` (linear isotropic drag, zero by
    default so ``velocity`` may be omitted); ``u_dot = j + drag_per_mass * a``.

    Args:
        acceleration: ``(..., 3)`` world acceleration, m/s^2.
        jerk: ``(..., 3)`` world jerk, m/s^3.
        yaw: heading angle, rad.
        yaw_rate: heading rate, rad/s.
        thrust_sign: +1 for the positive solution (body +z along u), -1 for
            the reversed one (body +z along -u, negative thrust).
        velocity: ``(..., 3)`` world velocity, m/s; needed only with drag.
        drag_per_mass: linear drag coefficient divided by mass, 1/s.
        gravity: gravitational acceleration, m/s^2.

    Returns:
        The :class:`FlatState` for every sample.

    Raises:
        ValueError: on wrong shapes, a sign other than +-1, a missing velocity
            with non-zero drag, or a free-fall sample (``|u| ~ 0``), where the
            attitude is undefined.

    """
    sign = _check_sign(thrust_sign)
    acc = _as_vectors("acceleration", acceleration)
    jrk = _as_vectors("jerk", jerk)
    force = acc + np.array([0.0, 0.0, gravity])
    force_dot = jrk
    if drag_per_mass != 0.0:
        if velocity is None:
            raise ValueError("velocity is required when drag_per_mass != 0")
        vel = _as_vectors("velocity", velocity)
        force = force + drag_per_mass * vel
        force_dot = jrk + drag_per_mass * acc
    magnitude = np.linalg.norm(force, axis=-1)
    if np.any(magnitude < _THRUST_EPS):
        raise ValueError("acceleration: a + g e_z is zero (free fall); attitude undefined")
    direction = force / magnitude[..., None]
    z_body = sign * direction
    # d/dt (u / |u|) = (u_dot - n (n . u_dot)) / |u|, n = u / |u|.
    z_dot = sign * (force_dot - direction * _dot(direction, force_dot)[..., None]) / magnitude[..., None]
    yaw_arr = np.broadcast_to(np.asarray(yaw, dtype=float), magnitude.shape)
    rate_arr = np.broadcast_to(np.asarray(yaw_rate, dtype=float), magnitude.shape)
    frame = _frame_from_heading(z_body, yaw_arr)
    x_body, y_body = frame[0], frame[1]
    rotation = np.stack([x_body, y_body, z_body], axis=-1)
    # z_dot = omega x z = -p y + q x  =>  p = -z_dot . y, q = z_dot . x.
    rates = np.stack(
        [-_dot(z_dot, y_body), _dot(z_dot, x_body), _yaw_body_rate(frame, z_dot, rate_arr)],
        axis=-1,
    )
    return FlatState(
        thrust=sign * magnitude,
        quaternion=rotation_to_quaternion(rotation),
        rotation=rotation,
        body_rates=rates,
    )


def both_solutions(
    acceleration: np.ndarray,
    jerk: np.ndarray,
    yaw: np.ndarray | float = 0.0,
    yaw_rate: np.ndarray | float = 0.0,
    **kwargs: float,
) -> tuple[FlatState, FlatState]:
    """Return the positive-thrust and the reversed-thrust solutions, in that order.

    Args:
        acceleration: ``(..., 3)`` world acceleration, m/s^2.
        jerk: ``(..., 3)`` world jerk, m/s^3.
        yaw: heading, rad.
        yaw_rate: heading rate, rad/s.
        **kwargs: passed to :func:`flat_to_state` (velocity, drag, gravity).

    Returns:
        ``(positive, negative)``.

    """
    positive = flat_to_state(acceleration, jerk, yaw, yaw_rate, thrust_sign=1, **kwargs)
    negative = flat_to_state(acceleration, jerk, yaw, yaw_rate, thrust_sign=-1, **kwargs)
    return positive, negative


def closest_solution(
    acceleration: np.ndarray,
    jerk: np.ndarray,
    current_quaternion: np.ndarray,
    yaw: np.ndarray | float = 0.0,
    yaw_rate: np.ndarray | float = 0.0,
    **kwargs: float,
) -> tuple[FlatState, np.ndarray]:
    """Pick the solution whose attitude is closer to the current one (paper Sec. II-A).

    The rule is :func:`perch_gym.control.thrust_sign`, the one the env's
    controllers use: the solution whose body +z is closer to the current body
    +z (dot >= 0: positive; ties positive). Yaw does not enter, so a large yaw
    error never makes it flip; it never flips needlessly.

    Args:
        acceleration: ``(..., 3)`` desired world acceleration, m/s^2.
        jerk: ``(..., 3)`` desired jerk, m/s^3.
        current_quaternion: ``(..., 4)`` current attitude ``(w, x, y, z)``.
        yaw: desired heading, rad.
        yaw_rate: desired heading rate, rad/s.
        **kwargs: passed to :func:`flat_to_state`.

    Returns:
        ``(state, sign)``: the chosen :class:`FlatState` and the ``(...)``
        integer array of chosen thrust signs (+1 or -1).

    """
    positive, negative = both_solutions(acceleration, jerk, yaw, yaw_rate, **kwargs)
    current = np.asarray(current_quaternion, dtype=float)
    if current.ndim == 0 or current.shape[-1] != 4:
        raise ValueError(f"current_quaternion must have shape (..., 4), got {current.shape}")
    current_axis = quaternion_to_rotation(current)[..., :, 2]
    use_negative = thrust_sign(positive.rotation[..., :, 2], current_axis) < 0

    def pick(pos: np.ndarray, neg: np.ndarray, extra_dims: int) -> np.ndarray:
        mask = use_negative.reshape(use_negative.shape + (1,) * extra_dims)
        return np.where(mask, neg, pos)

    state = FlatState(
        thrust=pick(positive.thrust, negative.thrust, 0),
        quaternion=pick(positive.quaternion, negative.quaternion, 1),
        rotation=pick(positive.rotation, negative.rotation, 2),
        body_rates=pick(positive.body_rates, negative.body_rates, 1),
    )
    return state, np.where(use_negative, -1, 1)
