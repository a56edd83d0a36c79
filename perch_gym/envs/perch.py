"""PerchEnv: perch the quadrotor on a plane of any incline by the ceiling effect."""

from __future__ import annotations

import dataclasses
import math
import os
import sys
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from perch_gym import control
from perch_gym._jit import jit
from perch_gym.envs import task
from perch_gym.envs.task import REWARD_TERMS, TaskConfig
from perch_gym.params import RandomizationRanges, VehicleParams, apply_overrides, check_override
from perch_gym.physics.wind import wind_vector
from perch_gym.sim import QuadSim, compute_n_substeps
from perch_gym.validation import check_number, check_vector3

# Observation layout: name -> slice (all float32, plane frame unless stated).
OBS_SLICES: dict[str, slice] = {
    "position": slice(0, 3),  # m, vehicle centre of mass from the plane centre
    "velocity": slice(3, 6),  # m/s
    "rotation": slice(6, 15),  # plane-from-body rotation matrix, row-major
    "body_rates": slice(15, 18),  # rad/s, body frame
    "rotor_speed": slice(18, 22),  # signed speed / max speed
    "guard_contacts": slice(22, 26),  # 1 if that guard pad touches the board
    "incline": slice(26, 28),  # sin, cos of the incline
    "previous_action": slice(28, 32),
}
OBS_SIZE = 32
_OBS_LIMITS = np.array(
    [5.0] * 3 + [30.0] * 3 + [1.0] * 9 + [50.0] * 3 + [1.0] * 4 + [1.0] * 4 + [1.0] * 2 + [1.0] * 4,
    dtype=np.float32,
)


class PerchEnv(gym.Env):
    """Perch a bidirectional-thrust quadrotor on a 1.2 m board at any incline.

    ## Description
    The quadrotor of Zou et al. (HKU), 1.131 kg, hovers ``start_distance``
    from the centre of a target board whose incline runs from 0 deg (ceiling)
    through 90 deg (wall) to 180 deg (ground). It must turn its top side to the
    board and perch on its four guard pads, then hold with as little power as
    the ceiling effect allows. Physics at 500 Hz (rotor lag, 3D-mode ESC with
    reversal dead time, per-rotor ceiling/ground effect from ray casts, drag,
    electrical power), control at 100 Hz.

    ## Action Space
    ``Box(-1, 1, (4,), float32)``; values outside are clipped, NaN/inf raise.
    - ``rates``: [collective thrust (-1 full reverse .. +1 full forward),
      body rates p, q, r (x ``ControllerGains.max_rate_rad_s``)].
    - ``attitude``: [collective, roll, pitch relative to the plane (paper eq. 2;
      0 = perched attitude; x pi and pi/2), yaw rate].
    - ``motors``: four motor commands (3D mode; sign = spin direction).

    ## Observation Space
    ``Box(32,) float32``, plane frame (origin at the board centre, +z into the
    board, +y down the slope): see ``OBS_SLICES``: position (3, m), velocity
    (3, m/s), plane-from-body rotation (9, row-major), body rates (3, rad/s),
    rotor speed / max (4), guard contacts (4), sin/cos incline (2), previous
    action (4). Clipped to the space's bounds; never NaN.

    ## Rewards
    Sum of weighted terms (``TaskConfig.w_*``), each in ``info["reward_<t>"]``:
    progress (metres gained toward the perch point), alignment (body +z along
    plane +z near the board), contact (pads on the board), perched (time
    perched), power (energy in seconds of hover, negative), crash (-1 once).

    ## Starting State
    Hovering level, nose along plane x, rotors at hover speed, at
    ``start_distance`` along the plane's -z from its centre, with uniform noise
    (``TaskConfig.start_*_noise``, times ``reset_noise_scale``).

    ## Episode End
    ``terminated``: crash (any vehicle geom but a pad touching anything, a
    normal impact above ``crash_impact_speed_m_s``, leaving the flight ball) or
    a diverging simulation (``info["physics_error"]``). ``truncated``: after
    ``max_episode_seconds``. ``info["is_success"]``: perched without a break
    for the last ``hold_seconds``.

    ## Arguments
    See ``__init__``; task fields default to :class:`TaskConfig`, vehicle
    fields to ``perch_gym.params``.

    ## Version History
    - v0: initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 50}

    def __init__(
        self,
        incline_deg: float | tuple[float, float] = (0.0, 180.0),
        plane_yaw_deg: float = 0.0,
        plane_offset: tuple[float, float, float] = (0.0, 0.0, 0.0),
        action_type: str = "rates",
        ceiling_effect: bool = True,
        ground_effect: bool = True,
        wind_speed: float = 0.0,
        wind_dir_deg: float = 0.0,
        randomize: bool = False,
        vehicle: dict[str, float] | None = None,
        start_distance: float = TaskConfig.start_distance,
        reset_noise_scale: float = TaskConfig.reset_noise_scale,
        render_mode: str | None = None,
        width: int = 640,
        height: int = 480,
        max_episode_seconds: float = TaskConfig.max_episode_seconds,
        **task_overrides: Any,
    ) -> None:
        self._incline_range = _check_incline(incline_deg)
        self.plane_yaw_deg = check_number("plane_yaw_deg", plane_yaw_deg, -360.0, 360.0)
        self.plane_offset = check_vector3("plane_offset", plane_offset, 2.0)
        if action_type not in control.ACTION_TYPES:
            raise ValueError(f"action_type must be one of {control.ACTION_TYPES}, got {action_type!r}")
        self.action_type = action_type
        self._action_index = control.ACTION_TYPES.index(action_type)
        wind_speed = check_number("wind_speed", wind_speed, 0.0, 20.0)
        wind_dir_deg = check_number("wind_dir_deg", wind_dir_deg, -360.0, 360.0)
        self.randomize = bool(randomize)
        self.vehicle = dict(vehicle or {})
        self._nominal_params = apply_overrides(VehicleParams(), self.vehicle)
        self._mass_override = (
            check_override("mass_kg", self.vehicle["mass_kg"]) if "mass_kg" in self.vehicle else None
        )
        self.config = self._make_config(
            start_distance=start_distance,
            reset_noise_scale=reset_noise_scale,
            max_episode_seconds=max_episode_seconds,
            **task_overrides,
        )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None")
        self.render_mode = render_mode
        self.width = int(check_number("width", width, 16, 4096))
        self.height = int(check_number("height", height, 16, 4096))
        self.ranges = RandomizationRanges()

        self.sim = QuadSim(
            self._nominal_params,
            physics_dt=self.config.physics_dt,
            control_dt=self.config.control_dt,
            ceiling_effect=ceiling_effect,
            ground_effect=ground_effect,
            mass_kg=self._mass_override,
        )
        self.sim.set_wind(wind_vector(wind_speed, wind_dir_deg))
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
        self.observation_space = gym.spaces.Box(-_OBS_LIMITS, _OBS_LIMITS, dtype=np.float32)
        self._renderer: mujoco.Renderer | None = None
        self._viewer = None
        self._warned_no_display = False
        self._previous_action = np.zeros(4, dtype=np.float32)
        self._last_obs = np.zeros(OBS_SIZE, dtype=np.float32)
        self._max_steps = int(round(self.config.max_episode_seconds / self.config.control_dt))
        self._perch_cos_tilt = math.cos(math.radians(self.config.perch_tilt_deg))

    @staticmethod
    def _make_config(**overrides: Any) -> TaskConfig:
        fields = {f.name for f in dataclasses.fields(TaskConfig)}
        unknown = sorted(set(overrides) - fields)
        if unknown:
            raise ValueError(f"unknown argument(s) {unknown}; task fields: {sorted(fields)}")
        checked = {k: task.check_task_value(k, v) for k, v in overrides.items()}
        config = dataclasses.replace(TaskConfig(), **checked)
        compute_n_substeps(config.control_dt, config.physics_dt)  # raises on a bad pair
        return config

    # ------------------------------------------------------------------ reset
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode hovering in front of a freshly posed board."""
        super().reset(seed=seed)
        rng, cfg = self.np_random, self.config
        lo, hi = self._incline_range
        incline = float(rng.uniform(lo, hi)) if hi > lo else lo
        yaw, offset = self.plane_yaw_deg, self.plane_offset.copy()
        if self.randomize:
            yaw = float(rng.uniform(*self.ranges.plane_yaw_deg))
            offset = offset + rng.uniform(-1.0, 1.0, 3) * self.ranges.plane_offset_m
            offset[2] = abs(offset[2]) if incline > 120.0 else offset[2]
            self._randomize_vehicle(rng)
        self.sim.set_plane(incline, yaw, offset)
        noise = cfg.reset_noise_scale
        start_extra = self.ranges.start_position_m if self.randomize else 0.0
        vel_extra = self.ranges.start_velocity_m_s if self.randomize else 0.0
        plane_z = self.sim.plane_rot[:, 2]
        position = self.sim.plane_centre - cfg.start_distance * plane_z
        position += rng.uniform(-1, 1, 3) * (cfg.start_position_noise_m * noise + start_extra)
        velocity = rng.uniform(-1, 1, 3) * (cfg.start_velocity_noise_m_s * noise + vel_extra)
        tilt = rng.uniform(-1, 1, 2) * cfg.start_tilt_noise_rad * noise
        rates = rng.uniform(-1, 1, 3) * cfg.start_rate_noise_rad_s * noise
        quat = _quat_from_yaw_tilt(math.radians(yaw), tilt)
        self.sim.reset(position, quat, velocity, rates)
        self._previous_action[:] = 0.0
        self._steps = 0
        self._perched_time = 0.0
        self._was_touching = False
        state = self.sim.plane_state_vector()
        self._distance = _perch_distance(state[0:3], self.sim.pad_height_m)
        obs = self._observation(state, np.zeros(4, dtype=bool))
        info = self._info(state, np.zeros(4, dtype=bool), False, False, dict.fromkeys(REWARD_TERMS, 0.0))
        return obs, info

    def _randomize_vehicle(self, rng: np.random.Generator) -> None:
        r, base = self.ranges, self._nominal_params
        params = dataclasses.replace(
            base,
            rotor=dataclasses.replace(
                base.rotor,
                thrust_coeff=base.rotor.thrust_coeff * rng.uniform(*r.thrust_coeff_scale),
                motor_time_constant_s=base.rotor.motor_time_constant_s
                * rng.uniform(*r.motor_time_constant_scale),
            ),
            proximity=dataclasses.replace(base.proximity, ceiling_a0=rng.uniform(*r.ceiling_a0)),
            contact=dataclasses.replace(base.contact, pad_friction=rng.uniform(*r.pad_friction)),
        )
        nominal_mass = self._mass_override or self.sim._nominal_mass
        self.sim.set_params(
            params,
            mass_kg=nominal_mass * rng.uniform(*r.mass_scale),
            inertia_scale=rng.uniform(*r.inertia_scale),
        )

    # ------------------------------------------------------------------- step
    def step(self, action: np.ndarray):
        """Apply one 100 Hz action; see the class docstring for what comes back."""
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (4,):
            raise ValueError(f"action must have shape (4,), got {action.shape}")
        clipped = np.empty(4)
        if not _clip_finite(action, clipped):
            raise ValueError(f"action must be finite (no NaN/inf), got {action}")
        action = clipped
        physics_error = self.sim.step(action, self._action_index)
        self._previous_action[:] = action
        self._steps += 1
        cfg = self.config
        if physics_error:
            terms = dict.fromkeys(REWARD_TERMS, 0.0)
            terms["crash"] = cfg.w_crash * task.cost_crash(True)
            state = self.sim.plane_state_vector()
            info = self._info(
                np.nan_to_num(state), np.zeros(4, dtype=bool), False, True, terms, physics_error=True
            )
            return self._last_obs.copy(), float(terms["crash"]), True, False, info

        contacts = self.sim.contacts()
        state = self.sim.plane_state_vector()
        position, velocity = state[0:3], state[3:6]
        touching = bool(contacts.pads_on_board.any())
        hard_impact = touching and not self._was_touching and velocity[2] > cfg.crash_impact_speed_m_s
        self._was_touching = touching
        outside = _norm(position) > cfg.flight_radius_m or self.sim.data.qpos[2] < -0.5
        crashed = bool(contacts.body_contact or hard_impact or outside)
        cos_tilt = float(state[14])  # rotation[2, 2]: body +z along plane +z
        perched = bool(
            contacts.pads_on_board.all()
            and not contacts.pad_elsewhere
            and not contacts.body_contact
            and cos_tilt >= self._perch_cos_tilt
            and _norm(velocity) < cfg.perch_speed_m_s
        )
        self._perched_time = self._perched_time + cfg.control_dt if perched else 0.0

        distance = _perch_distance(position, self.sim.pad_height_m)
        dt = cfg.control_dt
        terms = {
            "progress": cfg.w_progress * task.reward_progress(self._distance, distance),
            "alignment": cfg.w_alignment
            * task.reward_alignment(
                cos_tilt, -position[2] - self.sim.pad_height_m, cfg.alignment_length_m, dt
            ),
            "contact": cfg.w_contact * task.reward_contact(contacts.pads_on_board, dt),
            "perched": cfg.w_perched * task.reward_perched(perched, dt),
            "power": cfg.w_power * task.cost_power(self.sim.power_w(), self.sim.hover_power_w, dt),
            "crash": cfg.w_crash * task.cost_crash(crashed),
        }
        self._distance = distance
        reward = float(sum(terms.values()))
        truncated = self._steps >= self._max_steps and not crashed
        obs = self._observation(state, contacts.pads_on_board)
        info = self._info(state, contacts.pads_on_board, perched, crashed, terms)
        if self.render_mode == "human":
            self.render()
        return obs, reward, crashed, truncated, info

    def _observation(self, state: np.ndarray, pads: np.ndarray) -> np.ndarray:
        obs = np.empty(OBS_SIZE, dtype=np.float32)
        _fill_observation(
            state,
            self.sim.rotor_state[0],
            self.sim.params.rotor.max_speed_rad_s,
            pads,
            math.radians(self.sim.incline_deg),
            self._previous_action,
            _OBS_LIMITS,
            obs,
        )
        self._last_obs = obs
        return obs.copy()

    def _info(self, state, pads, perched, crashed, terms, physics_error=False) -> dict[str, Any]:
        sim = self.sim
        info = {
            "time_s": sim.time_s,
            "incline_deg": sim.incline_deg,
            "position": state[0:3].copy(),
            "velocity": state[3:6].copy(),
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
            "perched_time_s": self._perched_time if not physics_error else 0.0,
            "is_success": bool(
                not crashed and not physics_error and self._perched_time >= self.config.hold_seconds - 1e-9
            ),
        }
        for name, value in terms.items():
            info[f"reward_{name}"] = float(value)
        return info

    # ---------------------------------------------------------------- render
    def render(self) -> np.ndarray | None:
        """Render the scene with a camera that frames the vehicle and the board."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode= to make().")
            return None
        if self.render_mode == "human":
            return self._render_human()
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.sim.model, self.height, self.width)
            self._scene_option = mujoco.MjvOption()
            self._scene_option.flags[mujoco.mjtVisFlag.mjVIS_RANGEFINDER] = False  # hide the proximity rays
        if self.render_mode == "depth_array":
            self._renderer.enable_depth_rendering()
        else:
            self._renderer.disable_depth_rendering()
        self._renderer.update_scene(self.sim.data, camera=self._camera(), scene_option=self._scene_option)
        return self._renderer.render().copy()

    def _camera(self) -> mujoco.MjvCamera:
        camera = mujoco.MjvCamera()
        vehicle = self.sim.data.qpos[:3]
        camera.lookat[:] = 0.5 * (vehicle + self.sim.plane_centre)
        separation = float(np.linalg.norm(vehicle - self.sim.plane_centre))
        camera.distance = 1.0 + 1.3 * separation
        # From the free side, 35 deg off the plane's horizontal x axis: the
        # approach is seen nearly side-on and the board's face is visible.
        plane_x = self.sim.plane_rot[:, 0]
        camera.azimuth = math.degrees(math.atan2(plane_x[1], plane_x[0])) + 35.0
        incline = math.radians(self.sim.incline_deg)
        camera.elevation = 15.0 * math.cos(incline) - 10.0 * math.sin(
            incline
        )  # below a ceiling, above a ground
        return camera

    def _render_human(self) -> None:
        if self._viewer is None:
            if sys.platform.startswith("linux") and not (
                os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
            ):
                # GLFW would abort the whole process without a display: warn once instead.
                if not self._warned_no_display:
                    gym.logger.warn(
                        "render_mode='human' needs a display; none found, so nothing is shown. "
                        "Use render_mode='rgb_array' headless (MUJOCO_GL=egl)."
                    )
                    self._warned_no_display = True
                return None
            import mujoco.viewer

            self._viewer = mujoco.viewer.launch_passive(self.sim.model, self.sim.data)
        self._viewer.sync()
        return None

    def close(self) -> None:
        """Release the renderer and the viewer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None


@jit
def _clip_finite(action: np.ndarray, out: np.ndarray) -> bool:
    """Clip ``action`` to [-1, 1] into ``out``; False if any element is NaN/inf."""
    for i in range(action.shape[0]):
        if not np.isfinite(action[i]):
            return False
        out[i] = min(max(action[i], -1.0), 1.0)
    return True


@jit
def _fill_observation(state, rotor_speed, max_speed, pads, incline_rad, previous_action, limits, out):
    """Assemble the observation (layout: OBS_SLICES), NaN -> 0, clipped to the space."""
    values = np.empty(OBS_SIZE)
    values[0:18] = state
    values[18:22] = rotor_speed / max_speed
    for i in range(4):
        values[22 + i] = 1.0 if pads[i] else 0.0
    values[26] = math.sin(incline_rad)
    values[27] = math.cos(incline_rad)
    values[28:32] = previous_action
    for i in range(OBS_SIZE):
        v = 0.0 if np.isnan(values[i]) else values[i]  # never hand NaN to a learner
        out[i] = min(max(v, -limits[i]), limits[i])


def _norm(vector: np.ndarray) -> float:
    return math.sqrt(float(vector[0]) ** 2 + float(vector[1]) ** 2 + float(vector[2]) ** 2)


def _perch_distance(position: np.ndarray, pad_height: float) -> float:
    """Distance (m) from the centre of mass to where it sits when perched at the board centre."""
    return math.sqrt(float(position[0]) ** 2 + float(position[1]) ** 2 + float(position[2] + pad_height) ** 2)


def _check_incline(value: Any) -> tuple[float, float]:
    if isinstance(value, (tuple, list)) and len(value) == 2:
        lo = check_number("incline_deg", value[0], 0.0, 180.0)
        hi = check_number("incline_deg", value[1], 0.0, 180.0)
        if lo > hi:
            raise ValueError(f"incline_deg range must have lo <= hi, got {value!r}")
        return lo, hi
    angle = check_number("incline_deg", value, 0.0, 180.0)
    return angle, angle


def _quat_from_yaw_tilt(yaw: float, tilt: np.ndarray) -> np.ndarray:
    """Quaternion (w, x, y, z) of yaw about world z, then small roll/pitch."""
    q_yaw = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    q_tilt = np.empty(4)
    mujoco.mju_axisAngle2Quat(
        q_tilt, np.array([tilt[0], tilt[1], 0.0]) / (np.linalg.norm(tilt) or 1.0), float(np.linalg.norm(tilt))
    )
    q = np.empty(4)
    mujoco.mju_mulQuat(q, q_yaw, q_tilt)
    return q
