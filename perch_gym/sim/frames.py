"""The plane frame (docs/environments.md, "Frames"): its rotation, world up in it, its quaternion.

And :func:`rotate_about`, a vector turned about an axis (the pipeline's flip, the attitude action).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np


def plane_rotation(incline_deg: float, yaw_deg: float = 0.0) -> np.ndarray:
    """World-from-plane rotation ``Rz(yaw) @ Rx(-incline)``.

    Columns: plane x (horizontal, world x at yaw 0), plane y (down the slope:
    gravity's component along it is +g sin(incline)), plane z (from the free
    side into the surface: world up at 0 deg, horizontal at 90, down at 180).
    """
    a, y = math.radians(incline_deg), math.radians(yaw_deg)
    rot_x = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(a), math.sin(a)], [0.0, -math.sin(a), math.cos(a)]])
    rot_z = np.array([[math.cos(y), -math.sin(y), 0.0], [math.sin(y), math.cos(y), 0.0], [0.0, 0.0, 1.0]])
    return rot_z @ rot_x


def up_in_plane(incline_deg: float) -> np.ndarray:
    """World up expressed in the plane frame (independent of yaw): (0, -sin a, cos a)."""
    a = math.radians(incline_deg)
    return up_in_plane_from(math.sin(a), math.cos(a))


def up_in_plane_from(sin_incline: float, cos_incline: float) -> np.ndarray:
    """:func:`up_in_plane` from the incline's sine and cosine (the observation carries those)."""
    return np.array([0.0, -sin_incline, cos_incline])


def plane_quaternion(plane_rot: np.ndarray) -> np.ndarray:
    """Quaternion ``(w, x, y, z)`` of a world-from-plane rotation (MuJoCo's ``mju_mat2Quat``).

    It is the board's orientation, and the perched attitude of the vehicle
    (body +z along plane +z, nose along plane x).
    """
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(plane_rot, dtype=np.float64).reshape(9))
    return quat


def rotate_about(vector: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues: ``vector`` turned by ``angle`` (rad) about the unit ``axis``."""
    c, s = math.cos(angle), math.sin(angle)
    return vector * c + np.cross(axis, vector) * s + axis * float(axis @ vector) * (1.0 - c)
