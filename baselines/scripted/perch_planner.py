"""The perching-trajectory planner: a MINCO trajectory optimised for a perching problem (paper Sec. II-B-1).

:class:`PerchPlanner` solves a :class:`~perch_gym.baselines.scripted.perch_problem.PerchProblem`:
L-BFGS-B over the interior waypoints, (mapped) durations and free terminal
quantities of a :class:`~perch_gym.baselines.scripted.minco.MincoTrajectory`, with the
speed, thrust, tilt-rate and surface-clearance limits as penalties sampled
along each piece. :class:`PerchPlan` is the result, with its flatness-derived
references for the tracking controller; :func:`plan_perch` plans once.

Array conventions are those of :mod:`perch_gym.baselines.scripted.minco`.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.optimize import minimize
from threadpoolctl import ThreadpoolController

from perch_gym.baselines.scripted import flatness, planner_kernel
from perch_gym.baselines.scripted.minco import MincoTrajectory, check_state, grid_tables, system_pattern
from perch_gym.baselines.scripted.perch_problem import PerchProblem
from perch_gym.params import GRAVITY

_E_Z = np.array([0.0, 0.0, 1.0])
# Surface-clearance violations are measured in units of this length.
_DEPTH_SCALE_M = 0.05
# The optimiser sees the terminal velocity (m/s) and thrust (m/s^2) divided by this:
# it evens out the curvature across the decision vector and, measured over inclines
# 0-180 deg and perturbed starts, cuts L-BFGS iterations by ~20-30 % (wall: ~130 -> ~100)
# without landing in worse local minima.
_TERMINAL_SCALE = 3.0


@functools.lru_cache(maxsize=1)
def _blas_threads() -> ThreadpoolController:
    """The BLAS libraries loaded with NumPy and SciPy (found once: the search takes ~2 ms)."""
    return ThreadpoolController()


@dataclass(frozen=True)
class PlannerConfig:
    """Optimiser settings.

    Attributes:
        s: 3 (minimum jerk) or 4 (minimum snap; the terminal jerk is then 0).
        num_pieces: number of polynomial pieces N.
        samples_per_piece: penalty samples per piece (K + 1 points, trapezoidal weights).
        time_weight: rho, cost per second of total duration.
        penalty_weight: weight of the cubic penalty on each normalised violation.
        limit_margin: penalties act from ``(1 - margin)`` of each limit, so the
            optimum sits just inside the limits between samples as well.
        initial_duration_s: total duration of the cold-start guess, s.
        max_iterations: L-BFGS iteration cap.
        gradient_tolerance: L-BFGS projected-gradient tolerance.
        cost_tolerance: L-BFGS relative cost-decrease tolerance (cold start).
        warm_cost_tolerance: the same for warm starts, which begin near the
            optimum and need less polishing (1e-6 leaves the cost within ~1e-4
            relative of a fully converged re-plan at about half the iterations of 1e-7).

    """

    s: int = 3
    num_pieces: int = 2
    samples_per_piece: int = 16
    time_weight: float = 200.0
    penalty_weight: float = 1e6
    limit_margin: float = 0.02
    initial_duration_s: float = 1.5
    max_iterations: int = 300
    gradient_tolerance: float = 1e-5
    cost_tolerance: float = 1e-10
    warm_cost_tolerance: float = 1e-6

    def __post_init__(self) -> None:
        if self.s not in (3, 4):
            raise ValueError(f"s must be 3 or 4, got {self.s!r}")
        if not (1 <= self.num_pieces <= 50):
            raise ValueError(f"num_pieces must be in [1, 50], got {self.num_pieces!r}")
        if not (2 <= self.samples_per_piece <= 1000):
            raise ValueError(f"samples_per_piece must be in [2, 1000], got {self.samples_per_piece!r}")
        if not (0.0 <= self.limit_margin < 0.5):
            raise ValueError(f"limit_margin must be in [0, 0.5), got {self.limit_margin!r}")
        for name in ("time_weight", "penalty_weight", "initial_duration_s"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")


def _duration_map(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Smooth positive map tau -> T and dT/dtau (C^1, T(0) = 1, as in Wang et al.).

    ``T = tau^2/2 + tau + 1`` for tau > 0, ``1 / (tau^2/2 - tau + 1)`` otherwise.
    """
    tau = np.asarray(tau, dtype=float)
    values, slopes = [], []
    for t in tau.ravel().tolist():  # a handful of pieces: scalar maths beats array calls
        if t > 0.0:
            values.append(0.5 * t * t + t + 1.0)
            slopes.append(t + 1.0)
        else:
            den = 0.5 * t * t - t + 1.0
            values.append(1.0 / den)
            slopes.append((1.0 - t) / (den * den))
    return np.array(values).reshape(tau.shape), np.array(slopes).reshape(tau.shape)


def _duration_inverse(duration: np.ndarray) -> np.ndarray:
    """Inverse of :func:`_duration_map`."""
    duration = np.asarray(duration, dtype=float)
    big = duration > 1.0
    d = np.where(big, duration, 1.0 / duration)
    root = np.sqrt(np.maximum(2.0 * d - 1.0, 0.0))
    return np.where(big, root - 1.0, 1.0 - root)


def _cubic(violation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cubic penalty max(v, 0)^3 and its derivative (C^2)."""
    v = np.maximum(violation, 0.0)
    return v * v * v, 3.0 * v * v


class PlanSample(NamedTuple):
    """Reference for the tracking controller at time(s) t (world frame, SI).

    Attributes:
        p: position, m. v: velocity, m/s. a: acceleration, m/s^2. j: jerk, m/s^3.
        thrust: signed mass-normalised collective thrust along body +z, m/s^2.
        quaternion: attitude ``(w, x, y, z)``, body to world.
        body_rates: ``(p, q, r)``, rad/s.

    """

    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    j: np.ndarray
    thrust: np.ndarray
    quaternion: np.ndarray
    body_rates: np.ndarray


@dataclass(frozen=True)
class PerchPlan:
    """An optimised perching trajectory with its flatness-derived references.

    Attributes:
        trajectory: the :class:`MincoTrajectory`.
        problem: the :class:`PerchProblem` it solves.
        decision: optimiser variables (pass the plan as ``warm_start``).
        cost: final objective value.
        iterations: L-BFGS iterations used.
        solve_time_s: wall time of the optimisation, s.
        converged: the optimiser's success flag.

    """

    trajectory: MincoTrajectory
    problem: PerchProblem
    decision: np.ndarray
    cost: float
    iterations: int
    solve_time_s: float
    converged: bool

    @property
    def duration(self) -> float:
        """Total duration, s."""
        return self.trajectory.duration

    @property
    def thrust_sign(self) -> int:
        """Sign of thrust along the whole plan (+1 cases a/b, -1 case c)."""
        return self.problem.thrust_sign

    def sample(self, t: np.ndarray | float) -> PlanSample:
        """Return the references at time(s) t, s; clamped to ``[0, duration]``.

        Args:
            t: scalar or array of times.

        Returns:
            A :class:`PlanSample`; vectors have shape ``t.shape + (3,)``,
            ``thrust`` has ``t.shape`` (m/s^2, signed; multiply by mass for N),
            ``quaternion`` ``t.shape + (4,)``. In case c the plan uses the
            reversed solution throughout (negative thrust, body +z along
            ``-(a + g e_z)``); the tracking controller's two-solution choice
            (:func:`perch_gym.baselines.scripted.flatness.closest_solution`) decides when to flip.

        """
        times = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        p, v, a, j = (self.trajectory.evaluate(times, order) for order in range(4))
        state = flatness.flat_to_state(a, j, self.problem.yaw_rad, 0.0, thrust_sign=self.thrust_sign)
        return PlanSample(p, v, a, j, state.thrust, state.quaternion, state.body_rates)


class PerchPlanner:
    """Optimises perching trajectories for one :class:`PerchProblem`.

    Decision vector: interior waypoints (3 (N - 1), world frame), duration
    parameters tau (N, mapped by :func:`_duration_map`), the terminal
    velocity in plane x, y, z (3; the z component, towards the surface, boxed
    in ``[0, max_terminal_normal_speed]``) and the terminal thrust magnitude
    (1, boxed inside the thrust limits); L-BFGS-B handles the boxes. The
    terminal acceleration is ``f_T d - g e_z`` with ``d`` the required thrust
    direction, so the terminal attitude holds exactly for any decision.
    L-BFGS-B runs on this vector with the four terminal entries divided by
    ``_TERMINAL_SCALE`` (better conditioned); :attr:`PerchPlan.decision` and
    :meth:`objective` use the unscaled vector.

    Objective: ``J + rho * sum(T) + w * sum_samples dt * sum_k max(g_k, 0)^3``
    over the normalised violations g_k of the speed, thrust (min and max),
    tilt-rate, surface-clearance and least-height limits.

    Args:
        problem: the perching problem.
        config: optimiser settings (defaults: :class:`PlannerConfig`).

    """

    def __init__(self, problem: PerchProblem, config: PlannerConfig | None = None) -> None:
        self.problem = problem
        self.config = config if config is not None else PlannerConfig()
        margin = 1.0 - self.config.limit_margin
        limits = problem.limits
        self._max_thrust = problem.max_thrust()
        self._speed2 = (margin * limits.max_speed_m_s) ** 2
        self._thrust_hi2 = (margin * self._max_thrust) ** 2
        self._thrust_lo2 = (limits.min_thrust_m_s2 / margin) ** 2
        self._rate2 = (margin * limits.max_tilt_rate_rad_s) ** 2
        terminal_min, terminal_max = limits.min_thrust_m_s2 / margin**2, margin**2 * self._max_thrust
        if problem.max_terminal_thrust_m_s2 is not None:
            terminal_max = max(terminal_min, min(terminal_max, problem.max_terminal_thrust_m_s2))
        self._terminal_thrust = (terminal_min, terminal_max)
        rot = problem.rotation
        self._rotation = rot
        self._direction = problem.thrust_direction
        self._plane_normal = rot[:, 2]
        self._surface_offset = float(self._plane_normal @ np.asarray(problem.plane_centre, dtype=float))
        self._end = problem.end_position()
        pieces = self.config.num_pieces
        self._n_q = 3 * (pieces - 1)
        # Normalised violations = scale * (depth, |v|^2, |u|^2, |u|^2, rate^2, height) + offset:
        # clearance, speed, thrust max, thrust min, tilt rate, least height.
        self._violation_scale = np.array(
            [
                1.0 / _DEPTH_SCALE_M,
                1.0 / self._speed2,
                1.0 / self._thrust_hi2,
                -1.0 / self._thrust_lo2,
                1.0 / self._rate2,
                -1.0 / _DEPTH_SCALE_M,
            ]
        )
        depth_offset = (problem.clearance_m - self._surface_offset) / _DEPTH_SCALE_M
        floor = -1e3 if problem.min_height_m is None else problem.min_height_m
        self._violation_offset = np.array([depth_offset, -1.0, -1.0, 1.0, -1.0, floor / _DEPTH_SCALE_M])
        k = self.config.samples_per_piece
        unit, fractions = grid_tables(k, 4, 2 * self.config.s)
        trapezoid = np.ones(k + 1)
        trapezoid[[0, -1]] = 0.5
        step = self.config.penalty_weight * trapezoid / k  # dP/dT per unit phi, per sample
        unit_t = np.ascontiguousarray(unit[:, :4].reshape(-1, 2 * self.config.s).T)
        self._penalty_tables = (step, fractions, unit_t)
        self._kernel_tables = planner_kernel.ObjectiveTables(
            s=self.config.s,
            pieces=pieces,
            n_q=self._n_q,
            end=np.ascontiguousarray(self._end, dtype=float),
            rotation=np.ascontiguousarray(rot, dtype=float),
            direction=np.ascontiguousarray(self._direction, dtype=float),
            gravity=float(GRAVITY),
            time_weight=float(self.config.time_weight),
            unit=np.ascontiguousarray(unit, dtype=float),
            fractions=np.ascontiguousarray(fractions, dtype=float),
            step=step,
            plane_normal=np.ascontiguousarray(self._plane_normal, dtype=float),
            violation_scale=self._violation_scale,
            violation_offset=self._violation_offset,
            **system_pattern(self.config.s, pieces)._asdict(),  # by name: the field order may differ
        )

    # ---- decision vector ----------------------------------------------------

    def hover_state(self, position: np.ndarray | None = None) -> np.ndarray:
        """``(3, s)`` hover head state at ``position`` (default: the problem's start)."""
        head = np.zeros((3, self.config.s))
        head[:, 0] = self.problem.start_position() if position is None else np.asarray(position, dtype=float)
        return head

    def initial_guess(self, head: np.ndarray) -> np.ndarray:
        """Cold-start decision: straight-line waypoints, equal durations, mid thrust."""
        pieces = self.config.num_pieces
        frac = np.arange(1, pieces) / pieces
        waypoints = head[:, :1] + (self._end - head[:, 0])[:, None] * frac[None, :]
        tau = _duration_inverse(np.full(pieces, self.config.initial_duration_s / pieces))
        lo, hi = self._terminal_thrust
        problem = self.problem
        normal = 0.5 * (problem.min_terminal_normal_speed_m_s + problem.max_terminal_normal_speed_m_s)
        terminal = [0.0, 0.0, normal, 0.5 * (lo + hi)]
        return np.concatenate([waypoints.ravel(), tau, terminal])

    def bounds(self) -> list[tuple[float | None, float | None]]:
        """L-BFGS-B boxes: free waypoints and tau; boxed normal speed and thrust."""
        free = [(None, None)] * (self._n_q + self.config.num_pieces + 1)
        slide = (None, self.problem.max_terminal_slide_m_s)
        normal = (self.problem.min_terminal_normal_speed_m_s, self.problem.max_terminal_normal_speed_m_s)
        return free + [slide, normal, self._terminal_thrust]

    def _unpack(self, x: np.ndarray) -> tuple[np.ndarray, ...]:
        pieces, n_q = self.config.num_pieces, self._n_q
        waypoints = x[:n_q].reshape(3, pieces - 1)
        durations, slope = _duration_map(x[n_q : n_q + pieces])
        terminal = x[n_q + pieces :]
        return waypoints, durations, slope, terminal

    def _tail(self, terminal: np.ndarray) -> np.ndarray:
        """Tail state from the plane-frame end velocity (3) and thrust magnitude (1)."""
        tail = np.zeros((3, self.config.s))
        tail[:, 0] = self._end
        tail[:, 1] = self._rotation @ terminal[:3]
        tail[:, 2] = terminal[3] * self._direction - GRAVITY * _E_Z
        return tail

    def trajectory(self, x: np.ndarray, head: np.ndarray) -> MincoTrajectory:
        """Build the MINCO trajectory for decision ``x`` from ``head`` (3, s)."""
        waypoints, durations, _, terminal = self._unpack(np.asarray(x, dtype=float))
        tail = self._tail(terminal)
        return MincoTrajectory(head, tail, waypoints, durations, self.config.s)

    # ---- penalties ---------------------------------------------------------------

    def _sample_penalty(
        self, values: np.ndarray, weights: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per-sample penalty and its gradient wrt (p, v, a, j).

        Args:
            values: ``(..., 4+, 3)`` position, velocity, acceleration, jerk.
            weights: optional ``(...)`` factors applied to the gradient only.

        Returns:
            ``(phi (...), grad (..., 4, 3))`` before the penalty weight.

        """
        lead = values.shape[:-2]
        flat = values.reshape(-1, values.shape[-2], 3)
        # Rows p, v, u = a + g e_z (mass-normalised thrust vector), j; their Gram matrix
        # holds every dot product the limits need.
        state = flat[:, :4].copy()
        state[:, 2, 2] += GRAVITY
        gram = state @ state.transpose(0, 2, 1)
        f2, ju, jj = gram[:, 2, 2], gram[:, 3, 2], gram[:, 3, 3]
        inv = 1.0 / f2
        # Quantities whose affine images are the normalised violations: depth, |v|^2,
        # |u|^2 (max and min thrust) and the tilt rate^2 = |d/dt (u / |u|)|^2
        # = (|j|^2 - (j . u)^2 / f2) / f2.
        raw = np.empty((flat.shape[0], 6))
        raw[:, 0] = state[:, 0] @ self._plane_normal
        raw[:, 1] = gram[:, 1, 1]
        raw[:, 2] = f2
        raw[:, 3] = f2
        raw[:, 4] = (jj - ju * ju * inv) * inv
        raw[:, 5] = state[:, 0, 2]
        phi, dphi = _cubic(raw * self._violation_scale + self._violation_offset)
        scale = self._violation_scale if weights is None else weights.reshape(-1, 1) * self._violation_scale
        dphi *= scale
        # grad_d = sum_e (dphi/dG_de + dphi/dG_ed) state_e for the Gram entries used.
        w_rate = dphi[:, 4] * inv
        coupling = -2.0 * w_rate * ju * inv
        sym = np.zeros((flat.shape[0], 4, 4))
        sym[:, 1, 1] = 2.0 * dphi[:, 1]
        sym[:, 2, 2] = 2.0 * (dphi[:, 2] + dphi[:, 3]) + 2.0 * w_rate * inv * (2.0 * ju * ju * inv - jj)
        sym[:, 2, 3] = coupling
        sym[:, 3, 2] = coupling
        sym[:, 3, 3] = 2.0 * w_rate
        grad = sym @ state
        grad[:, 0] = dphi[:, :1] * self._plane_normal
        grad[:, 0, 2] += dphi[:, 5]
        return phi.sum(axis=-1).reshape(lead), grad.reshape(lead + (4, 3))

    def penalty(self, traj: MincoTrajectory) -> tuple[float, np.ndarray, np.ndarray]:
        """Weighted, time-integrated penalty and its partial gradients.

        Returns:
            ``(P, dP/dc (N, 2s, 3), dP/dT (N,))`` (partials, for
            :meth:`MincoTrajectory.propagate_gradient`).

        """
        values = traj.grid_values(self.config.samples_per_piece, 4)
        durations = traj.durations
        step, fractions, unit_t = self._penalty_tables
        # Sample (i, j) weighs omega_ij = durations[i] * step[j] in the integral.
        phi, grad = self._sample_penalty(values, durations[:, None] * step)
        # A piece scaled to unit time has dP/d(c_m T^m) = sum_jd unit[j, d, m] T^-d dP/dp^(d)_ij.
        scaled = (grad * traj.inverse_powers[:, None, :4, None]).reshape(durations.size, -1, 3)
        grad_c = (unit_t @ scaled) * traj.powers[:, :, None]
        # d/dT_i through the sample times t = frac T_i: dphi/dt = grad . next derivative.
        dphi_dt = np.einsum("ikdx,ikdx->ik", grad, values[:, :, 1:5])
        per_piece = phi @ step
        return float(durations @ per_piece), grad_c, per_piece + dphi_dt @ fractions

    # ---- objective ------------------------------------------------------------------

    def objective(self, x: np.ndarray, head: np.ndarray) -> tuple[float, np.ndarray]:
        """Cost and exact gradient at decision ``x`` from ``head`` (3, s): compiled.

        The same as :meth:`objective_reference` to rounding, in one compiled call
        (:mod:`perch_gym.baselines.scripted.planner_kernel`); L-BFGS-B calls this.
        """
        x = np.ascontiguousarray(x, dtype=float)
        head = np.ascontiguousarray(head, dtype=float)
        value, grad = planner_kernel.objective(x, head, self._kernel_tables)
        return float(value), grad

    def objective_reference(self, x: np.ndarray, head: np.ndarray) -> tuple[float, np.ndarray]:
        """Cost and exact gradient at decision ``x`` from ``head`` (3, s), step by step in NumPy."""
        waypoints, durations, slope, terminal = self._unpack(x)
        tail = self._tail(terminal)
        s = self.config.s
        traj = MincoTrajectory.unchecked(head, tail, waypoints, durations, s)
        effort, q_high, effort_t = traj.effort_terms()
        pen, grad_c, pen_t = self.penalty(traj)
        grad_c[:, s:] += 2.0 * q_high
        rho = self.config.time_weight
        adjoint, total_t = traj.adjoint(grad_c, effort_t + pen_t + rho)
        tail_rows = traj.tail_rows
        grad = np.concatenate(
            [
                adjoint[traj.waypoint_rows].T.ravel(),
                total_t * slope,
                self._rotation.T @ adjoint[tail_rows[1]],
                [adjoint[tail_rows[2]] @ self._direction],
            ]
        )
        return effort + rho * float(durations.sum()) + pen, grad

    def plan(self, start: np.ndarray | None = None, warm_start: PerchPlan | None = None) -> PerchPlan:
        """Optimise a perching trajectory.

        Args:
            start: ``(3,)`` hover start position or ``(3, s)`` full start
                state; default: hover at the problem's start.
            warm_start: a previous plan of the same configuration whose
                decision vector seeds the optimiser.

        Returns:
            The :class:`PerchPlan`.

        """
        head = self._head(start)
        if warm_start is not None:
            x0 = np.asarray(warm_start.decision, dtype=float)
            if x0.shape != (self._n_q + self.config.num_pieces + 4,):
                raise ValueError("warm_start comes from a planner with a different num_pieces")
        else:
            x0 = self.initial_guess(head)
        began = time.perf_counter()
        scale = np.ones(x0.size)
        scale[-4:] = _TERMINAL_SCALE

        def scaled_objective(z: np.ndarray, head: np.ndarray) -> tuple[float, np.ndarray]:
            value, grad = self.objective(z * scale, head)
            return value, grad * scale

        bounds = [
            (None if lo is None else lo / k, None if hi is None else hi / k)
            for (lo, hi), k in zip(self.bounds(), scale)
        ]
        # One BLAS thread while optimising: every BLAS call here is tiny, and the
        # OpenBLAS pools of NumPy and of SciPy (the L-BFGS-B and banded solves)
        # otherwise hand them to worker threads that wait on each other; on 2 cores
        # busy with other work that made a plan 5-15x slower (docs/performance.md).
        config = self.config
        with _blas_threads().limit(limits=1, user_api="blas"):
            result = minimize(
                scaled_objective,
                x0 / scale,
                args=(head,),
                jac=True,
                method="L-BFGS-B",
                bounds=bounds,
                options={
                    "maxiter": config.max_iterations,
                    "gtol": config.gradient_tolerance,
                    "ftol": config.cost_tolerance if warm_start is None else config.warm_cost_tolerance,
                    "maxcor": 10,
                },
            )
        elapsed = time.perf_counter() - began
        decision = result.x * scale
        return PerchPlan(
            trajectory=self.trajectory(decision, head),
            problem=self.problem,
            decision=decision,
            cost=float(result.fun),
            iterations=int(result.nit),
            solve_time_s=elapsed,
            converged=bool(result.success),
        )

    def _head(self, start: np.ndarray | None) -> np.ndarray:
        if start is None:
            return self.hover_state()
        start = np.asarray(start, dtype=float)
        if start.shape == (3,):
            return self.hover_state(start)
        return check_state("start", start, self.config.s)


def plan_perch(
    problem: PerchProblem,
    config: PlannerConfig | None = None,
    start: np.ndarray | None = None,
    warm_start: PerchPlan | None = None,
) -> PerchPlan:
    """Plan once: ``PerchPlanner(problem, config).plan(start, warm_start)``."""
    return PerchPlanner(problem, config).plan(start, warm_start)
