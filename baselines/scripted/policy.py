"""The paper's scripted perching pipeline as a policy: trajectory -> MPC -> throttle (Sec. II-B).

:class:`ScriptedPerchPolicy` drives a ``PerchEnv`` from its observations only,
through SB3's ``predict``, so ``evaluate_policy`` and the benchmark treat it
like a trained model. Per episode it runs these phases:

1. ``flip`` (only where the trajectory flies reversed thrust, inclines above
   :data:`~perch_gym.baselines.scripted.perch_problem.REVERSED_TRAJECTORY_ABOVE_DEG`):
   a half turn about plane x toward the board into reversed-thrust hover —
   the paper's upside-down solution, which the planner's reversed-thrust
   plan starts from; from a start too low for the height the flip loses,
   a ``rise`` first climbs to it;
2. ``trajectory``: a MINCO perching trajectory
   (:mod:`perch_gym.baselines.scripted.perch_planner`), planned once from the current
   state and tracked with its feed-forward acceleration and body rates;
3. ``mpc``: the perching adjustment (:mod:`perch_gym.baselines.scripted.mpc`) with the
   case's thrust sign: positive in case (b), reversed in (a) (positive after
   a reversed trajectory, see below) — and in (c),
   where the paper has no MPC: it brings the vehicle from the trajectory's
   standoff to the plane the same way;
4. ``throttle``: from the first pad contact, the throttle search of
   :mod:`perch_gym.baselines.scripted.throttle_ramp` with zero rate commands.

Cases come from the incline alone (:attr:`PerchProblem.case`, 60 and 120 deg);
the plan is made in a frame that turns with the plane, so plane yaw and offset
change nothing. The planner cannot end a positive-thrust tilt past about
100 deg (the thrust would push the vehicle down the plane faster than the
speed limit allows: measured infeasible at 105-120 deg); above 95 deg the
trajectory therefore flies the reversed solution after the flip, as case (c)
does. Between 95 and 120 deg (case (a) after a reversed trajectory) the MPC
then flies positive thrust: at the plane's attitude on so steep a slope
reversed thrust can neither hold the vehicle up nor bring it in, and the
vehicle slid off the board before it touched.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from perch_gym.baselines.scripted.mpc import MpcConfig, PerchMpc
from perch_gym.baselines.scripted.perch_planner import PerchPlan, PlannerConfig, plan_perch
from perch_gym.baselines.scripted.perch_problem import (
    REVERSED_TRAJECTORY_ABOVE_DEG,
    PerchLimits,
    PerchProblem,
)
from perch_gym.baselines.scripted.throttle_ramp import ThrottleConfig, ThrottleController
from perch_gym.control.cascade import CascadeController, hover_fraction_from_rotors, plane_roll_pitch
from perch_gym.envs.observation import OBS_SIZE, OBS_SLICES
from perch_gym.params import GRAVITY
from perch_gym.physics.rotor import command_for_fraction, thrust_fraction
from perch_gym.sim.frames import plane_rotation, rotate_about, up_in_plane_from

# The planner's cost per second of plan (PlannerConfig.time_weight, default 200):
# at 200 the tilt to 45 deg took 2.07-2.39 s, at 800 1.67-1.91 s (the paper: < 2 s).
PLAN_TIME_WEIGHT = 800.0
INCLINE_DECIMALS = 4  # deg: the incline read from the observation, to 1e-4 deg
PHASES = ("rise", "flip", "settle", "trajectory", "brake", "mpc", "throttle")
_POS, _VEL, _ROT = OBS_SLICES["position"], OBS_SLICES["velocity"], OBS_SLICES["rotation"]
_RATES, _PADS, _INCLINE = OBS_SLICES["body_rates"], OBS_SLICES["guard_contacts"], OBS_SLICES["incline"]
_PLANE_Z = np.array([0.0, 0.0, 1.0])  # the perched attitude's body +z, plane frame


@dataclass(frozen=True)
class ScriptedConfig:
    """Settings of the scripted pipeline (all phases).

    Attributes:
        limits: the trajectory's kinematic limits.
        planner: the MINCO optimiser's settings (a time weight of
            :data:`PLAN_TIME_WEIGHT`, faster plans than the planner's default).
        standoff_m: the trajectory ends this far (pads to plane) from the surface, m.
        slide_at_wall_m_s, slide_lead_s: the trajectory's end velocity down
            the slope is at most ``slide_at_wall - slide_lead g sin(a) |cos(a)|``
            m/s. Once the vehicle lies parallel to the plane only friction stops
            its slide. On an overhang (0 < a < 90 deg) the normal force that
            friction needs is the thrust less gravity's pull off the plane, and
            on a slope beyond 90 deg the reversed-thrust approach is long: there
            the plan must end moving up the slope, so that gravity has brought
            the slide near zero by the time the guards touch. On the wall
            (``cos(a) = 0``) the whole thrust presses and a slide of
            ``slide_at_wall`` is stopped. (Chosen over sweeps at 45, 90 and 135 deg.)
        terminal_normal_speed_m_s: bound on its end speed toward the plane, m/s.
        reversed_standoff_m, reversed_min_normal_speed_m_s: the same end point
            and a floor on the end speed toward the plane for reversed-thrust
            trajectories (above ``REVERSED_TRAJECTORY_ABOVE_DEG``). Reversed
            thrust pushes away from the plane, so only gravity's pull
            (``-g cos(a)``) brings a stopped vehicle in, while its slide down
            the slope grows at ``g sin(a)``: at 120 deg a plan that stops
            15 cm short arrived sliding off the board. Ending 3 cm short at
            0.4 m/s or more made the touch follow within about 0.1 s at
            120 deg (4/4 against 0/4 and 1/4 without each change).
        steep_min_normal_speed_m_s, steep_max_normal_speed_m_s: the bounds on
            that end speed where a positive-thrust MPC follows the reversed
            trajectory (95-120 deg). Just past the vertical gravity's pull is
            nearly nil (0.1 g at 96 deg), and a vehicle that braked a little
            harder than the plan reached its end short and stopped there:
            at 95.5-97 deg the pipeline perched 4 of 30 with 0.4-0.6 m/s,
            30 of 30 with 0.8-1.0 m/s. Past 120 deg the reversed MPC
            brakes, and with ``attitude`` actions (aimed at the plan's axis,
            as they were then) the faster ends crashed there (0/4 at 135,
            165 and 180 deg).
        max_drop_m, reversed_max_drop_m: the trajectory stays above its
            start height less this, m (or above the end point, where that is
            lower); the second for reversed-thrust plans, which start lower
            (the flip loses height) and swing down before they come in: at
            135 deg on the nominal, low board a 0.4 m drop put the pads on the floor
            (0.3 m: 6/8 at 120 deg against 2/4 at 0.2 m).
        mpc: the perching MPC's settings.
        throttle: the throttle search's settings.
        flip_lead_rad: during the flip, the attitude target leads body +z by
            at most this angle about the flip axis (a steady roll at the rate limit).
        flip_done_rad: the flip ends within this angle of the reversed hover attitude.
        attitude_lead_s: the attitude references (thrust direction, body
            rates) are taken this far ahead on the plan, s: the rotors' lag
            and the rate loop otherwise leave the tilt behind the plan.
        brake_rate_rad_s, max_brake_seconds: before the MPC starts, the
            terminal attitude is held with the trajectory's thrust sign until
            the tilt rate is below this (at most that long): a rotor reversal
            leaves no torque to stop a turn, which would carry on past the
            plane's attitude.
        max_arrival_speed_m_s, max_arrival_brake_seconds: where the MPC flies
            positive thrust after a reversed trajectory (95-120 deg), it cannot
            slow the approach; the brake goes on (at most the second, s) with
            the reversed thrust that brings the touch under the first, m/s
            (the env's crash limit is 1.5 m/s). A vehicle that fell behind the
            plan reached the MPC 20-30 cm out at 0.8 m/s and, pressed on by
            gravity and the MPC's least thrust, touched at 1.5-1.7 m/s.
        settle_seconds, settle_tolerance_m, settle_speed_m_s, max_settle_seconds:
            reversed hover after the flip, before the plan starts: at least
            ``settle_seconds``, then until the vehicle is back within
            ``settle_tolerance_m`` of the hold point and slower than
            ``settle_speed_m_s``, at most ``max_settle_seconds`` in all. A
            flip from a low start can leave the vehicle half a metre down
            and still falling; a plan from there swung it into the floor
            (at 101-120 deg, 3 of 20 starts).
        flip_climb_m: the flip holds a point this far above where it began, m
            (it loses height while the thrust is horizontal).
        min_flip_height_m, max_rise_seconds: before the flip the vehicle climbs
            (for at most the second, s) until it is this high over the board's
            lowest edge, m, which the floor is never above. The flip and the
            reversed hover after it lose 0.59-0.75 m (120 randomised starts at
            96-180 deg), and at 96-98 deg starts as low as 0.63 m reached the
            floor.
        reverse_in_case_a: case (a)'s MPC flies reversed thrust (the paper);
            False flies positive thrust as in case (b) (measured worse at 90 deg).
        positive_mpc_after_reversed_trajectory: in case (a) above
            ``REVERSED_TRAJECTORY_ABOVE_DEG`` (95-120 deg), where the
            trajectory already flies reversed thrust, the MPC flies positive
            thrust. At the plane's attitude on such a slope reversed thrust
            pushes the vehicle off the plane and holds up at most
            ``|cos(a)|`` of itself (0.26 at 105 deg), so the vehicle slid
            down the board before it touched (0/20 at 105 deg); positive
            thrust presses it on at once.
        reversed_max_terminal_thrust_m_s2: cap on the thrust at the end of a
            reversed-thrust trajectory, m/s^2 (None: the thrust limit). Free,
            the plan onto a 105-120 deg slope ended braking its approach at
            nearly full reversed thrust (14 m/s^2), which the vehicle could
            not follow; it reached the MPC 20 cm out and moving away.
        level_while_pushing: during the throttle pushes, hold the plane's
            attitude instead of zero rates, so that a touch on two guards turns
            flat onto all four.
        position_gain, velocity_gain: the cascade's position loop, 1/s^2 and 1/s
            (8/5 and 12/7 were measured worse).

    """

    limits: PerchLimits = field(default_factory=PerchLimits)
    planner: PlannerConfig = field(default_factory=lambda: PlannerConfig(time_weight=PLAN_TIME_WEIGHT))
    standoff_m: float = 0.15
    slide_at_wall_m_s: float = 0.5
    slide_lead_s: float = 0.6
    max_drop_m: float = 0.4
    reversed_max_drop_m: float = 0.3
    reversed_max_terminal_thrust_m_s2: float | None = 4.0
    terminal_normal_speed_m_s: float = 0.6
    reversed_standoff_m: float = 0.03
    reversed_min_normal_speed_m_s: float = 0.4
    steep_min_normal_speed_m_s: float = 0.8
    steep_max_normal_speed_m_s: float = 1.0
    attitude_lead_s: float = 0.06
    mpc: MpcConfig = field(default_factory=MpcConfig)
    throttle: ThrottleConfig = field(default_factory=ThrottleConfig)
    flip_lead_rad: float = math.radians(60.0)
    flip_done_rad: float = math.radians(20.0)
    settle_seconds: float = 0.4
    settle_tolerance_m: float = 0.15
    settle_speed_m_s: float = 0.3
    max_settle_seconds: float = 1.5
    brake_rate_rad_s: float = 1.0
    max_brake_seconds: float = 0.15
    max_arrival_speed_m_s: float = 1.1
    max_arrival_brake_seconds: float = 0.4
    flip_climb_m: float = 0.3
    min_flip_height_m: float = 0.95
    max_rise_seconds: float = 2.0
    reverse_in_case_a: bool = True
    positive_mpc_after_reversed_trajectory: bool = True
    level_while_pushing: bool = True
    position_gain: float = 4.0
    velocity_gain: float = 3.0


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return math.acos(max(-1.0, min(1.0, float(a @ b) / (np.linalg.norm(a) * np.linalg.norm(b)))))


class ScriptedPerchPolicy:
    """The paper's perching pipeline behind SB3's ``predict``.

    Args:
        env: the (wrapped or bare) ``PerchEnv`` this policy drives; read once
            for its constants (action type, control period, rotor curve,
            pad height, inner-loop gains) — during episodes only the
            observation is used.
        config: :class:`ScriptedConfig`.

    Attributes:
        diagnostics: one dict per step of the current episode: ``time_s``,
            ``phase``, ``case``, ``throttle_phase``, ``throttle``, ``t_min``,
            ``mpc_solve_time_s``, ``mpc_status``, ``mpc_feasible``,
            ``plan_solve_time_s``, ``roll_command_rad``/``pitch_command_rad``
            (the plane-relative attitude asked for, before contact).

    """

    def __init__(self, env: Any, config: ScriptedConfig | None = None) -> None:
        base = getattr(env, "unwrapped", env)
        action_type = getattr(base, "action_type", None)
        if action_type not in ("rates", "attitude"):
            raise ValueError(
                f"ScriptedPerchPolicy needs action_type 'rates' or 'attitude', got {action_type!r}"
            )
        self.action_type = action_type
        self.config = config or ScriptedConfig()
        self.dt = float(base.dt)
        params = base.sim.params
        self.curve = float(params.rotor.thrust_curve)
        self.reverse_ratio = float(params.rotor.reverse_thrust_ratio)
        self.pad_height_m = float(base.sim.pad_height_m)
        self.board_half_size_m = float(base.sim.board_half_size_m)
        self.gains = base.sim.gains
        self.diagnostics: list[dict[str, Any]] = []
        self._started = False

    # ----------------------------------------------------------- episode
    def reset(self) -> None:
        """Forget the episode: the next observation starts a new one."""
        self._started = False
        self.diagnostics = []

    def _begin(self, obs: np.ndarray) -> None:
        sin_a, cos_a = (float(v) for v in obs[_INCLINE])
        # Rounded: the observation's float32 sin/cos put 60 deg at 59.9999996 and 120 at
        # 120.0000004, on the wrong side of the paper's case boundaries.
        incline = round(math.degrees(math.atan2(sin_a, cos_a)), INCLINE_DECIMALS)
        self.incline_deg = min(max(incline, 0.0), 180.0)
        self.up = up_in_plane_from(sin_a, cos_a)
        self.rotation = plane_rotation(self.incline_deg)  # plan frame (world, yaw 0) from plane
        self.hover_fraction = min(max(hover_fraction_from_rotors(obs), 0.05), 0.95)
        self.hover_throttle = command_for_fraction(self.hover_fraction, self.curve)
        self.cascade = CascadeController(
            self.hover_fraction,
            self.action_type,
            self.gains,
            reverse_ratio=self.reverse_ratio,
            kp=self.config.position_gain,
            kd=self.config.velocity_gain,
        )
        self.problem_case = PerchProblem(incline_deg=self.incline_deg).case
        self.trajectory_sign = -1 if self.incline_deg > REVERSED_TRAJECTORY_ABOVE_DEG else 1
        reversed_mpc = self.problem_case == "c" or (
            self.problem_case == "a"
            and self.config.reverse_in_case_a
            and not (self.trajectory_sign < 0 and self.config.positive_mpc_after_reversed_trajectory)
        )
        self.mpc_sign = -1 if reversed_mpc else 1
        self.max_specific = GRAVITY / self.hover_fraction  # all rotors at full thrust, m/s^2
        mpc_config = replace(self.config.mpc, dt=self.dt, max_thrust=min(0.9 * self.max_specific, 100.0))
        self.mpc = PerchMpc(self.incline_deg, self.mpc_sign, mpc_config)
        self.throttle = ThrottleController(self.hover_throttle, self.dt, self.config.throttle)
        self.time_s = 0.0
        self.phase_start_s = 0.0
        self.plan: PerchPlan | None = None
        self.plan_time_s = 0.0
        self._new_plan = False
        self.hold_point = np.asarray(obs[_POS], dtype=np.float64).copy()
        self._flip_axis: np.ndarray | None = None
        self._started = True
        if self.trajectory_sign > 0:
            self._plan(obs)
        elif self._height_over_board_edge(self.hold_point) < self.config.min_flip_height_m:
            self._enter("rise")
        else:
            self._start_flip(self.hold_point)

    def _height_over_board_edge(self, p: np.ndarray) -> float:
        """Height (m) of a plane-frame point over the board's lowest edge: at most its height over the floor.

        The observation does not show the floor, but the env keeps the board above it.
        """
        alpha = math.radians(self.incline_deg)
        return float(self.up @ p) + self.board_half_size_m * abs(math.sin(alpha))

    def _start_flip(self, p: np.ndarray) -> None:
        self.hold_point = np.asarray(p, dtype=np.float64) + self.config.flip_climb_m * self.up
        self._enter("flip")

    def _enter(self, phase: str) -> None:
        self.phase, self.phase_start_s = phase, self.time_s

    def _plan(self, obs: np.ndarray) -> None:
        """Plan the MINCO trajectory from the current state to the standoff point."""
        p = self.rotation @ np.asarray(obs[_POS], dtype=np.float64)
        v = self.rotation @ np.asarray(obs[_VEL], dtype=np.float64)
        limits = replace(self.config.limits, max_thrust_m_s2=0.85 * self.max_specific)
        reversed_plan = self.trajectory_sign < 0
        gap = self.config.reversed_standoff_m if reversed_plan else self.config.standoff_m
        drop = self.config.reversed_max_drop_m if reversed_plan else self.config.max_drop_m
        standoff = gap + self.pad_height_m
        min_normal, max_normal = self._end_normal_speeds()
        end_height = float((self.rotation @ np.array([0.0, 0.0, -standoff]))[2])
        problem = PerchProblem(
            min_height_m=min(float(p[2]) - drop, end_height - 0.1),
            incline_deg=self.incline_deg,
            start_distance_m=max(float(-obs[_POS][2]), gap + 0.05),
            standoff_m=standoff,
            # The path keeps the pads at least half the standoff off the surface.
            clearance_m=self.pad_height_m + 0.5 * gap,
            max_terminal_slide_m_s=self._slide_bound(),
            max_terminal_thrust_m_s2=self.config.reversed_max_terminal_thrust_m_s2 if reversed_plan else None,
            max_terminal_normal_speed_m_s=max_normal,
            min_terminal_normal_speed_m_s=min_normal,
            limits=limits,
            mass_kg=1.0,  # unused: the thrust limit is given in m/s^2
        )
        start = np.zeros((3, self.config.planner.s))
        start[:, 0], start[:, 1] = p, v
        began = time.perf_counter()
        self.plan = plan_perch(problem, self.config.planner, start=start)
        self.plan_time_s = time.perf_counter() - began
        self._new_plan = True
        self._enter("trajectory")

    def _end_normal_speeds(self) -> tuple[float, float]:
        """(floor, bound) of the plan's end speed toward the plane, m/s."""
        config = self.config
        if self.trajectory_sign > 0:
            return 0.0, config.terminal_normal_speed_m_s
        if self.mpc_sign > 0:  # a reversed trajectory, then an MPC that can only press on
            return config.steep_min_normal_speed_m_s, config.steep_max_normal_speed_m_s
        return config.reversed_min_normal_speed_m_s, config.terminal_normal_speed_m_s

    def _settled(self, p: np.ndarray, v: np.ndarray) -> bool:
        """Whether the reversed hover after the flip may give way to the plan."""
        waited = self.time_s - self.phase_start_s
        back = (
            float(np.linalg.norm(self.hold_point - p)) < self.config.settle_tolerance_m
            and float(np.linalg.norm(v)) < self.config.settle_speed_m_s
        )
        return waited >= self.config.settle_seconds and (back or waited >= self.config.max_settle_seconds)

    def _slide_bound(self) -> float:
        alpha = math.radians(self.incline_deg)
        pull_off = GRAVITY * math.sin(alpha) * abs(math.cos(alpha))
        return self.config.slide_at_wall_m_s - self.config.slide_lead_s * pull_off

    # --------------------------------------------------------------- act
    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3's ``predict`` for one observation ``(32,)`` (or ``(1, 32)``): ``(action, state)``.

        ``episode_start`` truthy (or the first call) starts a new episode. The
        policy keeps its own phase machine, so ``state`` is handed back as
        given; it is always deterministic.
        """
        obs = np.asarray(observation, dtype=np.float64)
        batched = obs.shape == (1, OBS_SIZE)  # SB3's evaluate_policy hands over a VecEnv of one
        if obs.shape != (OBS_SIZE,) and not batched:
            raise ValueError(
                "ScriptedPerchPolicy drives one env: observation must have shape "
                f"({OBS_SIZE},) or (1, {OBS_SIZE}), got {obs.shape}"
            )
        obs = obs.reshape(OBS_SIZE)
        if episode_start is not None and bool(np.any(episode_start)):
            self.reset()
        if not self._started:
            self._begin(obs)
        action = self._act(obs)
        self.time_s += self.dt
        return (action[None, :] if batched else action), state

    def _act(self, obs: np.ndarray) -> np.ndarray:
        p, v = obs[_POS], obs[_VEL]
        rot = obs[_ROT].reshape(3, 3)
        pads_on = int(np.count_nonzero(obs[_PADS] > 0.5))
        record: dict[str, Any] = {"time_s": self.time_s, "case": self.problem_case}
        if pads_on and self.phase != "throttle":
            self._enter("throttle")
            self.throttle.reset()
        if self.phase == "rise":
            action = self._rise(p, v, rot)
            if action is None:  # high enough: the flip starts now
                action = self._flip(p, v, rot)
        elif self.phase == "flip":
            action = self._flip(p, v, rot)
        elif self.phase == "settle":
            action = self.cascade.track(p, v, rot, self.up, self.hold_point, sign=-1)
            if self._settled(p, v):
                self._plan(obs)
        elif self.phase == "trajectory":
            t = self.time_s - self.phase_start_s
            if t >= self.plan.duration:
                self._enter("brake")
                action = self._brake(p, v, rot, obs, record)
            else:
                action = self._track(t, p, v, rot)
        elif self.phase == "brake":
            action = self._brake(p, v, rot, obs, record)
        elif self.phase == "mpc":
            action = self._mpc(p, v, rot, record)
        else:
            throttle = self.throttle.step(p, v, pads_on)
            fraction = thrust_fraction(throttle, self.curve) if throttle > 0.0 else 0.0
            if self.config.level_while_pushing and self.throttle.phase in ("push", "recover"):
                # While pressing on (perhaps on two guards), turn flat onto all four.
                action = self.cascade.axis_action(fraction * GRAVITY / self.hover_fraction, _PLANE_Z, rot)
            else:
                action = np.array([fraction, 0.0, 0.0, 0.0], dtype=np.float32)
            record.update(throttle=throttle, throttle_phase=self.throttle.phase, t_min=self.throttle.t_min)
        record["phase"] = self.phase
        if self._new_plan:
            record["plan_solve_time_s"], self._new_plan = self.plan_time_s, False
        if self.phase != "throttle":
            record["roll_command_rad"], record["pitch_command_rad"] = plane_roll_pitch(self.cascade.last_axis)
        self.diagnostics.append(record)
        return action

    def _rise(self, p: np.ndarray, v: np.ndarray, rot: np.ndarray) -> np.ndarray | None:
        """Climb until the flip has the height it loses; then flip (an action only while climbing)."""
        config = self.config
        waited = self.time_s - self.phase_start_s
        height = self._height_over_board_edge(p)
        if height >= config.min_flip_height_m or waited >= config.max_rise_seconds:
            self._start_flip(p)
            return None
        margin = config.min_flip_height_m + config.settle_tolerance_m - height
        return self.cascade.track(p, v, rot, self.up, p + margin * self.up, sign=1)

    def _flip(self, p: np.ndarray, v: np.ndarray, rot: np.ndarray) -> np.ndarray:
        """Half turn to the reversed hover attitude, about plane x, toward the board."""
        body_z, target = rot[:, 2], -self.up
        if self._flip_axis is None:
            axis = np.array([1.0, 0.0, 0.0])
            # Turn so that body +z swings through the board's side (plane +z).
            if float(np.cross(body_z, np.array([0.0, 0.0, 1.0])) @ axis) < 0.0:
                axis = -axis
            self._flip_axis = axis
        remaining = _angle(body_z, target)
        if remaining <= self.config.flip_done_rad:
            self._enter("settle")
            return self.cascade.track(p, v, rot, self.up, self.hold_point, sign=-1)
        lead = min(self.config.flip_lead_rad, remaining)
        axis_des = target
        if remaining > self.config.flip_lead_rad:
            axis_des = rotate_about(body_z, self._flip_axis, lead)
        accel = self.cascade.kp * (self.hold_point - p) - self.cascade.kd * v
        thrust = float((accel + GRAVITY * self.up) @ body_z)  # signed: the part the rotors can give now
        return self.cascade.axis_action(thrust, axis_des, rot)

    def _track(self, t: float, p: np.ndarray, v: np.ndarray, rot: np.ndarray) -> np.ndarray:
        ref = self.plan.sample(t)
        ahead = self.plan.sample(t + self.config.attitude_lead_s)
        back = self.rotation.T  # plan frame -> plane frame
        return self.cascade.track(
            p,
            v,
            rot,
            self.up,
            back @ ref.p,
            back @ ref.v,
            back @ ahead.a,
            sign=self.trajectory_sign,
            rates_feedforward=np.asarray(ahead.body_rates),
        )

    def _brake(self, p, v, rot, obs, record) -> np.ndarray:
        """Hold the plane's attitude with the trajectory's thrust until the turn has stopped; then the MPC.

        Where the MPC's thrust can only press the vehicle on (a reversed
        trajectory followed by a positive MPC), the brake also goes on while
        the vehicle would touch too fast, and sets its reversed thrust to
        bring the touch down to ``max_arrival_speed_m_s``.
        """
        config = self.config
        if self.trajectory_sign == self.mpc_sign:
            return self._start_mpc(p, v, rot, record)
        tilt_rate = float(np.linalg.norm(obs[_RATES][:2]))
        waited = self.time_s - self.phase_start_s
        turned = tilt_rate < config.brake_rate_rad_s or waited >= config.max_brake_seconds
        braking = self._braking_thrust(p, v)
        if turned and (braking is None or waited >= config.max_arrival_brake_seconds):
            return self._start_mpc(p, v, rot, record)
        thrust = config.mpc.min_thrust if braking is None else max(braking, config.mpc.min_thrust)
        return self.cascade.axis_action(self.trajectory_sign * thrust, _PLANE_Z, rot)

    def _braking_thrust(self, p: np.ndarray, v: np.ndarray) -> float | None:
        """Reversed thrust (m/s^2) slowing the touch to ``max_arrival_speed_m_s``; None if slow enough.

        The arrival speed is the one the MPC's least push would give: gravity's
        pull toward the plane plus ``mpc.min_thrust``, over the gap left.
        """
        gap = max(-(float(p[2]) + self.pad_height_m), 1e-3)  # pads to the plane, m
        approach = float(v[2])  # toward the plane
        pull = -GRAVITY * float(self.up[2])  # gravity along plane +z
        push = pull + self.mpc_sign * self.config.mpc.min_thrust
        limit = self.config.max_arrival_speed_m_s
        if approach <= 0.0 or approach * approach + 2.0 * push * gap <= limit * limit:
            return None
        allowed = (limit * limit - approach * approach) / (2.0 * gap)  # normal acceleration, toward the plane
        return min(pull - allowed, self.config.mpc.max_thrust)

    def _start_mpc(self, p, v, rot, record) -> np.ndarray:
        self._enter("mpc")
        self.mpc.start()
        return self._mpc(p, v, rot, record)

    def _mpc(self, p: np.ndarray, v: np.ndarray, rot: np.ndarray, record: dict[str, Any]) -> np.ndarray:
        state = np.array([p[2] + self.pad_height_m, v[2], p[1], v[1], p[0], v[0]])
        result = self.mpc.solve(state)
        record.update(
            mpc_solve_time_s=result.solve_time_s, mpc_status=result.status, mpc_feasible=result.feasible
        )
        force = np.array([result.u[2], result.u[1], result.u[0]])  # (x, y, z) of the plane frame
        return self.cascade.force_action(force, rot, sign=self.mpc_sign)
