"""The ``info`` dict of one step of the single env (the batched env's has the same keys, stacked)."""

from __future__ import annotations

from typing import Any

import numpy as np

from perch_gym import kernel
from perch_gym.sim import QuadSim

_POSITION, _VELOCITY = kernel.STATE_SLICES["position"], kernel.STATE_SLICES["velocity"]


def step_info(
    sim: QuadSim,
    state: np.ndarray,
    pads: np.ndarray,
    perched: bool,
    crashed: bool,
    terms: dict[str, float],
    perched_time: float,
    hold_seconds: float,
    physics_error: bool = False,
) -> dict[str, Any]:
    """The step's info: the vehicle, its contacts and power, the verdict, each reward term."""
    info = {
        "time_s": sim.time_s,
        "incline_deg": sim.incline_deg,
        "position": state[_POSITION].copy(),
        "velocity": state[_VELOCITY].copy(),
        "thrust_n": sim.thrust_n(),
        "rotor_speed_rad_s": sim.rotor_speed(),
        "proximity_gain": sim.proximity_gain(),
        "motor_commands": sim.motor_commands(),
        "guard_contacts": np.asarray(pads, dtype=bool).copy(),
        "perched": bool(perched),
        "crashed": bool(crashed),
        "physics_error": bool(physics_error),
        "power_w": sim.power_w(),
        "energy_j": sim.energy_j,
        "hover_power_w": sim.hover_power_w,
        "wind_m_s": sim.wind_m_s(),
        "perched_time_s": perched_time if not physics_error else 0.0,
        "is_success": bool(not crashed and not physics_error and perched_time >= hold_seconds - 1e-9),
    }
    for name, value in terms.items():
        info[f"reward_{name}"] = float(value)
    return info
