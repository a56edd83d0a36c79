"""Per-episode traces of a perching episode and the benchmark's metrics computed from them.

A :class:`Trace` holds one row for the reset state and one per control step:
time, plane-frame position and velocity, body +z in the plane frame, power,
cumulative energy, perched, guard pads, crashed and the impact speed, plus
the wall time of each ``predict`` call and the final ``info``.
:func:`episode_metrics` turns it into the numbers the benchmark reports;
every metric is defined in its function's docstring (and the README).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from perch_gym.envs.observation import OBS_SLICES

TILT_START_DEG = 5.0  # body +z this far from its start direction = the tilt has begun
ENERGY_AFTER_PERCH_S = 2.0  # energy is counted from the start to this long after perching
HOLD_WINDOW_S = 2.0  # the holding power is the mean over the episode's last this-many perched seconds
# A mission's perch is lost when the vehicle is off it this long after it was held: the pipeline's
# throttle search blinks off for single 10 ms steps as it lowers the thrust, which is no loss.
LOST_PERCH_S = 0.5


def body_z_in_plane(obs: np.ndarray) -> np.ndarray:
    """Body +z in the plane frame: column 2 of the row-major plane-from-body rotation."""
    return np.asarray(obs[OBS_SLICES["rotation"]], dtype=np.float64)[[2, 5, 8]]


@dataclass
class Trace:
    """What one episode did, row by row (row 0: the reset state)."""

    time_s: list[float] = field(default_factory=list)
    position: list[np.ndarray] = field(default_factory=list)
    velocity: list[np.ndarray] = field(default_factory=list)
    body_z: list[np.ndarray] = field(default_factory=list)
    power_w: list[float] = field(default_factory=list)
    energy_j: list[float] = field(default_factory=list)
    perched: list[bool] = field(default_factory=list)
    pads: list[np.ndarray] = field(default_factory=list)
    crashed: list[bool] = field(default_factory=list)
    impact_speed_m_s: list[float] = field(default_factory=list)
    compute_s: list[float] = field(default_factory=list)  # one per predict call (rows - 1)
    final_info: dict[str, Any] = field(default_factory=dict)

    def record(self, obs: np.ndarray, info: dict[str, Any]) -> None:
        """Append the row of an observation and the ``info`` that came with it."""
        self.time_s.append(float(info["time_s"]))
        self.position.append(np.array(info["position"], dtype=np.float64))
        self.velocity.append(np.array(info["velocity"], dtype=np.float64))
        self.body_z.append(body_z_in_plane(obs))
        self.power_w.append(float(info["power_w"]))
        self.energy_j.append(float(info["energy_j"]))
        self.perched.append(bool(info["perched"]))
        self.pads.append(np.array(info["guard_contacts"], dtype=bool))
        self.crashed.append(bool(info["crashed"]))
        self.impact_speed_m_s.append(float(info.get("impact_speed_m_s", 0.0)))
        self.final_info = info

    def arrays(self) -> dict[str, np.ndarray]:
        """Every per-row series as a numpy array."""
        names = ("time_s", "position", "velocity", "body_z", "power_w", "energy_j", "perched", "pads")
        out = {name: np.asarray(getattr(self, name)) for name in names}
        out["crashed"] = np.asarray(self.crashed, dtype=bool)
        out["impact_speed_m_s"] = np.asarray(self.impact_speed_m_s, dtype=float)
        out["compute_s"] = np.asarray(self.compute_s, dtype=float)
        return out


def angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between unit vectors row by row (or one against many), deg."""
    cos = np.clip(np.sum(np.asarray(a) * np.asarray(b), axis=-1), -1.0, 1.0)
    return np.degrees(np.arccos(cos))


def final_perch_index(perched: np.ndarray) -> int | None:
    """First row of the final uninterrupted perched stretch; None if the episode does not end perched."""
    perched = np.asarray(perched, dtype=bool)
    if perched.size == 0 or not perched[-1]:
        return None
    not_perched = np.flatnonzero(~perched)
    return int(not_perched[-1] + 1) if not_perched.size else 0


def time_to_perch_s(time_s: np.ndarray, perched: np.ndarray) -> float | None:
    """Time of the first row of the final uninterrupted perched stretch (None: not perched at the end)."""
    index = final_perch_index(perched)
    return None if index is None else float(time_s[index])


def tilt_time_s(time_s: np.ndarray, body_z: np.ndarray, perch_tilt_deg: float) -> float | None:
    """Time from the start of the tilt to the target angle.

    Tilt start: the first row where body +z lies more than
    :data:`TILT_START_DEG` from its direction at the reset. Target reached:
    the first row where the angle between body +z and plane +z is at most
    ``perch_tilt_deg`` (the task's perched tilt). The result is 0 when the
    target is reached before any tilt starts (a start that already
    satisfies it), None when it is never reached.
    """
    body_z = np.asarray(body_z, dtype=float)
    reached = np.flatnonzero(angle_deg(body_z, np.array([0.0, 0.0, 1.0])) <= perch_tilt_deg)
    if reached.size == 0:
        return None
    started = np.flatnonzero(angle_deg(body_z, body_z[0]) > TILT_START_DEG)
    if started.size == 0 or started[0] >= reached[0]:
        return 0.0
    return float(time_s[reached[0]] - time_s[started[0]])


def impact_speed_m_s(pads: np.ndarray, impact_speed: np.ndarray) -> float | None:
    """Normal speed toward the board at the first row with any guard pad on it (None: never touched)."""
    touched = np.flatnonzero(np.any(np.asarray(pads, dtype=bool), axis=-1))
    return None if touched.size == 0 else float(impact_speed[touched[0]])


def perched_power_w(
    time_s: np.ndarray, power_w: np.ndarray, perched: np.ndarray, window_s: float = HOLD_WINDOW_S
) -> float | None:
    """Holding power: mean electrical power over the last ``window_s`` of the final perched stretch, W.

    The paper's perch power is the power at the throttle that holds (T_perch),
    not during the push and the search before it; the episode's last
    seconds are that hold. None when the episode does not end perched.
    """
    perch_time = time_to_perch_s(time_s, perched)
    if perch_time is None:
        return None
    time_s = np.asarray(time_s, dtype=float)
    rows = (time_s >= max(perch_time, time_s[-1] - window_s) - 1e-9) & np.asarray(perched, dtype=bool)
    return float(np.mean(np.asarray(power_w, dtype=float)[rows]))


def energy_to_after_perch_j(time_s: np.ndarray, energy_j: np.ndarray, perched: np.ndarray) -> float | None:
    """Energy from the start to :data:`ENERGY_AFTER_PERCH_S` after perching (the final stretch's start), J.

    None when the episode does not end perched or ends sooner than that.
    """
    perch_time = time_to_perch_s(time_s, perched)
    if perch_time is None:
        return None
    later = np.flatnonzero(np.asarray(time_s) >= perch_time + ENERGY_AFTER_PERCH_S - 1e-9)
    return float(energy_j[later[0]]) if later.size else None


def position_rmse_m(position: np.ndarray) -> float:
    """RMS distance of the plane-frame positions from their mean, m: sqrt(mean |p - mean p|^2)."""
    position = np.asarray(position, dtype=float)
    return float(math.sqrt(np.mean(np.sum((position - position.mean(axis=0)) ** 2, axis=1))))


def episode_metrics(trace: Trace, perch_tilt_deg: float) -> dict[str, Any]:
    """The benchmark's per-episode metrics of one :class:`Trace` (None where a metric is undefined)."""
    a = trace.arrays()
    info = trace.final_info
    hover = float(info["hover_power_w"])
    power = perched_power_w(a["time_s"], a["power_w"], a["perched"])
    return {
        "success": bool(info["is_success"]),
        "crashed": bool(info["crashed"]),
        "steps": len(a["compute_s"]),
        "duration_s": float(a["time_s"][-1]),
        "time_to_perch_s": time_to_perch_s(a["time_s"], a["perched"]),
        "tilt_time_s": tilt_time_s(a["time_s"], a["body_z"], perch_tilt_deg),
        "impact_speed_m_s": impact_speed_m_s(a["pads"], a["impact_speed_m_s"]),
        "perched_power_w": power,
        "hover_power_w": hover,
        "power_saving": None if power is None else 1.0 - power / hover,
        "energy_to_perch_plus_2s_j": energy_to_after_perch_j(a["time_s"], a["energy_j"], a["perched"]),
        "compute_ms_per_step": float(1000.0 * np.mean(a["compute_s"])) if a["compute_s"].size else None,
    }


def held_perch_index(time_s: np.ndarray, perched: np.ndarray, hold_s: float) -> int | None:
    """The first row at which the vehicle has been perched without a break for ``hold_s``; None if never."""
    time_s, perched = np.asarray(time_s, dtype=float), np.asarray(perched, dtype=bool)
    start = None
    for row, on in enumerate(perched):
        if not on:
            start = None
            continue
        start = row if start is None else start
        if time_s[row] - time_s[start] >= hold_s - 1e-9:
            return row
    return None


def longest_time_off(time_s: np.ndarray, perched: np.ndarray, start: int) -> float:
    """From row ``start`` on, the longest stretch off the perch, s (its first row off to the next row on)."""
    time_s, perched = np.asarray(time_s, dtype=float), np.asarray(perched, dtype=bool)
    longest, off_since = 0.0, None
    for row in range(start, len(perched)):
        if not perched[row] and off_since is None:
            off_since = time_s[row]
        elif perched[row] and off_since is not None:
            longest, off_since = max(longest, time_s[row] - off_since), None
    if off_since is not None:
        longest = max(longest, time_s[-1] - off_since)
    return float(longest)


def mission_metrics(trace: Trace, perch_tilt_deg: float, hold_s: float) -> dict[str, Any]:
    """A mission episode's metrics: the nominal ones, and whether the mission was flown.

    The mission is to perch and stay perched to the episode's end (its
    ``T`` seconds): ``success`` is the env's verdict at the end (perched and
    still) with the perch not lost once held for ``hold_s``: off it no longer
    than :data:`LOST_PERCH_S` at a time, so a bounce at touchdown or a blink
    while the throttle steps down counts, a slip off the board does not.
    ``mission_energy_j`` is the energy from the start to the end of a flown
    mission; a failed one's energy (to its end, a crash's or T) is
    ``failed_energy_j`` instead.
    """
    result = episode_metrics(trace, perch_tilt_deg)
    a = trace.arrays()
    held = held_perch_index(a["time_s"], a["perched"], hold_s)
    kept = held is not None and longest_time_off(a["time_s"], a["perched"], held) <= LOST_PERCH_S + 1e-9
    flown = result["success"] and kept
    energy = float(a["energy_j"][-1])
    result["success"] = flown
    result["mission_energy_j"] = energy if flown else None
    result["failed_energy_j"] = None if flown else energy
    return result


def decimated_path(trace: Trace, every: int = 5) -> dict[str, list[float]]:
    """Plane-frame y/z path and time every ``every`` rows (for the trajectory figure)."""
    a = trace.arrays()
    rows = slice(None, None, every)
    return {
        "time_s": a["time_s"][rows].round(4).tolist(),
        "y_m": a["position"][rows, 1].round(5).tolist(),
        "z_m": a["position"][rows, 2].round(5).tolist(),
    }
