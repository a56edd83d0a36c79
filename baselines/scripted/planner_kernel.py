"""The perching planner's objective, compiled: one call from decision vector to cost and gradient.

:meth:`PerchPlanner.objective_reference
<perch_gym.baselines.scripted.perch_planner.PerchPlanner.objective_reference>`
computes the cost step by step through :class:`~perch_gym.baselines.scripted.minco.MincoTrajectory`;
that is the version to read. L-BFGS-B calls the objective some 20-300 times a
plan, and there each of its ~40 small NumPy calls costs more than its
arithmetic, so the optimiser calls :func:`objective` instead: the same
formulas in one numba-compiled pass (MINCO solve by dense LU with partial
pivoting, closed-form effort, sampled penalties, adjoint solve). Both agree to
rounding (``tests/test_perch_planner.py``).

The constants come in one :class:`ObjectiveTables`, built once per planner.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

# Compiled whether or not the physics can link MuJoCo (perch_gym.util.jit): nothing here calls it.
# NUMBA_DISABLE_JIT=1 still runs it as Python.
jit = numba.njit(cache=True, nogil=True)


class ObjectiveTables(NamedTuple):
    """Everything constant in the objective of one planner (arrays float64 or int64).

    Attributes:
        s, pieces, n_q: MINCO order, piece count N and interior waypoint entries 3 (N - 1).
        end: ``(3,)`` end position. rotation: ``(3, 3)`` plane to world.
        direction: ``(3,)`` terminal thrust direction. gravity: m/s^2.
        time_weight: rho, cost per second.
        const_rows, const_cols, const_vals: constant entries of the MINCO matrix.
        var_rows, var_cols, var_piece, var_exponent, var_gain: entries
            ``var_gain * T[var_piece] ** var_exponent``.
        head_rows, waypoint_rows, tail_rows: system rows of the boundary values.
        end_rows, end_piece, end_order: rows that evaluate a piece's derivative at its end.
        ff: ``(2s, 2s)`` derivative factors ``m! / (m - d)!``.
        effort_gain, effort_exponent: ``(s, s)`` effort matrix ``gain T^exponent``.
        unit: ``(K+1, 5, 2s)`` unit-time basis on the grid. fractions: ``(K+1,)``.
        step: ``(K+1,)`` penalty weight times the trapezoid weights over K.
        plane_normal: ``(3,)``. violation_scale, violation_offset: ``(6,)``
            (clearance, speed, thrust max, thrust min, tilt rate, least height).

    """

    s: int
    pieces: int
    n_q: int
    end: np.ndarray
    rotation: np.ndarray
    direction: np.ndarray
    gravity: float
    time_weight: float
    const_rows: np.ndarray
    const_cols: np.ndarray
    const_vals: np.ndarray
    var_rows: np.ndarray
    var_cols: np.ndarray
    var_piece: np.ndarray
    var_exponent: np.ndarray
    var_gain: np.ndarray
    head_rows: np.ndarray
    waypoint_rows: np.ndarray
    tail_rows: np.ndarray
    end_rows: np.ndarray
    end_piece: np.ndarray
    end_order: np.ndarray
    ff: np.ndarray
    effort_gain: np.ndarray
    effort_exponent: np.ndarray
    unit: np.ndarray
    fractions: np.ndarray
    step: np.ndarray
    plane_normal: np.ndarray
    violation_scale: np.ndarray
    violation_offset: np.ndarray


@jit
def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """Dot product of two vectors as a plain loop (no BLAS call for a handful of numbers)."""
    total = 0.0
    for k in range(a.size):
        total += a[k] * b[k]
    return total


@jit
def _durations(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The planner's duration map T(tau) and dT/dtau (see ``perch_planner._duration_map``)."""
    values, slopes = np.empty(tau.size), np.empty(tau.size)
    for i in range(tau.size):
        t = tau[i]
        if t > 0.0:
            values[i], slopes[i] = 0.5 * t * t + t + 1.0, t + 1.0
        else:
            den = 0.5 * t * t - t + 1.0
            values[i], slopes[i] = 1.0 / den, (1.0 - t) / (den * den)
    return values, slopes


@jit
def _lu_factor(a: np.ndarray) -> np.ndarray:
    """LU with partial pivoting in place (``P A = L U``, unit L); returns the row swaps."""
    n = a.shape[0]
    swaps = np.empty(n, dtype=np.int64)
    for k in range(n):
        best = k
        for r in range(k + 1, n):
            if abs(a[r, k]) > abs(a[best, k]):
                best = r
        swaps[k] = best
        if best != k:
            for c in range(n):
                a[k, c], a[best, c] = a[best, c], a[k, c]
        if a[k, k] == 0.0:
            raise ValueError("MINCO system is singular; check durations")
        for r in range(k + 1, n):
            a[r, k] /= a[k, k]
            factor = a[r, k]
            for c in range(k + 1, n):
                a[r, c] -= factor * a[k, c]
    return swaps


@jit
def _lu_solve(lu: np.ndarray, swaps: np.ndarray, b: np.ndarray) -> None:
    """Solve ``A x = b`` in place on ``b`` (n, 3)."""
    n = lu.shape[0]
    for k in range(n):
        if swaps[k] != k:
            for x in range(3):
                b[k, x], b[swaps[k], x] = b[swaps[k], x], b[k, x]
    for r in range(n):
        for c in range(r):
            for x in range(3):
                b[r, x] -= lu[r, c] * b[c, x]
    for r in range(n - 1, -1, -1):
        for c in range(r + 1, n):
            for x in range(3):
                b[r, x] -= lu[r, c] * b[c, x]
        for x in range(3):
            b[r, x] /= lu[r, r]


@jit
def _lu_solve_transposed(lu: np.ndarray, swaps: np.ndarray, b: np.ndarray) -> None:
    """Solve ``A^T x = b`` in place on ``b`` (n, 3): U^T, then L^T, then the swaps undone."""
    n = lu.shape[0]
    for r in range(n):
        for c in range(r):
            for x in range(3):
                b[r, x] -= lu[c, r] * b[c, x]
        for x in range(3):
            b[r, x] /= lu[r, r]
    for r in range(n - 1, -1, -1):
        for c in range(r + 1, n):
            for x in range(3):
                b[r, x] -= lu[c, r] * b[c, x]
    for k in range(n - 1, -1, -1):
        if swaps[k] != k:
            for x in range(3):
                b[k, x], b[swaps[k], x] = b[swaps[k], x], b[k, x]


@jit
def _system(x: np.ndarray, head: np.ndarray, tables: ObjectiveTables):
    """Durations, their slopes, T^m and the MINCO matrix with its right-hand side."""
    s, pieces, n_q = tables.s, tables.pieces, tables.n_q
    durations, slope = _durations(x[n_q : n_q + pieces])
    size = 2 * s
    powers = np.empty((pieces, size))
    for i in range(pieces):
        for m in range(size):
            powers[i, m] = durations[i] ** m
    n = size * pieces
    matrix = np.zeros((n, n))
    for k in range(tables.const_rows.size):
        matrix[tables.const_rows[k], tables.const_cols[k]] = tables.const_vals[k]
    for k in range(tables.var_rows.size):
        entry = tables.var_gain[k] * powers[tables.var_piece[k], tables.var_exponent[k]]
        matrix[tables.var_rows[k], tables.var_cols[k]] = entry
    rhs = np.zeros((n, 3))
    terminal = x[n_q + pieces :]
    for a in range(3):
        for d in range(s):
            rhs[tables.head_rows[d], a] = head[a, d]
        for w in range(pieces - 1):
            rhs[tables.waypoint_rows[w], a] = x[a * (pieces - 1) + w]
        rhs[tables.tail_rows[0], a] = tables.end[a]
        rhs[tables.tail_rows[1], a] = _dot(tables.rotation[a], terminal[:3])
        rhs[tables.tail_rows[2], a] = terminal[3] * tables.direction[a]
    rhs[tables.tail_rows[2], 2] -= tables.gravity
    return durations, slope, powers, matrix, rhs


@jit
def _effort(coef: np.ndarray, powers: np.ndarray, end_values: np.ndarray, tables: ObjectiveTables):
    """Control effort J, ``dJ/dc`` (into a new (N, 2s, 3) array) and ``dJ/dT`` at fixed coefficients."""
    s, pieces = tables.s, tables.pieces
    effort, grad_c, grad_t = 0.0, np.zeros(coef.shape), np.zeros(pieces)
    for i in range(pieces):
        for k in range(s):
            for a in range(3):
                q = 0.0
                for m in range(s):
                    gain = tables.effort_gain[k, m] * powers[i, tables.effort_exponent[k, m]]
                    q += gain * coef[i, s + m, a]
                effort += coef[i, s + k, a] * q
                grad_c[i, s + k, a] = 2.0 * q
        for a in range(3):
            grad_t[i] += end_values[i, s, a] * end_values[i, s, a]
    return effort, grad_c, grad_t


@jit
def _sample(values: np.ndarray, weight: float, tables: ObjectiveTables, grad: np.ndarray) -> float:
    """Penalty of one sample (before its weight) and, into ``grad`` (4, 3), its weighted gradient."""
    p, v, u, j = values[0], values[1], values[2].copy(), values[3]
    u[2] += tables.gravity
    f2, ju, jj = _dot(u, u), _dot(j, u), _dot(j, j)
    inv = 1.0 / f2
    raw = np.array([_dot(p, tables.plane_normal), _dot(v, v), f2, f2, (jj - ju * ju * inv) * inv, p[2]])
    phi, dphi = 0.0, np.empty(6)
    for k in range(6):
        g = max(raw[k] * tables.violation_scale[k] + tables.violation_offset[k], 0.0)
        phi += g * g * g
        dphi[k] = 3.0 * g * g * weight * tables.violation_scale[k]
    w_rate = dphi[4] * inv
    coupling = -2.0 * w_rate * ju * inv
    s22 = 2.0 * (dphi[2] + dphi[3]) + 2.0 * w_rate * inv * (2.0 * ju * ju * inv - jj)
    for a in range(3):
        grad[0, a] = dphi[0] * tables.plane_normal[a]
        grad[1, a] = 2.0 * dphi[1] * v[a]
        grad[2, a] = s22 * u[a] + coupling * j[a]
        grad[3, a] = coupling * u[a] + 2.0 * w_rate * j[a]
    grad[0, 2] += dphi[5]
    return phi


@jit
def _penalty(scaled, powers, inverse, durations, grad_c, grad_t, tables: ObjectiveTables) -> float:
    """Time-integrated penalty; adds its partials to ``grad_c`` (N, 2s, 3) and ``grad_t`` (N,)."""
    unit, size = tables.unit, 2 * tables.s
    values, grad = np.empty((5, 3)), np.empty((4, 3))
    total = 0.0
    for i in range(tables.pieces):
        per_piece, through_time = 0.0, 0.0
        for q in range(unit.shape[0]):
            for d in range(5):
                for a in range(3):
                    values[d, a] = inverse[i, d] * _dot(unit[q, d], scaled[i, :, a])
            phi = _sample(values, durations[i] * tables.step[q], tables, grad)
            per_piece += phi * tables.step[q]
            rate = 0.0
            for d in range(4):
                rate += _dot(grad[d], values[d + 1])
                for m in range(size):
                    factor = unit[q, d, m] * inverse[i, d] * powers[i, m]
                    for a in range(3):
                        grad_c[i, m, a] += factor * grad[d, a]
            through_time += rate * tables.fractions[q]
        total += durations[i] * per_piece
        grad_t[i] += per_piece + through_time
    return total


@jit
def _decision_gradient(adjoint, end_values, grad_t, slope, tables: ObjectiveTables) -> np.ndarray:
    """Chain ``lambda = M^-T dK/dc`` and ``dK/dT`` back to the decision vector."""
    pieces, n_q = tables.pieces, tables.n_q
    for r in range(tables.end_rows.size):
        row, piece = tables.end_rows[r], tables.end_piece[r]
        grad_t[piece] -= _dot(adjoint[row], end_values[piece, tables.end_order[r] + 1])
    grad = np.empty(n_q + pieces + 4)
    for a in range(3):
        for w in range(pieces - 1):
            grad[a * (pieces - 1) + w] = adjoint[tables.waypoint_rows[w], a]
    grad[n_q : n_q + pieces] = grad_t * slope
    for a in range(3):
        grad[n_q + pieces + a] = _dot(tables.rotation[:, a], adjoint[tables.tail_rows[1]])
    grad[n_q + pieces + 3] = _dot(adjoint[tables.tail_rows[2]], tables.direction)
    return grad


@jit
def objective(x: np.ndarray, head: np.ndarray, tables: ObjectiveTables) -> tuple[float, np.ndarray]:
    """Cost ``J + rho sum(T) + penalties`` and its gradient at decision ``x`` from ``head`` (3, s)."""
    s, pieces = tables.s, tables.pieces
    size = 2 * s
    durations, slope, powers, matrix, rhs = _system(x, head, tables)
    inverse = 1.0 / powers
    swaps = _lu_factor(matrix)
    _lu_solve(matrix, swaps, rhs)
    coef = rhs.reshape((pieces, size, 3))
    scaled = np.empty((pieces, size, 3))
    end_values = np.empty((pieces, size, 3))
    for i in range(pieces):
        for m in range(size):
            scaled[i, m] = coef[i, m] * powers[i, m]
        for d in range(size):
            for a in range(3):
                end_values[i, d, a] = inverse[i, d] * _dot(tables.ff[d], scaled[i, :, a])
    effort, grad_c, grad_t = _effort(coef, powers, end_values, tables)
    penalty = _penalty(scaled, powers, inverse, durations, grad_c, grad_t, tables)
    grad_t += tables.time_weight
    adjoint = grad_c.reshape((pieces * size, 3))
    _lu_solve_transposed(matrix, swaps, adjoint)
    grad = _decision_gradient(adjoint, end_values, grad_t, slope, tables)
    return effort + tables.time_weight * durations.sum() + penalty, grad
