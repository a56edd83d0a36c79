"""PerchEnv: perch the quadrotor on a plane of any incline by the ceiling effect.

The env joins its rooms: the simulation (:class:`perch_gym.sim.QuadSim`), the
task's rules and reward terms (:mod:`.task`), the observation (:mod:`.observation`),
randomisation (:mod:`.randomize`) and rendering (:mod:`.rendering`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from perch_gym import control, kernel
from perch_gym._jit import jit
from perch_gym.envs import task
from perch_gym.envs.episode_wind import EpisodeWind
from perch_gym.envs.observation import OBS_LIMITS, OBS_SIZE, OBS_SLICES, fill_observation
from perch_gym.envs.randomize import randomize_plane, randomize_vehicle
from perch_gym.envs.rendering import RENDER_MODES, EpisodeRenderer
from perch_gym.envs.task import REWARD_TERMS, TaskConfig
from perch_gym.params import (
    RandomizationRanges,
    TurbulenceParams,
    VehicleParams,
    apply_overrides,
    check_override,
)
from perch_gym.sim import MIN_START_HEIGHT_M, QuadSim, compute_n_substeps
from perch_gym.validation import check_bool, check_number, check_vector3

__all__ = ["OBS_SIZE", "OBS_SLICES", "PerchEnv"]

START_CLEARANCE_M = 0.05  # m, least gap between the vehicle (any geom) and the board at the start
_POSITION, _VELOCITY = kernel.STATE_SLICES["position"], kernel.STATE_SLICES["velocity"]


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
    board, +y down the slope); layout ``observation.OBS_FIELDS``: position (3, m), velocity
    (3, m/s), plane-from-body rotation (9, row-major), body rates (3, rad/s),
    rotor speed / max (4), guard contacts (4), sin/cos incline (2), previous
    action (4). Clipped to the space's bounds; never NaN.

    ## Rewards
    Sum of weighted terms (``TaskConfig.w_*``), each in ``info["reward_<t>"]``:
    progress (metres gained toward the perch point), alignment (body +z along
    plane +z near the board), contact (pads on the board), perched (time
    perched), power (the step's electrical energy in seconds of hover,
    negative), crash (-1 once). Each unweighted term lies within
    ``task.term_bounds(dt)`` per step, so a step's reward is bounded.

    ## Starting State
    Hovering level, nose along plane x, rotors at hover speed, at
    ``start_distance`` along the plane's -z from its centre (``start_attitude``
    > 0 turns the body about plane x that fraction of the way to the perched
    attitude: a reverse curriculum's near starts), with uniform noise
    (``TaskConfig.start_*_noise``, times ``reset_noise_scale``). The board is
    placed so that the start is 1 m above the floor where it can be; a
    combination whose start could touch the board or lie below 0.3 m, or whose
    board would reach under the floor, is rejected by the constructor.

    ## Episode End
    ``terminated``: crash or a diverging simulation (``info["physics_error"]``).
    A crash is any vehicle geom but a pad touching anything (the ducts, which
    carry the guards, may touch the board but nothing else), a pad touching
    anything but the board, a normal speed above ``crash_impact_speed_m_s``
    just before the guards first touch the board (``info["impact_speed_m_s"]``),
    or leaving the ``flight_radius_m`` ball; contacts are checked at every
    physics step. ``truncated``: after ``max_episode_seconds`` (the env's own
    limit; the ids register no ``max_episode_steps``). ``info["is_success"]``:
    perched without a break for the last ``hold_seconds``. Steps after the end
    (before ``reset()``) repeat the final observation and flags with zero
    reward and warn once.

    ## Arguments
    | Parameter | Type | Default | Description |
    |---|---|---|---|
    | `incline_deg` | float, tuple | `(0.0, 180.0)` | deg: 0 ceiling .. 180 ground; range: drawn per reset |
    | `plane_yaw_deg` | float | `0.0` | board yaw about world z, deg, in [-360, 360] |
    | `plane_offset` | 3 floats | `(0.0, 0.0, 0.0)` | board shift from its nominal, m, each in [-2, 2] |
    | `action_type` | str | `"rates"` | `"rates"`, `"attitude"` or `"motors"` (see Action Space) |
    | `ceiling_effect` | bool | `True` | ceiling effect on the rotors' inflow side |
    | `ground_effect` | bool | `True` | ground effect on the rotors' outflow side |
    | `wind_speed` | float | `0.0` | mean wind, m/s, in [0, 20] (`info["wind_m_s"]`: the wind now) |
    | `wind_dir_deg` | float | `0.0` | direction the wind blows toward, deg about world z |
    | `turbulence` | str | `"none"` | `"none"` (steady) or `"dryden"` (MIL-F-8785C; wind_speed > 0) |
    | `turbulence_intensity` | float | `0.196` | sigma of the along-wind component / wind_speed, in [0, 1] |
    | `turbulence_length_m` | float | `23.05` | along-wind length scale L_u, m, in [0.1, 1000] |
    | `randomize` | bool | `False` | domain randomisation at each reset (``RandomizationRanges``) |
    | `vehicle` | dict or None | `None` | overrides of any ``params`` field by name, plus `mass_kg` |
    | `start_distance` | float | `1.0` | start from the board centre along plane -z, m, in [0.335, 2.5] (*) |
    | `reset_noise_scale` | float | `1.0` | multiplies the start noise, in [0, 10] |
    | `start_attitude` | float | `0.0` | 0 level hover .. 1 the perched attitude (Starting State), in [0, 1] |
    | `render_mode` | str or None | `None` | `"human"`, `"rgb_array"` or `"depth_array"` |
    | `width` | int | `640` | rendered image width, px, in [16, 4096] |
    | `height` | int | `480` | rendered image height, px, in [16, 4096] |
    | `max_episode_seconds` | float | `15.0` | time limit, s, in [0.1, 600] |
    | `**task_overrides` | | | any other :class:`TaskConfig` field by name, within its range |

    (*) The least ``start_distance`` keeps the vehicle clear of the board
    with its largest start noise, at its start attitude
    (:meth:`min_start_distance`): 0.335 m by default over the default
    inclines (0.206 m at the ceiling, 0.333 m at the wall, 0.199 m over the
    ground), 0.508 m with `randomize=True`, more with a larger
    ``reset_noise_scale``, less for a vehicle turned toward the board.

    ## Version History
    - v0: initial release.
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 100}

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
        turbulence: str = "none",
        turbulence_intensity: float = TurbulenceParams.intensity,
        turbulence_length_m: float = TurbulenceParams.length_m,
        randomize: bool = False,
        vehicle: dict[str, float] | None = None,
        start_distance: float = TaskConfig.start_distance,
        reset_noise_scale: float = TaskConfig.reset_noise_scale,
        start_attitude: float = TaskConfig.start_attitude,
        render_mode: str | None = None,
        width: int = 640,
        height: int = 480,
        max_episode_seconds: float = TaskConfig.max_episode_seconds,
        **task_overrides: Any,
    ) -> None:
        self._incline_range = _check_incline(incline_deg)
        self.plane_yaw_deg = check_number("plane_yaw_deg", plane_yaw_deg, -360.0, 360.0)
        self.plane_offset = check_vector3("plane_offset", plane_offset, 2.0)
        self._action_index = control.action_index(action_type)
        self.action_type = action_type
        wind_speed = check_number("wind_speed", wind_speed, 0.0, 20.0)
        wind_dir_deg = check_number("wind_dir_deg", wind_dir_deg, -360.0, 360.0)
        self.randomize = check_bool("randomize", randomize)
        ceiling_effect = check_bool("ceiling_effect", ceiling_effect)
        ground_effect = check_bool("ground_effect", ground_effect)
        if vehicle is not None and not isinstance(vehicle, dict):
            raise ValueError(f"vehicle must be None or a dict of parameter overrides, got {vehicle!r}")
        self.vehicle = dict(vehicle or {})
        self._nominal_params = apply_overrides(VehicleParams(), self.vehicle)
        self._mass_override = (
            check_override("mass_kg", self.vehicle["mass_kg"]) if "mass_kg" in self.vehicle else None
        )
        self.config = self._make_config(
            start_distance=start_distance,
            reset_noise_scale=reset_noise_scale,
            start_attitude=start_attitude,
            max_episode_seconds=max_episode_seconds,
            **task_overrides,
        )
        self._wind = EpisodeWind(
            wind_speed,
            wind_dir_deg,
            turbulence,
            turbulence_intensity,
            turbulence_length_m,
            self.config.control_dt,
        )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None")
        self.render_mode = render_mode
        self.width = int(check_number("width", width, 16, 4096))
        self.height = int(check_number("height", height, 16, 4096))
        self.ranges = RandomizationRanges()
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.config.control_dt)}

        self.sim = QuadSim(
            self._nominal_params,
            physics_dt=self.config.physics_dt,
            control_dt=self.config.control_dt,
            ceiling_effect=ceiling_effect,
            ground_effect=ground_effect,
            mass_kg=self._mass_override,
        )
        self.sim.set_wind(self._wind.mean_m_s)
        self._check_placement()
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
        self.observation_space = gym.spaces.Box(-OBS_LIMITS, OBS_LIMITS, dtype=np.float32)
        self._renderer = (
            EpisodeRenderer(self.sim, render_mode, self.width, self.height) if render_mode else None
        )
        self._previous_action = np.zeros(4, dtype=np.float32)
        self._last_obs = np.zeros(OBS_SIZE, dtype=np.float32)
        self._weights = self.config.reward_weights()
        self._rules = task.make_rules(self.config)
        self._progress = np.zeros(task.PROGRESS_SIZE)  # distance to the perch point, perched time, steps
        self._terms = np.zeros(len(REWARD_TERMS))
        self._final: tuple[bool, bool, dict[str, Any]] | None = None  # set when an episode ends
        self._warned_after_end = False

    # ------------------------------------------------------------ properties
    @property
    def dt(self) -> float:
        """Control period, s (one ``step``)."""
        return self.config.control_dt

    @property
    def model(self) -> mujoco.MjModel:
        """The compiled MuJoCo model (vehicle, board, floor)."""
        return self.sim.model

    @property
    def data(self) -> mujoco.MjData:
        """The MuJoCo data of the running episode."""
        return self.sim.data

    def _start_noise_m(self) -> float:
        """Largest start-position noise per axis, m."""
        extra = self.ranges.start_position_m if self.randomize else 0.0
        return self.config.start_position_noise_m * self.config.reset_noise_scale + extra

    def _reach_toward_board(self, incline_deg: float) -> float:
        """How far the vehicle reaches from its centre of mass toward the board at the start, m.

        At the start attitude (``start_attitude``: level, or turned toward the
        plane) with its largest tilt noise: :meth:`QuadSim.reach_along`.
        """
        cfg = self.config
        tilt_noise = math.sqrt(2.0) * cfg.start_tilt_noise_rad * cfg.reset_noise_scale
        off_normal = (1.0 - cfg.start_attitude) * math.radians(incline_deg)  # body +z from plane +z
        return self.sim.reach_along(off_normal - tilt_noise, off_normal + tilt_noise)

    def _inclines_drawn(self) -> np.ndarray:
        lo, hi = self._incline_range
        return np.unique(np.append(np.linspace(lo, hi, 181), [lo, hi]))

    def min_start_distance(self) -> float:
        """The least ``start_distance`` this env accepts, m.

        ``START_CLEARANCE_M`` plus the start position's largest noise along
        the board's normal (sqrt(3) x the per-axis noise) plus the vehicle's
        reach toward the board at its start attitude, at the incline of the
        env's range where that is largest. Level with the default noise: 0.206 m
        at the ceiling, 0.333 m at the wall, 0.199 m over the ground; with
        ``randomize=True`` 0.173 m more.
        """
        noise_along_normal = math.sqrt(3.0) * self._start_noise_m()
        reach = max(self._reach_toward_board(incline) for incline in self._inclines_drawn())
        return START_CLEARANCE_M + noise_along_normal + reach

    def _check_placement(self) -> None:
        """Reject a start that can touch the board or lie under the floor.

        The start, with its largest noise, must keep the whole vehicle off the
        board (``START_CLEARANCE_M``, see :meth:`min_start_distance`) and
        ``MIN_START_HEIGHT_M`` above the floor, and the board must stay above
        the floor, at every incline the env can draw.
        """
        cfg = self.config
        least = self.min_start_distance()
        if cfg.start_distance < least:
            stated = math.ceil(least * 1000.0) / 1000.0  # rounded up: the value shown is accepted
            raise ValueError(
                f"start_distance must be in [{stated:.3f}, 2.5] m here, got {cfg.start_distance}: "
                f"{START_CLEARANCE_M} m clearance, the vehicle's reach toward the board at "
                f"start_attitude={cfg.start_attitude} and the start noise along the normal "
                f"(reset_noise_scale={cfg.reset_noise_scale}, randomize={self.randomize}); "
                "raise start_distance or lower reset_noise_scale"
            )
        lowest = MIN_START_HEIGHT_M + self._start_noise_m()
        for incline in self._inclines_drawn():
            start, board = self.sim.placement_clearances(incline, cfg.start_distance, self.plane_offset[2])
            if start < lowest or board < 0.0:
                raise ValueError(
                    f"start_distance={cfg.start_distance} with "
                    f"plane_offset={tuple(self.plane_offset)} "
                    f"at incline_deg={incline:.1f} puts the start {start:.2f} m (must be >= {lowest:.2f} m "
                    f"with its noise) or the board's edge {board:.2f} m (must be >= 0) above the floor; "
                    "raise plane_offset[2] or shorten start_distance"
                )

    @property
    def incline_range_deg(self) -> tuple[float, float]:
        """(low, high) of the incline drawn at each reset, deg."""
        return self._incline_range

    def configure_start(
        self,
        incline_deg: float | tuple[float, float] | None = None,
        start_distance: float | None = None,
        start_attitude: float | None = None,
        reset_noise_scale: float | None = None,
        randomize: bool | None = None,
    ) -> None:
        """Change the start of the next episodes (a curriculum's knob); None leaves a value as it is.

        ``incline_deg``, ``start_distance``, ``start_attitude`` (0 level hover
        .. 1 the perched attitude), ``reset_noise_scale`` and ``randomize`` are
        checked as in the constructor (ranges and placement); on a bad value
        nothing changes. The running episode is not touched: the new start
        applies from the next ``reset()``. Through SB3's
        ``VecEnv.env_method("configure_start", ...)`` it reaches every vehicle.
        """
        old = self._incline_range, self.config, self.randomize
        task_values = {
            name: task.check_task_value(name, value)
            for name, value in (
                ("start_distance", start_distance),
                ("start_attitude", start_attitude),
                ("reset_noise_scale", reset_noise_scale),
            )
            if value is not None
        }
        if incline_deg is not None:
            self._incline_range = _check_incline(incline_deg)
        if randomize is not None:
            self.randomize = check_bool("randomize", randomize)
        self.config = dataclasses.replace(self.config, **task_values)
        try:
            self._check_placement()
        except ValueError:
            self._incline_range, self.config, self.randomize = old
            raise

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
            lowest = MIN_START_HEIGHT_M + self._start_noise_m()
            yaw, offset = randomize_plane(
                self.sim, incline, offset, cfg.start_distance, lowest, self.ranges, rng
            )
            randomize_vehicle(
                self.sim,
                self._nominal_params,
                self._mass_override or self.sim.nominal_mass_kg,
                self.ranges,
                rng,
            )
        self.sim.set_plane(incline, yaw, offset, cfg.start_distance)
        noise = cfg.reset_noise_scale
        start_extra = self.ranges.start_position_m if self.randomize else 0.0
        vel_extra = self.ranges.start_velocity_m_s if self.randomize else 0.0
        plane_z = self.sim.plane_rot[:, 2]
        position = self.sim.plane_centre - cfg.start_distance * plane_z
        position += rng.uniform(-1, 1, 3) * (cfg.start_position_noise_m * noise + start_extra)
        velocity = rng.uniform(-1, 1, 3) * (cfg.start_velocity_noise_m_s * noise + vel_extra)
        tilt = rng.uniform(-1, 1, 2) * cfg.start_tilt_noise_rad * noise
        rates = rng.uniform(-1, 1, 3) * cfg.start_rate_noise_rad_s * noise
        quat = task.start_quaternion(math.radians(yaw), tilt, cfg.start_attitude * math.radians(incline))
        self.sim.reset(position, quat, velocity, rates)
        if not self._wind.steady:
            self.sim.set_wind(self._wind.reset(rng))
        self._previous_action[:] = 0.0
        self._progress[:] = 0.0
        self._final = None
        self._warned_after_end = False
        state = self.sim.plane_state_vector()
        self._progress[task.PROGRESS_DISTANCE] = task.perch_distance(state[_POSITION], self.sim.pad_height_m)
        obs = self._observation(state, np.zeros(4, dtype=bool))
        info = self._info(state, np.zeros(4, dtype=bool), False, False, dict.fromkeys(REWARD_TERMS, 0.0))
        info["impact_speed_m_s"] = 0.0
        return obs, info

    # ------------------------------------------------------------------- step
    def step(self, action: np.ndarray):
        """Apply one control-period action; see the class docstring for what comes back.

        After the episode has ended (terminated or truncated) and before
        ``reset()``, every further step repeats the final observation and
        flags with zero reward and warns once; the simulation does not move.
        """
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (4,):
            raise ValueError(f"action must have shape (4,), got {action.shape}")
        clipped = np.empty(4)
        if not _clip_finite(action, clipped):
            raise ValueError(f"action must be finite (no NaN/inf), got {action}")
        if self._final is not None:
            return self._step_after_end()
        physics_error = self.sim.step(clipped, self._action_index)
        if not self._wind.steady:  # the wind over the next step, reported in this step's info
            self.sim.set_wind(self._wind.advance())
        self._previous_action[:] = clipped
        if physics_error:
            return self._end(*self._physics_error_step())
        obs, reward, crashed, truncated, info = self._task_step()
        if self.render_mode == "human":
            self.render()
        if crashed or truncated:
            self._end(obs, reward, crashed, truncated, info)
        return obs, reward, crashed, truncated, info

    def _task_step(self):
        """Classify the step's contacts and state, score it, assemble obs and info."""
        sim = self.sim
        contacts = sim.contacts()
        state = sim.plane_state_vector()
        crashed, perched, truncated, reward = task.evaluate_step(
            self._rules,
            state,
            contacts.pads_on_board,
            contacts.pad_elsewhere,
            contacts.body_contact,
            contacts.impact_speed_m_s,
            float(sim.data.qpos[2]),
            sim.pad_height_m,
            sim.step_energy_j(),
            sim.hover_power_w,
            self._progress,
            self._terms,
        )
        terms = dict(zip(REWARD_TERMS, self._terms.tolist()))
        obs = self._observation(state, contacts.pads_on_board)
        info = self._info(state, contacts.pads_on_board, perched, crashed, terms)
        info["impact_speed_m_s"] = contacts.impact_speed_m_s
        return obs, float(reward), bool(crashed), bool(truncated), info

    def _physics_error_step(self):
        """The terminal transition of a diverged simulation: last good observation, crash penalty."""
        terms = dict.fromkeys(REWARD_TERMS, 0.0)
        terms["crash"] = self._weights["crash"] * task.cost_crash(True)
        state = np.nan_to_num(self.sim.plane_state_vector(), nan=0.0, posinf=0.0, neginf=0.0)
        info = self._info(state, np.zeros(4, dtype=bool), False, True, terms, physics_error=True)
        info["impact_speed_m_s"] = 0.0
        return self._last_obs.copy(), float(terms["crash"]), True, False, info

    def _end(self, obs, reward, terminated, truncated, info):
        """Remember the final transition (repeated by steps after the end) and return it."""
        self._final = (bool(terminated), bool(truncated), info)
        return obs, reward, terminated, truncated, info

    def _step_after_end(self):
        if not self._warned_after_end:
            gym.logger.warn(
                "step() called after the episode ended (terminated or truncated); the final "
                "transition is repeated with zero reward until reset()."
            )
            self._warned_after_end = True
        terminated, truncated, final_info = self._final
        info = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in final_info.items()}
        for name in REWARD_TERMS:
            info[f"reward_{name}"] = 0.0
        return self._last_obs.copy(), 0.0, terminated, truncated, info

    def _observation(self, state: np.ndarray, pads: np.ndarray) -> np.ndarray:
        obs = np.empty(OBS_SIZE, dtype=np.float32)
        fill_observation(
            state,
            self.sim.rotor_state[0],
            self.sim.params.rotor.max_speed_rad_s,
            pads,
            math.radians(self.sim.incline_deg),
            self._previous_action,
            OBS_LIMITS,
            obs,
        )
        self._last_obs = obs
        return obs.copy()

    def _info(self, state, pads, perched, crashed, terms, physics_error=False) -> dict[str, Any]:
        sim = self.sim
        perched_time = float(self._progress[task.PERCHED_TIME])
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
            "is_success": bool(
                not crashed and not physics_error and perched_time >= self.config.hold_seconds - 1e-9
            ),
        }
        for name, value in terms.items():
            info[f"reward_{name}"] = float(value)
        return info

    # ---------------------------------------------------------------- render
    def render(self) -> np.ndarray | None:
        """Render the scene with a camera that frames the vehicle and the board."""
        if self._renderer is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode= to make().")
            return None
        return self._renderer.render()

    def close(self) -> None:
        """Release the renderer and the viewer."""
        if self._renderer is not None:
            self._renderer.close()


@jit
def _clip_finite(action: np.ndarray, out: np.ndarray) -> bool:
    """Clip ``action`` to [-1, 1] into ``out``; False if any element is NaN/inf."""
    for i in range(action.shape[0]):
        if not np.isfinite(action[i]):
            return False
        out[i] = min(max(action[i], -1.0), 1.0)
    return True


def _check_incline(value: Any) -> tuple[float, float]:
    if isinstance(value, (tuple, list)) and len(value) == 2:
        lo = check_number("incline_deg", value[0], 0.0, 180.0)
        hi = check_number("incline_deg", value[1], 0.0, 180.0)
        if lo > hi:
            raise ValueError(f"incline_deg range must have lo <= hi, got {value!r}")
        return lo, hi
    angle = check_number("incline_deg", value, 0.0, 180.0)
    return angle, angle
