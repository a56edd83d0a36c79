"""The perching-adjustment MPC of the paper (Sec. II-B-2, eqs. (1)-(7)) on OSQP.

State (eq. 1), in the plane frame: ``x = [d_z v_z d_y v_y d_x v_x]``; here
``d_z`` is the guard pads' height over the board along plane +z (0 when they
touch, negative while approaching), so the terminal box (7b)
``0 <= d_z(n) <= d_z_max`` asks for contact. Input (eq. 2): the thrust
acceleration vector in the plane frame,
``u = a_T [cos(theta) cos(phi), sin(phi) cos(theta), -sin(theta)]``
(components z, y, x). Model (eq. 3): a double integrator with the incline's
gravity components, discretised exactly (zero-order hold) at the cycle ``dt``.

The problem (7a)-(7j) minimises ``U^T U`` over the remaining inputs of a
shrinking horizon of ``n`` cycles. With the sign ``s`` of ``a_T`` fixed per
case, every bound is linear in ``u`` (sufficient conditions, so a solution
always satisfies the original bounds):

- (7h) ``s u_z >= |a_T|min`` gives ``|a_T| >= |a_T|min``;
  ``s u_z <= |a_T|max / sqrt(1 + tan^2 phi_max + tan^2 theta_max)`` together
  with the cones below gives ``|a_T| <= |a_T|max``;
- (7i) ``|u_y| <= tan(phi_max) s u_z`` is ``|phi| <= phi_max``;
- (7j) ``|u_x| <= tan(theta_max) s u_z`` bounds ``|tan theta| <= tan(theta_max)
  cos(phi)``, inside ``|theta| <= theta_max``;
- (7f)-(7g) zero roll and pitch on the last input: ``u_y = u_x = 0`` there.

The QP is sparse in (states, inputs, slacks) and set up once; each cycle only
the bounds change (the measured state pins ``x_k``; inputs before ``k`` are
fixed to zero), and OSQP warm-starts from the previous solution. The terminal
boxes (7b)-(7e) are softened by slacks with heavy weights, so a cycle that
cannot meet them still returns the least-violating input and says so in its
:class:`MpcResult` — never an exception, never NaN.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from perch_gym.control.cascade import plane_roll_pitch
from perch_gym.params import GRAVITY
from perch_gym.util.validation import check_number

STATE_SIZE, INPUT_SIZE = 6, 3
# Input components, paper order (eq. 2): along plane z, y, x.
U_Z, U_Y, U_X = 0, 1, 2
# Terminal-box components of the state (7b)-(7e): d_z, v_z, d_y, d_x.
TERMINAL_STATES = (0, 1, 2, 4)


@dataclass(frozen=True)
class MpcConfig:
    """Horizon, bounds (7b)-(7j) and solver settings of the perching MPC.

    Attributes:
        dt: cycle interval, s (the env's control period by default).
        horizon: n, the number of cycles of the adjustment.
        min_horizon: once fewer cycles remain, the horizon stops shrinking
            (the vehicle has not touched yet: keep adjusting).
        dz_max: (7b) pads at most this far past the surface at the end, m.
        vz_max: (7c) normal approach speed at the end in ``[0, vz_max]``, m/s.
        dy_limit, dx_limit: (7d)-(7e) end position within +- this of the
            board centre along plane y and x, m.
        min_thrust, max_thrust: (7h) bounds on ``|a_T|``, m/s^2 (the case's
            sign is applied by :class:`PerchMpc`).
        max_roll_rad, max_pitch_rad: (7i)-(7j).
        level_cycles: (7f)-(7g) extended: zero roll and pitch on this many
            last inputs, not only the last one — the attitude loop needs about
            0.1 s to level the vehicle, and a tilted touch lands on two guards.
        vz_min: lower end of the (7c) box (the paper's is 0): a positive
            floor makes the contact happen at the horizon's end, not later.
        slack_weight: quadratic weight of the terminal slacks.
        slack_penalty: linear weight of the terminal slacks (an exact penalty:
            above the inputs' marginal cost, the box is met whenever it can be).
        eps: OSQP's absolute and relative tolerance.
        max_iterations: OSQP's iteration cap.

    """

    dt: float = 0.01
    horizon: int = 40
    min_horizon: int = 10
    dz_max: float = 0.02
    vz_min: float = 0.2
    vz_max: float = 0.6
    level_cycles: int = 10
    dy_limit: float = 0.4
    dx_limit: float = 0.4
    min_thrust: float = 1.5
    max_thrust: float = 20.0
    max_roll_rad: float = math.radians(5.0)
    max_pitch_rad: float = math.radians(5.0)
    slack_weight: float = 1e4
    slack_penalty: float = 1e3
    eps: float = 1e-4
    max_iterations: int = 4000

    def __post_init__(self) -> None:
        checks = {
            "dt": (1e-3, 0.2),
            "dz_max": (0.0, 0.2),
            "vz_max": (0.0, 1.5),
            "dy_limit": (0.0, 1.0),
            "dx_limit": (0.0, 1.0),
            "min_thrust": (0.0, 50.0),
            "max_thrust": (0.1, 100.0),
            "max_roll_rad": (0.0, 1.4),
            "max_pitch_rad": (0.0, 1.4),
            "slack_weight": (1.0, 1e9),
            "slack_penalty": (0.0, 1e9),
            "eps": (1e-8, 1e-2),
        }
        for name, (lo, hi) in checks.items():
            check_number(name, getattr(self, name), lo, hi)
        if not (2 <= self.horizon <= 500):
            raise ValueError(f"horizon must be in [2, 500], got {self.horizon!r}")
        if not (1 <= self.level_cycles <= self.horizon):
            raise ValueError(
                f"level_cycles must be in [1, horizon={self.horizon}], got {self.level_cycles!r}"
            )
        if not (0.0 <= self.vz_min <= self.vz_max):
            raise ValueError(f"vz_min must be in [0, vz_max={self.vz_max}], got {self.vz_min!r}")
        if not (1 <= self.min_horizon <= self.horizon):
            raise ValueError(f"min_horizon must be in [1, horizon={self.horizon}], got {self.min_horizon!r}")
        if self.min_thrust >= self.thrust_cap():
            raise ValueError(
                f"min_thrust={self.min_thrust} must be below the linear cap {self.thrust_cap():.3f} "
                "of max_thrust at the tilt limits"
            )

    def thrust_cap(self) -> float:
        """Linear upper bound on ``s u_z`` that keeps ``|a_T| <= max_thrust`` inside the tilt cones."""
        tan_r, tan_p = math.tan(self.max_roll_rad), math.tan(self.max_pitch_rad)
        return self.max_thrust / math.sqrt(1.0 + tan_r * tan_r + tan_p * tan_p)


@dataclass(frozen=True)
class MpcResult:
    """One cycle's answer.

    Attributes:
        u: the first input, plane-frame thrust acceleration ``(u_z, u_y, u_x)``, m/s^2.
        thrust: signed ``a_T``, m/s^2. roll, pitch: ``phi``, ``theta`` of ``u``, rad.
        predicted_end: ``x(n|k)``. slack: terminal-box violation per
            (d_z, v_z, d_y, d_x) of the prediction (0 = met).
        feasible: the terminal boxes are met without slack (to 1e-4).
        status: OSQP's status string ("solved", ...); "fallback" when OSQP
            gave no usable answer and the last good plan (or a safe input) was used.
        solve_time_s: wall time of the cycle (update + solve), s.
        remaining: cycles left in the horizon.
        inputs: the whole remaining input plan ``(remaining, 3)``, first row ``u``.

    """

    u: np.ndarray
    thrust: float
    roll: float
    pitch: float
    predicted_end: np.ndarray
    slack: np.ndarray
    feasible: bool
    status: str
    solve_time_s: float
    remaining: int
    inputs: np.ndarray


def discrete_model(incline_deg: float, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, d) of eq. (4): ``x+ = A x + B u + d`` (exact for piecewise-constant inputs)."""
    alpha = math.radians(incline_deg)
    pair_a = np.array([[1.0, dt], [0.0, 1.0]])
    pair_b = np.array([0.5 * dt * dt, dt])
    a = np.kron(np.eye(3), pair_a)
    b = np.zeros((STATE_SIZE, INPUT_SIZE))
    # u_z drives (d_z, v_z), u_y (d_y, v_y), u_x (d_x, v_x).
    for k in range(3):
        b[2 * k : 2 * k + 2, k] = pair_b
    gravity = np.array([-GRAVITY * math.cos(alpha), GRAVITY * math.sin(alpha), 0.0])  # z, y, x
    d = b @ gravity
    return a, b, d


def input_attitude(u: np.ndarray, sign: int) -> tuple[float, float, float]:
    """(a_T, phi, theta) of a plane-frame input ``u = (u_z, u_y, u_x)`` flown with thrust sign ``sign``."""
    magnitude = float(np.linalg.norm(u))
    if magnitude < 1e-12:
        return 0.0, 0.0, 0.0
    axis = sign * np.asarray(u)[::-1] / magnitude  # body +z in the plane frame, (x, y, z)
    roll, pitch = plane_roll_pitch(axis)
    return sign * magnitude, roll, pitch


class PerchMpc:
    """The shrinking-horizon perching MPC for one incline and thrust sign.

    Args:
        incline_deg: plane incline alpha, deg.
        thrust_sign: +1 (case b) or -1 (cases a and c: ``a_T`` bounds both negative).
        config: :class:`MpcConfig`.

    Call :meth:`start` when the adjustment begins and :meth:`solve` once per cycle.

    """

    def __init__(self, incline_deg: float, thrust_sign: int, config: MpcConfig | None = None) -> None:
        if thrust_sign not in (1, -1):
            raise ValueError(f"thrust_sign must be +1 or -1, got {thrust_sign!r}")
        if not (math.isfinite(incline_deg) and 0.0 <= incline_deg <= 180.0):
            raise ValueError(f"incline_deg must be in [0, 180], got {incline_deg!r}")
        self.config = config or MpcConfig()
        self.incline_deg, self.sign = float(incline_deg), int(thrust_sign)
        self.a, self.b, self.d = discrete_model(incline_deg, self.config.dt)
        self._build()
        self.cycle = 0
        self._last_inputs: np.ndarray | None = None

    # -------------------------------------------------------------- layout
    def _u(self, j: int) -> int:
        return INPUT_SIZE * j

    def _build(self) -> None:
        """Condensed QP over the inputs (absolute cycle index) and the terminal slacks.

        The end state is ``x(n) = A^(n-k) x(k) + sum_{j>=k} A^(n-1-j) (B u_j + d)``;
        the coefficient of ``u_j`` does not depend on the current cycle ``k``, so
        the constraint matrix is fixed and each cycle moves only the bounds: the
        inputs before ``k`` are pinned to zero and the measured state enters
        through the constant term.
        """
        c, n = self.config, self.config.horizon
        self._s0 = INPUT_SIZE * n
        n_slack = len(TERMINAL_STATES)
        size = self._s0 + n_slack
        diag = np.ones(size)  # (7a): U^T I U
        diag[self._s0 :] = c.slack_weight
        q = np.zeros(size)
        q[self._s0 :] = c.slack_penalty  # linear term: an exact penalty on the violation
        # Powers A^m for m = 0..n, and the coefficient of u_j in x(n).
        self._powers = [np.linalg.matrix_power(self.a, m) for m in range(n + 1)]
        # Gravity's part of x(n) from cycle k: sum_{m < n-k} A^m d.
        self._drift = [
            sum((self._powers[m] @ self.d for m in range(n - k)), np.zeros(STATE_SIZE)) for k in range(n + 1)
        ]
        gain = np.zeros((STATE_SIZE, self._s0))
        for j in range(n):
            gain[:, self._u(j) : self._u(j) + INPUT_SIZE] = self._powers[n - 1 - j] @ self.b
        self._terminal_gain = gain
        # Rows: every input (to pin past inputs and the last input's tilt), per-input
        # cones, terminal boxes with slacks (x + s >= lo, x - s <= hi), slacks >= 0.
        tan_r, tan_p = math.tan(c.max_roll_rad), math.tan(c.max_pitch_rad)
        cone = sp.lil_matrix((5 * n, size))
        for j in range(n):
            r, u = 5 * j, self._u(j)
            cone[r, u + U_Z] = self.sign
            cone[r + 1, u + U_Y], cone[r + 1, u + U_Z] = 1.0, -tan_r * self.sign
            cone[r + 2, u + U_Y], cone[r + 2, u + U_Z] = 1.0, tan_r * self.sign
            cone[r + 3, u + U_X], cone[r + 3, u + U_Z] = 1.0, -tan_p * self.sign
            cone[r + 4, u + U_X], cone[r + 4, u + U_Z] = 1.0, tan_p * self.sign
        term = sp.lil_matrix((3 * n_slack, size))
        for i, state in enumerate(TERMINAL_STATES):
            row = sp.lil_matrix(np.where(np.abs(gain[state]) > 0.0, gain[state], 0.0))
            term[2 * i, : self._s0] = row
            term[2 * i + 1, : self._s0] = row
            term[2 * i, self._s0 + i], term[2 * i + 1, self._s0 + i] = 1.0, -1.0
            term[2 * n_slack + i, self._s0 + i] = 1.0
        self._matrix = sp.vstack([sp.eye(self._s0, size), cone, term], format="csc")
        self._rows_cone = self._s0
        self._rows_term = self._rows_cone + 5 * n
        lo, hi = self._bounds(0, np.zeros(STATE_SIZE))
        self._solver = osqp.OSQP()
        self._solver.setup(
            sp.diags(diag, format="csc"),
            q,
            self._matrix,
            lo,
            hi,
            verbose=False,
            warm_starting=True,
            polishing=False,
            eps_abs=c.eps,
            eps_rel=c.eps,
            max_iter=c.max_iterations,
        )

    def terminal_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) of (d_z, v_z, d_y, d_x) at the end: (7b)-(7e)."""
        c = self.config
        lo = np.array([0.0, c.vz_min, -c.dy_limit, -c.dx_limit])
        hi = np.array([c.dz_max, c.vz_max, c.dy_limit, c.dx_limit])
        return lo, hi

    def free_end(self, k: int, state: np.ndarray) -> np.ndarray:
        """x(n) from cycle ``k``'s state with all remaining inputs zero: the constant term."""
        return self._powers[self.config.horizon - k] @ state + self._drift[k]

    def _bounds(self, k: int, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c, n = self.config, self.config.horizon
        lo = np.full(self._matrix.shape[0], -np.inf)
        hi = np.full(self._matrix.shape[0], np.inf)
        lo[: self._u(k)] = 0.0  # inputs already applied: not decision variables any more
        hi[: self._u(k)] = 0.0
        for j in range(max(n - c.level_cycles, 0), n):  # (7f)-(7g): level on the last inputs
            last = self._u(j)
            lo[last + U_Y : last + U_X + 1] = 0.0
            hi[last + U_Y : last + U_X + 1] = 0.0
        cap = c.thrust_cap()
        r = self._rows_cone + 5 * k
        lo[r : self._rows_term : 5] = c.min_thrust
        hi[r : self._rows_term : 5] = cap
        hi[r + 1 : self._rows_term : 5] = 0.0
        lo[r + 2 : self._rows_term : 5] = 0.0
        hi[r + 3 : self._rows_term : 5] = 0.0
        lo[r + 4 : self._rows_term : 5] = 0.0
        offset = self.free_end(k, state)[list(TERMINAL_STATES)]
        t_lo, t_hi = self.terminal_box()
        m = len(TERMINAL_STATES)
        term = self._rows_term
        lo[term : term + 2 * m : 2] = t_lo - offset
        hi[term + 1 : term + 2 * m : 2] = t_hi - offset
        lo[term + 2 * m : term + 3 * m] = 0.0
        return lo, hi

    # ---------------------------------------------------------------- run
    def start(self) -> None:
        """Begin a new adjustment: the full horizon of ``n`` cycles."""
        self.cycle = 0
        self._last_inputs = None

    @property
    def remaining(self) -> int:
        """Cycles left, never fewer than ``min_horizon``."""
        return max(self.config.horizon - self.cycle, self.config.min_horizon)

    def solve(self, state: np.ndarray) -> MpcResult:
        """One cycle from the measured plane-frame state ``[d_z v_z d_y v_y d_x v_x]``; advances the cycle."""
        began = time.perf_counter()
        state = np.asarray(state, dtype=np.float64)
        n = self.config.horizon
        k = n - self.remaining
        if state.shape != (STATE_SIZE,) or not np.all(np.isfinite(state)):
            return self._fallback(k, state, "bad state", began)
        lo, hi = self._bounds(k, state)
        self._solver.update(l=lo, u=hi)
        result = self._solver.solve(raise_error=False)  # a failed solve is reported, not raised
        status = str(result.info.status)
        x = result.x
        usable = result.info.status_val in (1, 2) and x is not None and np.all(np.isfinite(x))
        if not usable:
            return self._fallback(k, state, status, began)
        inputs = x[: self._s0].reshape(n, INPUT_SIZE)[k:]
        self._last_inputs = inputs.copy()
        end = self.free_end(k, state) + self._terminal_gain @ x[: self._s0]
        return self._result(inputs, end, x[self._s0 :], status, k, began)

    def _result(self, inputs, end, slack, status, k, began) -> MpcResult:
        slack = np.maximum(np.asarray(slack, dtype=np.float64), 0.0)
        inputs = np.atleast_2d(np.asarray(inputs, dtype=np.float64))
        u = inputs[0]
        thrust, roll, pitch = input_attitude(u, self.sign)
        self.cycle += 1
        return MpcResult(
            u=u.copy(),
            thrust=thrust,
            roll=roll,
            pitch=pitch,
            predicted_end=np.asarray(end, dtype=np.float64).copy(),
            slack=slack,
            feasible=bool(np.all(slack < 1e-4)),
            status=status,
            solve_time_s=time.perf_counter() - began,
            remaining=self.config.horizon - k,
            inputs=inputs.copy(),
        )

    def _fallback(self, k: int, state: np.ndarray, status: str, began: float) -> MpcResult:
        """The next input of the last good plan, else level flight at the least thrust of the case."""
        if self._last_inputs is not None and len(self._last_inputs) > 1:
            self._last_inputs = self._last_inputs[1:]
            u = self._last_inputs
        else:
            u = np.array([[self.sign * self.config.min_thrust, 0.0, 0.0]])
        nan_free = np.nan_to_num(state, nan=0.0, posinf=0.0, neginf=0.0)
        return self._result(
            u, nan_free, np.full(len(TERMINAL_STATES), np.inf), f"fallback ({status})", k, began
        )
