"""The perching task: its settings, its rules (crashed, perched), its reward terms, its start.

Rules and reward terms are small compiled functions of the plane-frame state
and the step's contacts, so the single env and a batched env call the very
same code. ``PerchEnv`` weights each term by :meth:`TaskConfig.reward_weights`,
reports every weighted term in ``info["reward_<term>"]`` and returns their sum.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from perch_gym.sim.kernel import STATE_COS_TILT, STATE_POSITION, STATE_VELOCITY
from perch_gym.util.jit import jit, records
from perch_gym.util.validation import check_real

REWARD_TERMS = ("progress", "alignment", "contact", "perched", "power", "crash")


@dataclass(frozen=True)
class TaskConfig:
    """Everything about the task that is not the vehicle (kwargs override fields)."""

    physics_dt: float = 0.002  # s, 500 Hz physics
    control_dt: float = 0.01  # s, 100 Hz control
    start_distance: float = 1.0  # m, hover start from the plane centre along plane -z
    reset_noise_scale: float = 1.0  # multiplies the nominal start noise below
    start_attitude: float = 0.0  # 0 level hover .. 1 the perched attitude (body +z along plane +z)
    start_position_noise_m: float = 0.03  # per axis, uniform +-
    start_velocity_noise_m_s: float = 0.03
    start_tilt_noise_rad: float = 0.03
    start_rate_noise_rad_s: float = 0.03
    max_episode_seconds: float = 15.0  # s: perch (~3 s), throttle search (~6 s), >= 2 s held
    hold_seconds: float = 2.0  # s perched without a break at the end = success
    perch_tilt_deg: float = 10.0  # max angle between body +z and plane +z when perched
    perch_speed_m_s: float = 0.1  # max plane-frame speed when perched
    crash_impact_speed_m_s: float = 1.5  # normal speed at first touch above this = crash
    flight_radius_m: float = 3.0  # leaving this ball around the plane centre = crash
    alignment_length_m: float = 0.3  # distance scale of the alignment reward
    # Reward weights (per unit of each term; see the term functions).
    w_progress: float = 2.0
    w_alignment: float = 0.5
    w_contact: float = 0.5
    w_perched: float = 2.0
    w_power: float = 1.0
    w_crash: float = 20.0

    def reward_weights(self) -> dict[str, float]:
        """The weight of each reward term, keyed by :data:`REWARD_TERMS` (fields ``w_<term>``)."""
        return {term: getattr(self, f"w_{term}") for term in REWARD_TERMS}


# Allowed range of every TaskConfig field (inclusive), checked on override.
_RANGES: dict[str, tuple[float, float]] = {
    "physics_dt": (1e-4, 0.01),
    "control_dt": (1e-4, 0.1),
    "start_distance": (0.0, 2.5),  # the least accepted: PerchEnv.min_start_distance (placement check)
    "reset_noise_scale": (0.0, 10.0),
    "start_attitude": (0.0, 1.0),
    "start_position_noise_m": (0.0, 0.05),
    "start_velocity_noise_m_s": (0.0, 0.1),
    "start_tilt_noise_rad": (0.0, 0.1),
    "start_rate_noise_rad_s": (0.0, 0.1),
    "max_episode_seconds": (0.1, 600.0),
    "hold_seconds": (0.0, 60.0),
    "perch_tilt_deg": (0.0, 90.0),
    "perch_speed_m_s": (0.0, 5.0),
    "crash_impact_speed_m_s": (0.0, 20.0),
    "flight_radius_m": (0.5, 10.0),
    "alignment_length_m": (0.01, 10.0),
    "w_progress": (0.0, 1000.0),
    "w_alignment": (0.0, 1000.0),
    "w_contact": (0.0, 1000.0),
    "w_perched": (0.0, 1000.0),
    "w_power": (0.0, 1000.0),
    "w_crash": (0.0, 1000.0),
}

# Bound of each unweighted term per step, in units of the control period dt
# (crash: absolute). Progress is bounded by the observation's speed limit
# (30 m/s); power by POWER_COST_CAP hovers' worth of energy. The reward of a
# step therefore lies within sum(w * bound) whatever the vehicle does.
MAX_PROGRESS_SPEED_M_S = 30.0
POWER_COST_CAP = 10.0


def term_bounds(dt: float) -> dict[str, tuple[float, float]]:
    """(low, high) of each unweighted reward term for one step of length ``dt``."""
    progress = MAX_PROGRESS_SPEED_M_S * dt
    return {
        "progress": (-progress, progress),
        "alignment": (0.0, dt),
        "contact": (0.0, dt),
        "perched": (0.0, dt),
        "power": (-POWER_COST_CAP * dt, 0.0),
        "crash": (-1.0, 0.0),
    }


def check_task_value(name: str, value: float) -> float:
    """Validate one TaskConfig override; raise ValueError naming the allowed range."""
    return check_real(name, value, *_RANGES[name])


@jit
def reward_progress(distance_before: float, distance_now: float, dt: float) -> float:
    """Potential-based: metres gained toward the perch point this step (bounded, see term_bounds)."""
    limit = MAX_PROGRESS_SPEED_M_S * dt
    return min(max(distance_before - distance_now, -limit), limit)


@jit
def reward_alignment(cos_tilt: float, distance_to_surface: float, length: float, dt: float) -> float:
    """Body +z along plane +z, counted more the closer the surface (per second)."""
    return max(cos_tilt, 0.0) * math.exp(-max(distance_to_surface, 0.0) / length) * dt


@jit
def reward_contact(pads_on_board: np.ndarray, dt: float) -> float:
    """Fraction of guard pads on the board (per second)."""
    return float(np.count_nonzero(pads_on_board)) / 4.0 * dt


@jit
def reward_perched(perched: bool, dt: float) -> float:
    """Time spent perched (s)."""
    return dt if perched else 0.0


@jit
def cost_power(energy_j: float, hover_power_w: float, dt: float) -> float:
    """Energy drawn this step, in seconds of free-air hover (negative): perching that saves power pays.

    Capped at ``POWER_COST_CAP`` hovers' worth per step.
    """
    return -min(energy_j / hover_power_w, POWER_COST_CAP * dt)


@jit
def cost_crash(crashed: bool) -> float:
    """One-off penalty on a crash or physics error."""
    return -1.0 if crashed else 0.0


@jit
def is_crashed(
    body_contact: bool,
    pad_elsewhere: bool,
    impact_speed: float,
    distance_from_centre: float,
    height_m: float,
    crash_impact_speed: float,
    flight_radius: float,
) -> bool:
    """Crash: a body contact, a pad on anything but the board, a hard first touch, or out of the ball.

    A duct rim on the board is a guard contact, not a body contact
    (:mod:`perch_gym.physics.contact`).

    ``height_m`` is the centre of mass above the floor; below -0.5 m (through
    the floor) counts as out.
    """
    hard_impact = impact_speed > crash_impact_speed
    outside = distance_from_centre > flight_radius or height_m < -0.5
    return body_contact or pad_elsewhere or hard_impact or outside


@jit
def is_perched(
    pads_on_board: np.ndarray,
    pad_elsewhere: bool,
    body_contact: bool,
    cos_tilt: float,
    speed: float,
    perch_cos_tilt: float,
    perch_speed: float,
) -> bool:
    """Perched: all four pads on the board and nothing else, top side to the board, (nearly) still."""
    return bool(
        pads_on_board.all()
        and not pad_elsewhere
        and not body_contact
        and cos_tilt >= perch_cos_tilt
        and speed < perch_speed
    )


@jit
def perch_distance(position: np.ndarray, pad_height: float) -> float:
    """Distance (m) from the centre of mass to where it sits when perched at the board centre."""
    x, y, z = float(position[0]), float(position[1]), float(position[2]) + pad_height
    return math.sqrt(x * x + y * y + z * z)


# The task's rules and weights as one record, read by compiled code (:func:`evaluate_step`).
TASK_RULES = np.dtype(
    [
        ("control_dt", "f8"),
        ("crash_impact_speed", "f8"),
        ("flight_radius", "f8"),
        ("perch_cos_tilt", "f8"),
        ("perch_speed", "f8"),
        ("alignment_length", "f8"),
        ("max_steps", "i8"),
        ("weights", "f8", (len(REWARD_TERMS),)),  # in REWARD_TERMS order
    ]
)
# What :func:`evaluate_step` carries from one step to the next, per vehicle.
PROGRESS_DISTANCE, PERCHED_TIME, STEPS = 0, 1, 2
PROGRESS_SIZE = 3
_W_PROGRESS, _W_ALIGNMENT, _W_CONTACT, _W_PERCHED, _W_POWER, _W_CRASH = range(len(REWARD_TERMS))


def make_config(**overrides: Any) -> TaskConfig:
    """The default :class:`TaskConfig` with ``overrides``, each checked; ValueError naming a bad one."""
    from perch_gym.sim import compute_n_substeps

    fields = {f.name for f in dataclasses.fields(TaskConfig)}
    unknown = sorted(set(overrides) - fields)
    if unknown:
        raise ValueError(f"unknown argument(s) {unknown}; task fields: {sorted(fields)}")
    checked = {k: check_task_value(k, v) for k, v in overrides.items()}
    config = dataclasses.replace(TaskConfig(), **checked)
    compute_n_substeps(config.control_dt, config.physics_dt)  # raises on a bad pair
    return config


def make_rules(config: TaskConfig) -> np.ndarray:
    """The (1,)-shaped :data:`TASK_RULES` record of a task configuration."""
    rules = records(1, TASK_RULES)
    r = rules[0]
    r["control_dt"] = config.control_dt
    r["crash_impact_speed"] = config.crash_impact_speed_m_s
    r["flight_radius"] = config.flight_radius_m
    r["perch_cos_tilt"] = math.cos(math.radians(config.perch_tilt_deg))
    r["perch_speed"] = config.perch_speed_m_s
    r["alignment_length"] = config.alignment_length_m
    r["max_steps"] = int(round(config.max_episode_seconds / config.control_dt))
    r["weights"] = [config.reward_weights()[t] for t in REWARD_TERMS]
    return rules


@jit
def evaluate_step(
    rules,
    state,
    pads,
    pad_elsewhere,
    body_contact,
    impact_speed,
    height_m,
    pad_height,
    energy_j,
    hover_power_w,
    progress,
    terms,
):  # noqa: D417 - arguments as in PerchEnv._task_step
    """The task's verdict on one control step: crashed, perched, truncated, and the weighted terms.

    ``state`` is the kernel's plane-frame state after the step, ``pads`` its
    pads on the board (1/0 floats, or booleans), ``progress`` (:data:`PROGRESS_SIZE`) the per-vehicle
    record updated in place, ``terms`` receives each weighted reward term in
    :data:`REWARD_TERMS` order. Returns ``(crashed, perched, truncated, reward)``.
    """
    r = rules[0]
    dt = r.control_dt
    px, py, pz = state[STATE_POSITION], state[STATE_POSITION + 1], state[STATE_POSITION + 2]
    vx, vy, vz = state[STATE_VELOCITY], state[STATE_VELOCITY + 1], state[STATE_VELOCITY + 2]
    from_centre = math.sqrt(px * px + py * py + pz * pz)
    speed = math.sqrt(vx * vx + vy * vy + vz * vz)
    cos_tilt = state[STATE_COS_TILT]
    crashed = is_crashed(
        body_contact,
        pad_elsewhere,
        impact_speed,
        from_centre,
        height_m,
        r.crash_impact_speed,
        r.flight_radius,
    )
    perched = is_perched(
        pads > 0.5, pad_elsewhere, body_contact, cos_tilt, speed, r.perch_cos_tilt, r.perch_speed
    )
    progress[PERCHED_TIME] = progress[PERCHED_TIME] + dt if perched else 0.0
    progress[STEPS] += 1.0
    distance = perch_distance(state[STATE_POSITION : STATE_POSITION + 3], pad_height)
    w = r.weights
    terms[_W_PROGRESS] = w[_W_PROGRESS] * reward_progress(progress[PROGRESS_DISTANCE], distance, dt)
    terms[_W_ALIGNMENT] = w[_W_ALIGNMENT] * reward_alignment(
        cos_tilt, -pz - pad_height, r.alignment_length, dt
    )
    terms[_W_CONTACT] = w[_W_CONTACT] * reward_contact(pads > 0.5, dt)
    terms[_W_PERCHED] = w[_W_PERCHED] * reward_perched(perched, dt)
    terms[_W_POWER] = w[_W_POWER] * cost_power(energy_j, hover_power_w, dt)
    terms[_W_CRASH] = w[_W_CRASH] * cost_crash(crashed)
    progress[PROGRESS_DISTANCE] = distance
    reward = 0.0
    for k in range(terms.shape[0]):
        reward += terms[k]
    truncated = progress[STEPS] >= r.max_steps and not crashed
    return crashed, perched, truncated, reward


@jit
def physics_error_step(rules, state, terms):  # noqa: D417 - arrays as in evaluate_step
    """The one rule for a step whose simulation diverged: the crash penalty and nothing else.

    The env ends the episode (terminated) and keeps the last good observation;
    here ``state``'s non-finite entries become 0 (NaN/inf never leaves the
    env) and ``terms`` holds only the weighted crash term. Returns the reward.
    """
    for k in range(state.shape[0]):
        if not np.isfinite(state[k]):
            state[k] = 0.0
    for k in range(terms.shape[0]):
        terms[k] = 0.0
    terms[_W_CRASH] = rules[0].weights[_W_CRASH] * cost_crash(True)
    return terms[_W_CRASH]


def start_quaternion(yaw: float, tilt: np.ndarray, toward_plane_rad: float = 0.0) -> np.ndarray:
    """Start attitude (w, x, y, z): yaw about world z, a pitch toward the plane, then a small ``tilt``.

    ``toward_plane_rad`` turns the body about its x axis (plane x) by minus
    that angle, as :func:`perch_gym.sim.frames.plane_rotation` turns the plane: at
    the plane's incline the body frame is the plane frame, the perched attitude.
    """
    q_yaw = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    if toward_plane_rad != 0.0:
        q_toward = np.array([math.cos(toward_plane_rad / 2), -math.sin(toward_plane_rad / 2), 0.0, 0.0])
        turned = np.empty(4)
        mujoco.mju_mulQuat(turned, q_yaw, q_toward)
        q_yaw = turned
    q_tilt = np.empty(4)
    mujoco.mju_axisAngle2Quat(
        q_tilt, np.array([tilt[0], tilt[1], 0.0]) / (np.linalg.norm(tilt) or 1.0), float(np.linalg.norm(tilt))
    )
    q = np.empty(4)
    mujoco.mju_mulQuat(q, q_yaw, q_tilt)
    return q
