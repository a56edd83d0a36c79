"""PerchEnv: perch the quadrotor on a plane of any incline by the ceiling effect.

The env joins its rooms: the simulation (:class:`perch_gym.sim.QuadSim`), the
task's rules and reward terms (:mod:`.task`), the observation (:mod:`.observation`),
randomisation (:mod:`.randomize`) and rendering (:mod:`.rendering`).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from perch_gym import control
from perch_gym.envs import placement, task
from perch_gym.envs.episode_wind import EpisodeWind
from perch_gym.envs.info import step_info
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
from perch_gym.sim import MIN_START_HEIGHT_M, QuadSim, kernel
from perch_gym.util.jit import jit
from perch_gym.util.validation import check_bool, check_integer, check_real, check_vector3

__all__ = ["OBS_SIZE", "OBS_SLICES", "PerchEnv"]

_POSITION, _VELOCITY = kernel.STATE_SLICES["position"], kernel.STATE_SLICES["velocity"]


class PerchEnv(gym.Env):
    """Perch a bidirectional-thrust quadrotor on a 1.2 m board at any incline.

    ## Description
    The quadrotor of Zou et al. (HKU) starts hovering ``start_distance`` from
    the centre of a board whose incline runs from 0 deg (ceiling) through 90
    (wall) to 180 (ground), turns its top side to the board, perches on its
    four guard pads and holds with as little power as the ceiling effect
    allows. Physics at 500 Hz, control at 100 Hz. The Environments page of the
    docs has each part in full; in short:

    - **Actions** ``Box(-1, 1, (4,), float32)`` (clipped; NaN/inf raise):
      ``rates`` [collective, body rates], ``attitude`` [collective, roll and
      pitch relative to the plane (0, 0: the perched attitude), yaw rate],
      ``motors`` [four signed motor commands].
    - **Observation** ``Box(32,) float32`` in the plane frame
      (``observation.OBS_FIELDS``); clipped to its bounds, never NaN.
    - **Reward**: the weighted terms ``TaskConfig.w_*``, each in
      ``info["reward_<term>"]`` and bounded per step (``task.term_bounds``).
    - **Start**: level hover (``start_attitude`` > 0 turns it toward the
      perched attitude) with uniform noise; a start that could touch the board
      or lie under the floor is refused by the constructor.
    - **End**: ``terminated`` on a crash or a diverging simulation
      (``info["physics_error"]``), ``truncated`` after ``max_episode_seconds``;
      ``info["is_success"]``: perched for the last ``hold_seconds``.

    ## Arguments
    | Parameter | Type | Default | Description |
    |---|---|---|---|
    | `incline_deg` | float, tuple | `(0.0, 180.0)` | deg: 0 ceiling .. 180 ground; range: drawn per reset |
    | `plane_yaw_deg` | float | `0.0` | board yaw about world z, deg, in [-360, 360]; `randomize` draws it |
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

    (*) At least :meth:`min_start_distance`, the start clear of the board with
    its largest noise: 0.335 m by default, 0.508 m with ``randomize=True``.

    ## Episode state shared with the batched env
    :class:`perch_gym.envs.vector.PerchVectorEnv` resets each vehicle through this
    env and steps it in compiled code, from these: ``rules`` (the task's rules,
    :func:`task.make_rules`), ``progress`` (distance to the perch point,
    perched time, steps), ``previous_action`` (the last clipped action) and
    ``episode_wind`` (the wind played over the episode). Read them; the envs
    write them.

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
        self.plane_yaw_deg = check_real("plane_yaw_deg", plane_yaw_deg, -360.0, 360.0)
        self.plane_offset = check_vector3("plane_offset", plane_offset, 2.0)
        self._action_index = control.action_index(action_type)
        self.action_type = action_type
        wind_speed = check_real("wind_speed", wind_speed, 0.0, 20.0)
        wind_dir_deg = check_real("wind_dir_deg", wind_dir_deg, -360.0, 360.0)
        self.randomize = check_bool("randomize", randomize)
        if self.randomize and self.plane_yaw_deg != 0.0:
            warnings.warn(
                f"plane_yaw_deg={self.plane_yaw_deg} is not used with randomize=True: the board's yaw is "
                "drawn at each reset (RandomizationRanges.plane_yaw_deg); plane_offset is added to the drawn "
                "shift",
                UserWarning,
                stacklevel=2,
            )
        ceiling_effect = check_bool("ceiling_effect", ceiling_effect)
        ground_effect = check_bool("ground_effect", ground_effect)
        if vehicle is not None and not isinstance(vehicle, dict):
            raise ValueError(f"vehicle must be None or a dict of parameter overrides, got {vehicle!r}")
        self.vehicle = dict(vehicle or {})
        self._nominal_params = apply_overrides(VehicleParams(), self.vehicle)
        self._mass_override = (
            check_override("mass_kg", self.vehicle["mass_kg"]) if "mass_kg" in self.vehicle else None
        )
        self.config = task.make_config(
            start_distance=start_distance,
            reset_noise_scale=reset_noise_scale,
            start_attitude=start_attitude,
            max_episode_seconds=max_episode_seconds,
            **task_overrides,
        )
        self.episode_wind = EpisodeWind(
            wind_speed,
            wind_dir_deg,
            turbulence,
            turbulence_intensity,
            turbulence_length_m,
            self.config.control_dt,
        )
        self.render_mode = check_render_mode(render_mode)
        self.width = check_integer("width", width, 16, 4096)
        self.height = check_integer("height", height, 16, 4096)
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
        self.sim.set_wind(self.episode_wind.mean_m_s)
        self._check_placement()
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
        self.observation_space = gym.spaces.Box(-OBS_LIMITS, OBS_LIMITS, dtype=np.float32)
        self._renderer = (
            EpisodeRenderer(self.sim, render_mode, self.width, self.height) if render_mode else None
        )
        self.previous_action = np.zeros(4, dtype=np.float32)
        self._last_obs = np.zeros(OBS_SIZE, dtype=np.float32)
        self.rules = task.make_rules(self.config)
        self.progress = np.zeros(task.PROGRESS_SIZE)  # distance to the perch point, perched time, steps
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
        return placement.start_noise_m(self.config, self.ranges, self.randomize)

    def min_start_distance(self) -> float:
        """The least ``start_distance`` this env accepts, m.

        ``START_CLEARANCE_M`` plus the start position's largest noise along
        the board's normal (sqrt(3) x the per-axis noise) plus the vehicle's
        reach toward the board at its start attitude, at the incline of the
        env's range where that is largest. Level with the default noise: 0.206 m
        at the ceiling, 0.333 m at the wall, 0.199 m over the ground; with
        ``randomize=True`` 0.173 m more.
        """
        return placement.min_start_distance(
            self.sim, self.config, self.ranges, self.randomize, self._incline_range
        )

    def _check_placement(self) -> None:
        placement.check_placement(
            self.sim, self.config, self.ranges, self.randomize, self._incline_range, self.plane_offset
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
        self.sim.reset(*placement.draw_start(self.sim, cfg, incline, yaw, self.ranges, self.randomize, rng))
        if not self.episode_wind.steady:
            self.sim.set_wind(self.episode_wind.reset(rng))
        self.previous_action[:] = 0.0
        self.progress[:] = 0.0
        self._final = None
        self._warned_after_end = False
        state = self.sim.plane_state_vector()
        self.progress[task.PROGRESS_DISTANCE] = task.perch_distance(state[_POSITION], self.sim.pad_height_m)
        obs = self._observation(state, np.zeros(4, dtype=bool))
        info = self._info(state, np.zeros(4, dtype=bool), False, False, dict.fromkeys(REWARD_TERMS, 0.0), 0.0)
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
        if not self.episode_wind.steady:  # the wind over the next step, reported in this step's info
            self.sim.set_wind(self.episode_wind.advance())
        self.previous_action[:] = clipped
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
            self.rules,
            state,
            contacts.pads_on_board,
            contacts.pad_elsewhere,
            contacts.body_contact,
            contacts.impact_speed_m_s,
            float(sim.data.qpos[2]),
            sim.pad_height_m,
            sim.step_energy_j(),
            sim.hover_power_w,
            self.progress,
            self._terms,
        )
        terms = dict(zip(REWARD_TERMS, self._terms.tolist()))
        obs = self._observation(state, contacts.pads_on_board)
        info = self._info(state, contacts.pads_on_board, perched, crashed, terms, contacts.impact_speed_m_s)
        return obs, float(reward), bool(crashed), bool(truncated), info

    def _physics_error_step(self):
        """The terminal transition of a diverged simulation: last good observation, crash penalty."""
        state = self.sim.plane_state_vector()
        reward = task.physics_error_step(self.rules, state, self._terms)
        terms = dict(zip(REWARD_TERMS, self._terms.tolist()))
        info = self._info(state, np.zeros(4, dtype=bool), False, True, terms, 0.0, physics_error=True)
        return self._last_obs.copy(), float(reward), True, False, info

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
            self.previous_action,
            OBS_LIMITS,
            obs,
        )
        self._last_obs = obs
        return obs.copy()

    def _info(self, state, pads, perched, crashed, terms, impact, physics_error=False) -> dict[str, Any]:
        perched_time = float(self.progress[task.PERCHED_TIME])
        hold = self.config.hold_seconds
        return step_info(
            self.sim, state, pads, perched, crashed, terms, perched_time, hold, impact, physics_error
        )

    # ---------------------------------------------------------------- render
    @property
    def renderer(self) -> EpisodeRenderer | None:
        """What draws the frames (None without a ``render_mode``)."""
        return self._renderer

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


def check_render_mode(render_mode: Any) -> str | None:
    """``render_mode`` if it is None or one of :data:`RENDER_MODES`; else ValueError naming it."""
    if render_mode is not None and not (isinstance(render_mode, str) and render_mode in RENDER_MODES):
        raise ValueError(f"render_mode must be one of {list(RENDER_MODES)} or None, got {render_mode!r}")
    return render_mode


def make_perch_env(**kwargs: Any) -> PerchEnv:
    """``gym.make``'s entry point: :class:`PerchEnv`, ``render_mode`` checked first.

    Gymnasium's ``make`` reads the entry point's ``render_modes`` and calls
    ``render_mode.endswith`` on a mode not among them (AttributeError for ``1``); a
    function has no such metadata, so the env's own check answers. ``"rgb_array_list"``
    keeps its meaning: the frames of an episode, collected by ``RenderCollection``.
    """
    render_mode = kwargs.get("render_mode")
    if isinstance(render_mode, str) and render_mode.endswith("_list"):
        from gymnasium.wrappers import RenderCollection

        check_render_mode(render_mode[: -len("_list")])
        return RenderCollection(PerchEnv(**{**kwargs, "render_mode": render_mode[: -len("_list")]}))
    return PerchEnv(**kwargs)


def _check_incline(value: Any) -> tuple[float, float]:
    if isinstance(value, (tuple, list)) and len(value) == 2:
        lo = check_real("incline_deg", value[0], 0.0, 180.0)
        hi = check_real("incline_deg", value[1], 0.0, 180.0)
        if lo > hi:
            raise ValueError(f"incline_deg range must have lo <= hi, got {value!r}")
        return lo, hi
    angle = check_real("incline_deg", value, 0.0, 180.0)
    return angle, angle
