"""Quadratic body drag in a uniform wind."""

from __future__ import annotations

import math

import numpy as np

from perch_gym._jit import jit


@jit
def drag_force(velocity: np.ndarray, wind: np.ndarray, half_rho_cda: float, out: np.ndarray) -> None:
    """Write ``F = -1/2 rho CdA |v - w| (v - w)`` (N, world frame) into ``out[:3]``."""
    rx = velocity[0] - wind[0]
    ry = velocity[1] - wind[1]
    rz = velocity[2] - wind[2]
    scale = -half_rho_cda * math.sqrt(rx * rx + ry * ry + rz * rz)
    out[0] = scale * rx
    out[1] = scale * ry
    out[2] = scale * rz


def wind_vector(speed_m_s: float, heading_deg: float) -> np.ndarray:
    """Horizontal wind velocity (m/s, world) blowing toward ``heading_deg`` (0 = +x)."""
    heading = math.radians(heading_deg)
    return np.array([speed_m_s * math.cos(heading), speed_m_s * math.sin(heading), 0.0])
