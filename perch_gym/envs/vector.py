"""PerchVectorEnv: N perching vehicles stepped in one compiled call, as a Gymnasium VectorEnv.

Each vehicle is a full :class:`~perch_gym.envs.perch.PerchEnv` (its own
MjModel and MjData, plane, parameters and random generator), used as it is for
``reset``. A step does not go through the N envs: one compiled, multi-threaded
call (numba ``prange``, ``nogil``) runs, for every vehicle, the same kernel
(:func:`perch_gym.sim.kernel.control_step`), the same task verdict
(:func:`perch_gym.envs.task.evaluate_step`) and the same observation assembly
(:func:`perch_gym.envs.observation.fill_observation`) as the single env.
Python touches a vehicle only when its episode ends and it is reset. A
turbulent wind (``turbulence="dryden"``) is played as in the single env, one
value per control step, for all vehicles at once from stacked blocks of each
vehicle's own :class:`~perch_gym.physics.wind.WindSeries`.

Each vehicle has its own MjModel because domain randomisation and the pads'
adhesive friction change model fields (masses, inertias, friction).

Autoreset: Gymnasium's ``SAME_STEP`` mode. When a vehicle's episode ends, the
step returns the first observation of its next episode; the final observation
and info are in ``info["final_obs"]`` / ``info["final_info"]`` (masks
``info["_final_obs"]`` / ``info["_final_info"]``). A caller done with a
vehicle parks it (:meth:`PerchVectorEnv.park`): it is stepped no more, and
neither ends nor resets, until the next ``reset()``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numba
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from perch_gym import control
from perch_gym.envs import task
from perch_gym.envs.info import verdict
from perch_gym.envs.observation import OBS_LIMITS, OBS_SIZE, fill_observation
from perch_gym.envs.perch import PerchEnv
from perch_gym.envs.task import REWARD_TERMS
from perch_gym.sim import kernel, log_divergence
from perch_gym.util.jit import COMPILED, jit, jit_parallel, mujoco_handles, prange, records

# Per-vehicle flags written by the compiled step.
_CRASHED, _PERCHED, _TRUNCATED, _ERROR = range(4)


@jit
def _step_vehicle(  # vehicle i of _step_all_serial's arguments (less the parked mask)
    i, handles, layout, constants, carried, action_type, actions, plane_rots, outs, scoring, episode,
    xmats, qposs, qvels, sensordatas, ctrls, xfrcs, geom_frictions, warnings,
):  # fmt: skip
    """One vehicle's control period (see :func:`_step_all_serial`)."""
    buffers = (xmats, qposs, qvels, sensordatas, ctrls, xfrcs, geom_frictions, warnings)
    models, datas = handles
    rules, pad_height, centres, hover_powers, max_speeds, incline_rads = scoring
    previous_actions, progress, terms, states, obs, flags, rewards = episode
    body_id = layout[1]
    rotor_states = carried[0]
    kernel.control_step(
        (models[i], datas[i]),
        layout,
        kernel.buffers_row(buffers, i),
        kernel.constants_row(constants, i),
        kernel.state_row(carried, i),
        action_type,
        actions[i],
        plane_rots[i],
        outs[i],
    )
    for k in range(4):
        previous_actions[i, k] = actions[i, k]
        flags[i, k] = False
    kernel.plane_state(qposs[i], qvels[i], xmats[i][body_id], plane_rots[i], centres[i], states[i])
    out = outs[i]
    if out[kernel.OUT_ERROR] > 0.0:  # the last good observation stays in obs[i]
        rewards[i] = task.physics_error_step(rules, states[i], terms[i])
        flags[i, _CRASHED] = True
        flags[i, _ERROR] = True
        return
    pads = out[kernel.OUT_PADS : kernel.OUT_PADS + 4]
    crashed, perched, truncated, reward = task.evaluate_step(
        rules,
        states[i],
        pads,
        out[kernel.OUT_PAD_ELSEWHERE] > 0.5,
        out[kernel.OUT_BODY_CONTACT] > 0.5,
        out[kernel.OUT_IMPACT],
        qposs[i][2],
        pad_height,
        out[kernel.OUT_ENERGY],
        hover_powers[i],
        progress[i],
        terms[i],
    )
    flags[i, _CRASHED], flags[i, _PERCHED], flags[i, _TRUNCATED] = crashed, perched, truncated
    rewards[i] = reward
    fill_observation(
        states[i],
        rotor_states[i][0],
        max_speeds[i],
        pads > 0.5,
        incline_rads[i],
        previous_actions[i],
        OBS_LIMITS,
        obs[i],
    )


# Two loops over the same vehicle step. On one thread the serial loop runs: numba's parallel
# loop still hands its single chunk to the thread pool, and on ``workqueue`` that cost a
# quarter of the batched step at 16 vehicles (docs/performance.md).
@jit
def _step_all_serial(  # the kernel's groups, then the task's, the parked mask, then the buffers
    handles, layout, constants, carried, action_type, actions, plane_rots, outs, scoring, episode, parked,
    xmats, qposs, qvels, sensordatas, ctrls, xfrcs, geom_frictions, warnings,
):  # fmt: skip
    """Step every vehicle not ``parked`` one control period: physics, task verdict, observation.

    ``handles``, ``layout``, ``constants``, ``carried`` and ``buffers`` are
    :func:`perch_gym.sim.kernel.control_step`'s groups, one entry per vehicle
    (``layout`` shared); ``scoring`` and ``episode`` are the task's inputs and
    per-vehicle results, in the orders unpacked in :func:`_step_vehicle`
    (built by :meth:`PerchVectorEnv._allocate`). The buffers (one typed list
    each, in :func:`perch_gym.sim.kernel.data_buffers`' order) come last and one by
    one: numba dispatches a tuple of typed lists, star arguments included, some
    100 us slower than the lists themselves (measured, 2026-12-16).
    """
    for i in range(actions.shape[0]):
        if not parked[i]:
            _step_vehicle(
                i, handles, layout, constants, carried, action_type, actions, plane_rots, outs, scoring,
                episode, xmats, qposs, qvels, sensordatas, ctrls, xfrcs, geom_frictions, warnings,
            )  # fmt: skip


@jit_parallel
def _step_all_parallel(  # as _step_all_serial, the vehicles split across numba's threads
    handles, layout, constants, carried, action_type, actions, plane_rots, outs, scoring, episode, parked,
    xmats, qposs, qvels, sensordatas, ctrls, xfrcs, geom_frictions, warnings,
):  # fmt: skip
    for vehicle in prange(actions.shape[0]):
        i = np.intp(vehicle)  # prange counts unsigned; lists index signed
        if not parked[i]:
            _step_vehicle(
                i, handles, layout, constants, carried, action_type, actions, plane_rots, outs, scoring,
                episode, xmats, qposs, qvels, sensordatas, ctrls, xfrcs, geom_frictions, warnings,
            )  # fmt: skip


class PerchVectorEnv(gym.vector.VectorEnv):
    """N perching vehicles in one compiled call (see the module docstring).

    Args:
        num_envs: number of vehicles.
        num_threads: threads for the step (default 1: one thread holds its speed when the other
            cores are busy, where all of them fall to half; see :mod:`perch_gym.util.threads`).
        inclines_deg: one ``incline_deg`` per vehicle (default: the shared one); the
            board's incline changes only where it stands, not the scene or the task rules.
        **kwargs: the :class:`PerchEnv` arguments, shared by every vehicle.

    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int,
        num_threads: int | None = None,
        inclines_deg: list[float] | None = None,
        **kwargs: Any,
    ) -> None:
        if not (isinstance(num_envs, (int, np.integer)) and 1 <= num_envs <= 4096):
            raise ValueError(f"num_envs must be an integer in [1, 4096], got {num_envs!r}")
        max_threads = numba.config.NUMBA_NUM_THREADS
        if num_threads is not None and not (isinstance(num_threads, int) and 1 <= num_threads <= max_threads):
            raise ValueError(f"num_threads must be an integer in [1, {max_threads}], got {num_threads!r}")
        if kwargs.get("render_mode") is not None:
            raise ValueError("render_mode is not supported by PerchVectorEnv; render a single PerchEnv")
        self.num_envs = int(num_envs)
        self.num_threads = num_threads or 1
        # The compiled loop over the vehicles: serial on one thread, numba's parallel loop on more
        # (``perch-gym perf`` also times the parallel loop on one thread, the code before the serial one).
        self.loop = "serial" if self.num_threads == 1 else "parallel"
        if inclines_deg is None:
            self.envs = [PerchEnv(**kwargs) for _ in range(self.num_envs)]
        elif len(inclines_deg) != self.num_envs or "incline_deg" in kwargs:
            raise ValueError(
                f"inclines_deg must hold {self.num_envs} inclines (one per vehicle) and replaces "
                f"incline_deg; got {len(inclines_deg)} and incline_deg={kwargs.get('incline_deg')!r}"
            )
        else:
            self.envs = [PerchEnv(incline_deg=incline, **kwargs) for incline in inclines_deg]
        first = self.envs[0]
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = {**self.metadata, "render_fps": first.metadata["render_fps"]}
        self.spec = None
        self._allocate()

    # ------------------------------------------------------------- the arrays
    def _bind(self) -> None:
        """The compiled step's handles on each vehicle's MjModel/MjData: raw pointers and views.

        They point into this process's MuJoCo objects, so they are never pickled:
        :meth:`__setstate__` binds them again to the unpickled vehicles.
        """
        sims = [env.sim for env in self.envs]
        handles = [mujoco_handles(s.model, s.data) for s in sims]
        if COMPILED:
            self._handles = tuple(np.array(column, dtype=np.intp) for column in zip(*handles))
        else:
            self._handles = tuple(list(column) for column in zip(*handles))
        # One list per buffer, one view per vehicle into its own MjData/MjModel.
        views = zip(*(kernel.data_buffers(s.model, s.data) for s in sims))
        self._buffers = tuple(numba.typed.List(column) if COMPILED else list(column) for column in views)

    def __getstate__(self) -> dict[str, Any]:
        """Everything but the bound handles (pickle, ``copy.deepcopy``); the vehicles pickle themselves."""
        return {k: v for k, v in self.__dict__.items() if k not in ("_handles", "_buffers")}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._bind()

    def _allocate(self) -> None:
        """Stacked per-vehicle arrays for the compiled step, and lists of each MjData's buffers."""
        n, sims = self.num_envs, [env.sim for env in self.envs]
        first = sims[0]
        self._pad_height = first.pad_height_m
        self._action_type = control.action_index(self.envs[0].action_type)
        self._rules = self.envs[0].rules
        self._bind()
        self._layout = first.kernel_layout  # one scene: the same indices for every vehicle
        own = first.kernel_constants()
        self._constants = (records(n, kernel.KERNEL_CONFIG), *(np.zeros((n, *a.shape)) for a in own[1:]))
        self._configs = self._constants[0]
        self._carried = tuple(np.zeros((n, *a.shape)) for a in first.kernel_state())
        self._rotor_states = self._carried[0]
        self._actions = np.zeros((n, 4))
        self._plane_rots = np.zeros((n, 3, 3))
        self._centres = np.zeros((n, 3))
        self._outs = np.zeros((n, kernel.OUT_SIZE))
        self._hover_powers = np.zeros(n)
        self._max_speeds = np.zeros(n)
        self._incline_rads = np.zeros(n)
        self._previous_actions = np.zeros((n, 4), dtype=np.float32)
        self._progress = np.zeros((n, task.PROGRESS_SIZE))
        self._terms = np.zeros((n, len(REWARD_TERMS)))
        self._states = np.zeros((n, kernel.STATE_SIZE))
        self._obs = np.zeros((n, OBS_SIZE), dtype=np.float32)
        self._flags = np.zeros((n, 4), dtype=np.bool_)
        self._rewards = np.zeros(n)
        # _step_all_serial's task groups (the order it unpacks): filled in place, never rebound.
        self._scoring = (self._rules, self._pad_height, self._centres)
        self._scoring += (self._hover_powers, self._max_speeds, self._incline_rads)
        self._episode = (self._previous_actions, self._progress, self._terms, self._states)
        self._episode += (self._obs, self._flags, self._rewards)
        self._energies = np.zeros(n)
        self._times = np.zeros(n)
        self._timestep = float(first.model.opt.timestep)
        # The wind played per step (turbulence): each vehicle's block of values and its own cursor.
        self._wind_played = not self.envs[0].episode_wind.steady
        steps = self.envs[0].episode_wind.series.block_steps if self._wind_played else 1
        self._wind_blocks = np.zeros((n, steps, 3))
        self._wind_cursors = np.zeros(n, dtype=np.intp)
        self._rows = np.arange(n)
        self._parked = np.zeros(n, dtype=np.bool_)  # vehicles left out of the steps until the next reset()
        self._all_valid = np.ones(n, dtype=bool)  # Gymnasium's "_key" masks: every vehicle, every key
        self._all_valid.flags.writeable = False

    def _gather(self, i: int, obs: np.ndarray) -> None:
        """Copy vehicle ``i``'s state after its reset into the stacked arrays."""
        env, sim = self.envs[i], self.envs[i].sim
        self._plane_rots[i], self._centres[i] = sim.plane_rot, sim.plane_centre
        for stacked, own in zip(self._carried, sim.kernel_state()):
            stacked[i] = own
        for stacked, own in zip(self._constants, sim.kernel_constants()):
            stacked[i : i + 1] = own
        self._outs[i] = sim._out
        self._hover_powers[i] = sim.hover_power_w
        self._max_speeds[i] = sim.params.rotor.max_speed_rad_s
        self._incline_rads[i] = np.radians(sim.incline_deg)
        self._previous_actions[i] = env.previous_action
        self._progress[i] = env.progress
        self._energies[i], self._times[i] = sim.energy_j, sim.time_s
        self._obs[i] = obs
        if self._wind_played:
            self._wind_blocks[i], self._wind_cursors[i] = env.episode_wind.block, env.episode_wind.cursor

    # ------------------------------------------------------------- the API
    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        """Reset every vehicle; ``seed`` s seeds vehicle i with s + i (as Gymnasium's vector envs).

        ``seed`` may also be a list of one seed (or None) per vehicle.
        """
        super().reset(seed=int(seed) if isinstance(seed, (int, np.integer)) else None)
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int or a list of {self.num_envs} seeds, got {len(seeds)}")
        self._parked[:] = False
        infos = []
        for i, (env, s) in enumerate(zip(self.envs, seeds)):
            obs, info = env.reset(seed=s, options=options)
            self._gather(i, obs)
            infos.append(info)
        return self._obs.copy(), _stack(infos, [True] * self.num_envs)

    def step(self, actions: np.ndarray):
        """Step every vehicle; see the module docstring for autoreset and infos."""
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != (self.num_envs, 4):
            raise ValueError(f"actions must have shape ({self.num_envs}, 4), got {actions.shape}")
        if not np.all(np.isfinite(actions)):
            bad = np.flatnonzero(~np.all(np.isfinite(actions), axis=1)).tolist()
            raise ValueError(f"actions must be finite (no NaN/inf); vehicles {bad} are not")
        np.clip(actions, -1.0, 1.0, out=self._actions)
        self._compiled_step()
        if self._wind_played:
            self._advance_wind()
        flags = self._flags
        terminated = flags[:, _CRASHED] & ~self._parked
        truncated = flags[:, _TRUNCATED] & ~self._parked
        rewards = self._rewards.copy()
        info = self._infos()
        ended = np.flatnonzero(terminated | truncated)
        if ended.size:
            info = self._autoreset(ended, info)
        return self._obs.copy(), rewards, terminated, truncated, info

    def park(self, vehicle: int) -> None:
        """Leave one vehicle out of the steps until the next :meth:`reset`: no physics, no end, no reset.

        For a caller done with that vehicle's episodes (the benchmark, once a
        vehicle's one episode has ended): the others step as before, while
        its obs and info hold their last values.
        """
        if not 0 <= vehicle < self.num_envs:
            raise ValueError(f"vehicle must be in [0, {self.num_envs - 1}], got {vehicle}")
        self._parked[vehicle] = True

    def set_wind(self, vehicle: int, wind_world: np.ndarray) -> None:
        """Steady wind (m/s, world) on one vehicle from its next step, as ``QuadSim.set_wind``.

        It lasts until set again or the vehicle is reset (its reset brings
        back its env's own wind). Not with ``turbulence``, which plays its own.
        """
        if self._wind_played:
            raise ValueError("set_wind: this vector env plays turbulence; make it without turbulence")
        if not 0 <= vehicle < self.num_envs:
            raise ValueError(f"vehicle must be in [0, {self.num_envs - 1}], got {vehicle}")
        self._configs["wind"][vehicle] = np.asarray(wind_world, dtype=np.float64)

    def _compiled_step(self) -> None:
        if self.loop == "serial":
            step_all = _step_all_serial
        else:
            numba.set_num_threads(self.num_threads)
            step_all = _step_all_parallel
        step_all(
            self._handles,
            self._layout,
            self._constants,
            self._carried,
            self._action_type,
            self._actions,
            self._plane_rots,
            self._outs,
            self._scoring,
            self._episode,
            self._parked,
            *self._buffers,
        )
        self._energies += np.where(self._parked, 0.0, self._outs[:, kernel.OUT_ENERGY])
        # Each vehicle's MjData clock, as the single env reports it: MuJoCo adds the timestep once
        # per physics step, so the same additions here give its bits without reading 64 MjData.
        stepped = ~self._parked
        for _ in range(self._layout[0]):  # n_substeps
            np.add(self._times, self._timestep, out=self._times, where=stepped)
        for i in np.flatnonzero(self._flags[:, _ERROR]):  # a diverged step may stop early
            self._times[i] = self.envs[i].sim.data.time

    def _advance_wind(self) -> None:
        """Every vehicle's wind over its next control step (as ``EpisodeWind.advance``)."""
        cursors = self._wind_cursors
        cursors += 1
        for i in np.flatnonzero(cursors == self._wind_blocks.shape[1]):
            self._wind_blocks[i], cursors[i] = self.envs[i].episode_wind.next_block(), 0
        self._configs["wind"] = self._wind_blocks[self._rows, cursors]

    def _infos(self) -> dict[str, np.ndarray]:
        """The step's info as a dict of arrays (keys as PerchEnv's)."""
        outs, states, flags, at = self._outs, self._states, self._flags, kernel.OUT_SLICES
        error = flags[:, _ERROR]
        pads = (outs[:, at["pads"]] > 0.5) & ~error[:, None]
        hold = self.envs[0].config.hold_seconds
        perched, perched_time, success = verdict(
            flags[:, _PERCHED], flags[:, _CRASHED], error, self._progress[:, task.PERCHED_TIME], hold
        )
        info = {
            "time_s": self._times.copy(),
            "incline_deg": np.degrees(self._incline_rads),
            "position": states[:, kernel.STATE_SLICES["position"]].copy(),
            "velocity": states[:, kernel.STATE_SLICES["velocity"]].copy(),
            "thrust_n": outs[:, at["thrust"]].copy(),
            "rotor_speed_rad_s": self._rotor_states[:, 0].copy(),
            "proximity_gain": outs[:, at["gain"]].copy(),
            "motor_commands": outs[:, at["command"]].copy(),
            "guard_contacts": pads,
            "perched": perched,
            "crashed": flags[:, _CRASHED].copy(),
            "physics_error": error.copy(),
            "power_w": outs[:, kernel.OUT_POWER].copy(),
            "energy_j": self._energies.copy(),
            "hover_power_w": self._hover_powers.copy(),
            "wind_m_s": self._configs["wind"].copy(),
            "perched_time_s": perched_time,
            "is_success": success,
            "impact_speed_m_s": np.where(error, 0.0, outs[:, kernel.OUT_IMPACT]),
        }
        for k, name in enumerate(REWARD_TERMS):
            info[f"reward_{name}"] = self._terms[:, k].copy()
        return {**info, **{f"_{key}": self._all_valid for key in info}}

    def _autoreset(self, ended: np.ndarray, info: dict[str, np.ndarray]) -> dict[str, Any]:
        """Reset the vehicles whose episode ended; keep their final obs/info (Gymnasium's SAME_STEP)."""
        mask = np.zeros(self.num_envs, dtype=bool)
        mask[ended] = True
        final_obs = np.full(self.num_envs, None, dtype=object)
        final_info = {k: v.copy() for k, v in info.items() if not k.startswith("_")}
        final_info.update({f"_{k}": mask.copy() for k in list(final_info)})
        for i in ended:
            final_obs[i] = self._obs[i].copy()
            if self._flags[i, _ERROR]:
                log_divergence(self.envs[i].sim.data)
            obs, reset_info = self.envs[i].reset()
            self._gather(i, obs)
            for key, value in reset_info.items():
                info[key][i] = value
        info["final_obs"], info["_final_obs"] = final_obs, mask
        info["final_info"], info["_final_info"] = final_info, mask.copy()
        return info

    def close_extras(self, **kwargs: Any) -> None:
        """Release every vehicle's env."""
        for env in self.envs:
            env.close()


def _stack(infos: list[dict[str, Any]], mask: list[bool]) -> dict[str, np.ndarray]:
    """A list of per-vehicle info dicts as one dict of arrays, with Gymnasium's ``_key`` masks."""
    stacked = {key: np.array([info[key] for info in infos]) for key in infos[0]}
    return {**stacked, **{f"_{key}": np.array(mask, dtype=bool) for key in infos[0]}}
