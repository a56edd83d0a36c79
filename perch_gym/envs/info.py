"""The ``info`` of a step: its keys, and the verdict rules both envs share.

The single env builds its dict with :func:`step_info`; the batched env
(:mod:`perch_gym.envs.vector`) stacks the same keys, in :data:`INFO_KEYS` order plus
one ``reward_<term>`` per reward term, and both take the verdict (perched,
perched time, ``is_success``) from :func:`verdict`, on a number or an array.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from perch_gym.sim import QuadSim, kernel

_POSITION, _VELOCITY = kernel.STATE_SLICES["position"], kernel.STATE_SLICES["velocity"]
# Every step's info keys, in order (then reward_<term> for each reward term).
INFO_KEYS = (
    "time_s", "incline_deg", "position", "velocity", "thrust_n", "rotor_speed_rad_s", "proximity_gain",
    "motor_commands", "guard_contacts", "perched", "crashed", "physics_error", "power_w", "energy_j",
    "hover_power_w", "wind_m_s", "perched_time_s", "is_success", "impact_speed_m_s",
)  # fmt: skip


def verdict(perched: Any, crashed: Any, physics_error: Any, perched_time: Any, hold_seconds: float) -> tuple:
    """``(perched, perched_time_s, is_success)`` as the info reports them, for one vehicle or an array.

    A diverged step reports nothing perched and no perched time; success is
    perched without a break for ``hold_seconds``, not crashed, not diverged.
    Plain operators, not NumPy calls: the single env runs this every step on
    scalars, where ``x ^ True`` is ``not x`` as it is for a bool array.
    """
    ok = physics_error ^ True
    perched_time = perched_time * ok
    success = (crashed ^ True) & ok & (perched_time >= hold_seconds - 1e-9)
    return perched & ok, perched_time, success


def step_info(
    sim: QuadSim,
    state: np.ndarray,
    pads: np.ndarray,
    perched: bool,
    crashed: bool,
    terms: dict[str, float],
    perched_time: float,
    hold_seconds: float,
    impact_speed_m_s: float,
    physics_error: bool = False,
) -> dict[str, Any]:
    """The step's info: the vehicle, its contacts and power, the verdict, each reward term."""
    perched, perched_time, success = verdict(perched, crashed, physics_error, perched_time, hold_seconds)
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
        "perched_time_s": float(perched_time),
        "is_success": bool(success),
        "impact_speed_m_s": 0.0 if physics_error else float(impact_speed_m_s),
    }
    for name, value in terms.items():
        info[f"reward_{name}"] = float(value)
    return info
