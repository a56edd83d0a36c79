"""MINCO trajectories: the minimum-control-effort piecewise polynomial (paper Sec. II-B-1).

MINCO (Wang et al., "Geometrically constrained trajectory optimization for
multicopters", IEEE T-RO 2022) parameterises the unique piecewise polynomial
of degree ``2s - 1`` that minimises ``integral ||p^(s)||^2`` for given head and
tail states, interior waypoints and piece durations. Its coefficients solve a
banded ``2sN x 2sN`` linear system, so both the trajectory and the gradient of
any cost with respect to waypoints, durations and the tail state cost O(N).

:class:`MincoTrajectory` is that trajectory (s = 3: minimum jerk, quintic
pieces; s = 4: minimum snap, degree-7 pieces) with its closed-form control
effort, the adjoint solve that chains a cost's partial gradients through the
MINCO map (:class:`MincoGradient`) and the uniform-grid sampling an
optimiser's penalties use. This module knows nothing of perching: the problem
and its planner live in :mod:`perch_gym.baselines.scripted.perch_problem` and
:mod:`perch_gym.baselines.scripted.perch_planner`.

Array conventions: states and waypoints are column-stacked, ``(3, s)`` and
``(3, N - 1)``; sampled values are row-stacked, ``(n, 3)`` (or ``(3,)`` for a
scalar time). Coefficients are ``(N, 2s, 3)`` with ``c[i, k]`` multiplying
``t**k`` on piece ``i`` (local time ``t`` in ``[0, T_i]``).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.linalg import lapack

# --------------------------------------------------------------------------
# Polynomial helpers
# --------------------------------------------------------------------------


def _read_only(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


@functools.lru_cache(maxsize=32)
def _basis_tables(max_order: int, size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Constant tables for derivative bases (pure, cached, read-only).

    Returns:
        ``(ff, idx, exponents)``: ``ff[d, m] = m! / (m - d)!`` for m >= d else 0
        (d-th derivative of t^m), ``idx[d, m] = max(m - d, 0)`` (the exponent of
        t in it) and ``arange(size)``.

    """
    ff = np.zeros((max_order + 1, size))
    for d in range(max_order + 1):
        for m in range(d, size):
            ff[d, m] = math.perm(m, d)
    idx = np.maximum(np.arange(size)[None, :] - np.arange(max_order + 1)[:, None], 0)
    return _read_only(ff), _read_only(idx), _read_only(np.arange(size))


def _basis(times: np.ndarray, max_order: int, size: int) -> np.ndarray:
    """Return the basis ``B[..., d, m] = d^d/dt^d t^m`` at ``times`` for d <= max_order."""
    ff, idx, exponents = _basis_tables(max_order, size)
    powers = times[..., None] ** exponents
    return ff * powers[..., idx]


@functools.lru_cache(maxsize=32)
def grid_tables(samples: int, max_order: int, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit-time basis on a uniform grid (pure, cached, read-only).

    With :attr:`MincoTrajectory.powers` and :attr:`MincoTrajectory.inverse_powers`
    this is the whole of :meth:`MincoTrajectory.grid_values`; a cost sampled on the
    grid pulls its gradient back to the coefficients through the same tables.

    Args:
        samples: K, grid intervals per piece (K + 1 points, both ends included).
        max_order: highest derivative d tabulated.
        size: number of coefficients per piece, ``2s``.

    Returns:
        ``(unit, fractions)``: ``unit[k, d, m] = d^d/du^d u^m`` at ``u = k / K``,
        ``(K+1, max_order+1, size)``, and the fractions ``k / K``, ``(K+1,)``. A
        piece of duration T has ``p^(d)(u T) = T^-d sum_m unit[k, d, m] c_m T^m``.
        Both arrays are shared between calls: do not write to them.

    """
    fractions = np.arange(samples + 1) / samples
    return _read_only(_basis(fractions, max_order, size)), _read_only(fractions)


@functools.lru_cache(maxsize=4)
def _effort_tables(s: int) -> tuple[np.ndarray, np.ndarray]:
    """``(gain, exponent)`` with ``Q[k, l] = gain[k, l] T^exponent[k, l]`` (k, l >= s)."""
    ks = np.arange(s, 2 * s)
    factor = np.array([math.perm(k, s) for k in ks], dtype=float)
    exponent = ks[:, None] + ks[None, :] - 2 * s + 1
    return _read_only(factor[:, None] * factor[None, :] / exponent), _read_only(exponent)


@dataclass(frozen=True)
class _Layout:
    """Sparsity pattern of the MINCO system for one (s, N); built once and cached."""

    s: int
    pieces: int
    kl: int
    ku: int
    const_ab: tuple[np.ndarray, np.ndarray]  # (band row, column) of constant entries
    const_val: np.ndarray
    var_ab: tuple[np.ndarray, np.ndarray]  # (band row, column) of duration-dependent entries
    var_src: tuple[np.ndarray, np.ndarray, np.ndarray]  # (piece, order, power) into E
    band_template: np.ndarray  # (2 kl + ku + 1, 2sN) band with the constant entries set
    var_gain: np.ndarray  # power! / (power - order)! of each duration-dependent entry
    var_exponent: np.ndarray  # power - order: the entry is var_gain * T^var_exponent
    end_rows: np.ndarray  # rows that evaluate a piece at its end time
    end_piece: np.ndarray
    end_order: np.ndarray
    head_rows: np.ndarray
    waypoint_rows: np.ndarray
    tail_rows: np.ndarray


@functools.lru_cache(maxsize=32)
def _layout(s: int, pieces: int) -> _Layout:
    """Row/column pattern of the banded system (pure function of s and N).

    Row order: s head rows (derivatives 0..s-1 of piece 0 at t=0); per joint i,
    one waypoint row then 2s-1 continuity rows (derivatives 0..2s-2, piece i at
    T_i minus piece i+1 at 0); s tail rows. This keeps the band at
    (kl, ku) = (s + 1, s - 1).
    """
    size = 2 * s
    kl, ku = s + 1, s - 1
    const_rows, const_cols, const_vals = list(range(s)), list(range(s)), [math.factorial(j) for j in range(s)]
    end_rows, end_piece, end_order = [], [], []
    for i in range(pieces - 1):
        base = s + size * i
        end_rows.append(base)
        end_piece.append(i)
        end_order.append(0)
        for j in range(size - 1):
            end_rows.append(base + 1 + j)
            end_piece.append(i)
            end_order.append(j)
            const_rows.append(base + 1 + j)
            const_cols.append(size * (i + 1) + j)
            const_vals.append(-math.factorial(j))
    tail_rows = [s + size * (pieces - 1) + j for j in range(s)]
    end_rows += tail_rows
    end_piece += [pieces - 1] * s
    end_order += list(range(s))
    var_rows, var_cols, src_piece, src_order, src_power = [], [], [], [], []
    for row, piece, order in zip(end_rows, end_piece, end_order):
        for k in range(order, size):
            var_rows.append(row)
            var_cols.append(size * piece + k)
            src_piece.append(piece)
            src_order.append(order)
            src_power.append(k)
    shift = kl + ku

    def band(rows: list[int], cols: list[int]) -> tuple[np.ndarray, np.ndarray]:
        r, c = np.asarray(rows), np.asarray(cols)
        return shift + r - c, c

    const_ab, const_val = band(const_rows, const_cols), np.asarray(const_vals, dtype=float)
    template = np.zeros((2 * kl + ku + 1, size * pieces), order="F")
    template[const_ab] = const_val
    order_arr, power_arr = np.asarray(src_order), np.asarray(src_power)
    return _Layout(
        s=s,
        pieces=pieces,
        kl=kl,
        ku=ku,
        const_ab=const_ab,
        const_val=const_val,
        var_ab=band(var_rows, var_cols),
        var_src=(np.asarray(src_piece), order_arr, power_arr),
        band_template=_read_only(template),
        var_gain=_read_only(_basis_tables(size - 1, size)[0][order_arr, power_arr].copy()),
        var_exponent=power_arr - order_arr,
        end_rows=np.asarray(end_rows),
        end_piece=np.asarray(end_piece),
        end_order=np.asarray(end_order),
        head_rows=_read_only(np.arange(s)),
        waypoint_rows=_read_only(np.asarray([s + size * i for i in range(pieces - 1)], dtype=int)),
        tail_rows=_read_only(np.asarray(tail_rows)),
    )


class SystemPattern(NamedTuple):
    """The MINCO matrix of one (s, N) as dense (row, column) entries, for compiled code.

    Attributes:
        const_rows, const_cols, const_vals: the entries that do not depend on the durations.
        var_rows, var_cols, var_piece, var_exponent, var_gain: the entries
            ``var_gain * T[var_piece] ** var_exponent``.
        head_rows, waypoint_rows, tail_rows: as :attr:`MincoTrajectory.head_rows` and so on.
        end_rows, end_piece, end_order: each row that evaluates derivative
            ``end_order`` of piece ``end_piece`` at its end time.
        ff: ``(2s, 2s)`` ``m! / (m - d)!`` (0 for m < d).
        effort_gain, effort_exponent: ``(s, s)``; piece i's effort matrix over its
            coefficients of order >= s is ``effort_gain * T_i ** effort_exponent``.

    """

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


def system_pattern(s: int, pieces: int) -> SystemPattern:
    """The :class:`SystemPattern` of the MINCO system for s in {3, 4} and N = ``pieces`` >= 1."""
    if s not in (3, 4) or pieces < 1:
        raise ValueError(f"need s in (3, 4) and pieces >= 1, got s={s!r}, pieces={pieces!r}")
    lay = _layout(s, pieces)
    shift = lay.kl + lay.ku

    def dense(band: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        band_row, col = band
        return (band_row - shift + col).astype(np.int64), col.astype(np.int64)

    gain, exponent = _effort_tables(s)
    ints = [np.asarray(a, dtype=np.int64) for a in (lay.head_rows, lay.waypoint_rows, lay.tail_rows)]
    ends = [np.asarray(a, dtype=np.int64) for a in (lay.end_rows, lay.end_piece, lay.end_order)]
    return SystemPattern(
        *dense(lay.const_ab),
        lay.const_val.astype(float),
        *dense(lay.var_ab),
        np.asarray(lay.var_src[0], dtype=np.int64),
        np.asarray(lay.var_exponent, dtype=np.int64),
        lay.var_gain.astype(float),
        *ints,
        *ends,
        _basis_tables(2 * s - 1, 2 * s)[0].astype(float),
        gain.astype(float),
        np.asarray(exponent, dtype=np.int64),
    )


class MincoGradient(NamedTuple):
    """Gradient of a cost with respect to MINCO's parameters.

    Attributes:
        head: ``(3, s)``.
        waypoints: ``(3, N - 1)``.
        tail: ``(3, s)``.
        durations: ``(N,)`` (total derivative: through the coefficients and direct).

    """

    head: np.ndarray
    waypoints: np.ndarray
    tail: np.ndarray
    durations: np.ndarray


def check_state(name: str, state: np.ndarray, s: int) -> np.ndarray:
    """Validate a column-stacked boundary state.

    Args:
        name: the argument's name, for the error message.
        state: ``(3, s)`` position and its first s-1 derivatives (columns).
        s: MINCO order (3 or 4).

    Returns:
        ``state`` as a float array (not copied when it already is one).

    Raises:
        ValueError: on a shape other than ``(3, s)`` or a non-finite entry.

    """
    array = np.asarray(state, dtype=float)
    if array.shape != (3, s):
        raise ValueError(f"{name} must have shape (3, {s}) for s={s}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite")
    return array


class MincoTrajectory:
    """Minimum-control-effort piecewise polynomial through waypoints (MINCO).

    Args:
        head: ``(3, s)`` start state: position and its first s-1 derivatives.
        tail: ``(3, s)`` end state, same layout.
        waypoints: ``(3, N - 1)`` interior waypoints (``(3, 0)`` for one piece).
        durations: ``(N,)`` piece durations, s, all > 0.
        s: 3 (minimum jerk, degree 5) or 4 (minimum snap, degree 7).

    Raises:
        ValueError: on s not in {3, 4}, wrong shapes, non-finite values or a
            non-positive duration.

    """

    def __init__(
        self,
        head: np.ndarray,
        tail: np.ndarray,
        waypoints: np.ndarray,
        durations: np.ndarray,
        s: int = 3,
    ) -> None:
        if s not in (3, 4):
            raise ValueError(f"s must be 3 (min jerk) or 4 (min snap), got {s!r}")
        durations = np.asarray(durations, dtype=float).reshape(-1)
        if durations.size < 1:
            raise ValueError("durations must hold at least one piece duration")
        if not np.all(np.isfinite(durations)) or np.any(durations <= 0.0):
            raise ValueError(f"durations must all be finite and > 0 s, got {durations}")
        pieces = durations.size
        waypoints = (
            np.asarray(waypoints, dtype=float).reshape(3, -1) if np.size(waypoints) else np.zeros((3, 0))
        )
        if waypoints.shape != (3, pieces - 1):
            raise ValueError(
                f"waypoints must have shape (3, {pieces - 1}) for {pieces} durations, "
                f"got {np.shape(waypoints)}"
            )
        self._setup(check_state("head", head, s), check_state("tail", tail, s), waypoints, durations, s)

    @classmethod
    def unchecked(
        cls, head: np.ndarray, tail: np.ndarray, waypoints: np.ndarray, durations: np.ndarray, s: int
    ) -> MincoTrajectory:
        """Build without input checks, for an optimiser's inner loop.

        Same arguments as the constructor, but the caller guarantees what it
        would check: s in {3, 4}; float arrays ``head`` and ``tail`` ``(3, s)``,
        ``waypoints`` ``(3, N - 1)`` and ``durations`` ``(N,)``, all finite, every
        duration > 0. The arrays are kept by reference, not copied: do not
        modify them while the trajectory is in use.

        Returns:
            The :class:`MincoTrajectory`.

        """
        traj = cls.__new__(cls)
        traj._setup(head, tail, waypoints, durations, s)
        return traj

    def _setup(
        self, head: np.ndarray, tail: np.ndarray, waypoints: np.ndarray, durations: np.ndarray, s: int
    ) -> None:
        self._s = s
        self._head = head
        self._tail = tail
        self._waypoints = waypoints
        self._durations = durations
        self._layout = _layout(s, durations.size)
        self._solve()

    # ---- construction -----------------------------------------------------

    def _solve(self) -> None:
        lay, size = self._layout, 2 * self._s
        pieces = lay.pieces
        # powers[i, m] = T_i^m; a piece scaled to unit time has coefficients c_m T^m.
        self._powers = self._durations[:, None] ** np.arange(size)
        self._inverse_powers = 1.0 / self._powers
        self._powers.setflags(write=False)
        self._inverse_powers.setflags(write=False)
        band = lay.band_template.copy(order="F")
        band[lay.var_ab] = lay.var_gain * self._powers[lay.var_src[0], lay.var_exponent]
        lu, piv, info = lapack.dgbtrf(band, lay.kl, lay.ku, overwrite_ab=1)
        if info != 0:
            raise ValueError(f"MINCO system is singular (LAPACK info {info}); check durations")
        rhs = np.zeros((size * pieces, 3))
        rhs[lay.head_rows] = self._head.T
        rhs[lay.waypoint_rows] = self._waypoints.T
        rhs[lay.tail_rows] = self._tail.T
        solution, _ = lapack.dgbtrs(lu, lay.kl, lay.ku, rhs, piv, overwrite_b=1)
        self._lu, self._piv = lu, piv
        self._coefficients = solution.reshape(pieces, size, 3)
        self._coefficients.setflags(write=False)
        self._scaled = self._coefficients * self._powers[:, :, None]
        # All derivatives (0..2s-1) of each piece at its end time (unit-time basis at 1).
        ff = _basis_tables(size - 1, size)[0]
        self._end_values = (ff @ self._scaled) * self._inverse_powers[:, :, None]

    # ---- properties ---------------------------------------------------------

    @property
    def s(self) -> int:
        """Order of the minimised derivative (3 jerk, 4 snap)."""
        return self._s

    @property
    def num_pieces(self) -> int:
        """Number of polynomial pieces N."""
        return self._layout.pieces

    @property
    def coefficients(self) -> np.ndarray:
        """``(N, 2s, 3)`` read-only; ``c[i, k]`` multiplies ``t**k`` on piece i."""
        return self._coefficients

    @property
    def durations(self) -> np.ndarray:
        """``(N,)`` piece durations, s (a copy)."""
        return self._durations.copy()

    @property
    def duration(self) -> float:
        """Total duration, s."""
        return float(self._durations.sum())

    @property
    def joint_times(self) -> np.ndarray:
        """``(N + 1,)`` start time of each piece and the end time, s."""
        return np.concatenate([[0.0], np.cumsum(self._durations)])

    @property
    def waypoints(self) -> np.ndarray:
        """``(3, N - 1)`` interior waypoints (a copy)."""
        return self._waypoints.copy()

    @property
    def powers(self) -> np.ndarray:
        """``(N, 2s)`` read-only ``T_i**m`` for m = 0..2s-1 (row i: piece i).

        Piece i rescaled to unit time ``u = t / T_i`` has coefficients
        ``c[i, m] * powers[i, m]`` (see :func:`grid_tables`).
        """
        return self._powers

    @property
    def inverse_powers(self) -> np.ndarray:
        """``(N, 2s)`` read-only ``1 / powers``: ``T_i**-d`` turns a d-th derivative in u into one in t."""
        return self._inverse_powers

    @property
    def head_rows(self) -> np.ndarray:
        """``(s,)`` read-only: row ``head_rows[d]`` of :meth:`adjoint`'s lambda is ``dK/d head[:, d]``."""
        return self._layout.head_rows

    @property
    def waypoint_rows(self) -> np.ndarray:
        """``(N - 1,)`` read-only: row ``waypoint_rows[i]`` of lambda is ``dK/d waypoints[:, i]``."""
        return self._layout.waypoint_rows

    @property
    def tail_rows(self) -> np.ndarray:
        """``(s,)`` read-only: row ``tail_rows[d]`` of :meth:`adjoint`'s lambda is ``dK/d tail[:, d]``."""
        return self._layout.tail_rows

    # ---- evaluation -----------------------------------------------------------

    def evaluate(self, t: np.ndarray | float, order: int = 0) -> np.ndarray:
        """Evaluate the ``order``-th derivative at times ``t``.

        Args:
            t: time(s) in ``[0, duration]``, s; any shape.
            order: derivative order >= 0 (0 position, 1 velocity, ...).

        Returns:
            ``t.shape + (3,)``.

        Raises:
            ValueError: for a negative order or a time outside the trajectory.

        """
        if order < 0:
            raise ValueError(f"order must be >= 0, got {order}")
        times = np.asarray(t, dtype=float)
        end = self.duration
        if np.any(times < -1e-12) or np.any(times > end * (1 + 1e-12) + 1e-12):
            raise ValueError(f"t must lie in [0, {end}] s")
        size = 2 * self._s
        if order >= size:
            return np.zeros(times.shape + (3,))
        joints = self.joint_times
        piece = np.clip(np.searchsorted(joints, times, side="right") - 1, 0, self.num_pieces - 1)
        local = np.clip(times - joints[piece], 0.0, None)
        powers = local[..., None] ** np.arange(size - order)
        weights = np.array([math.perm(m, order) for m in range(order, size)])
        coeffs = self._coefficients[piece][..., order:, :]
        return np.einsum("...m,...mx->...x", powers * weights, coeffs)

    # ---- cost and gradients ----------------------------------------------------

    def _effort_matrices(self) -> np.ndarray:
        """``Q[i, k, l]`` (k, l >= s) with ``J_i = sum c_k . c_l Q[i, k, l]``."""
        gain, exponent = _effort_tables(self._s)
        return gain * self._powers[:, exponent]

    def control_effort(self) -> float:
        """``J = sum_i integral_0^T_i ||p_i^(s)(t)||^2 dt`` (closed form)."""
        return self.control_effort_with_gradient()[0]

    def control_effort_with_gradient(self) -> tuple[float, np.ndarray, np.ndarray]:
        """``(J, dJ/dc, dJ/dT)`` in one pass; see :meth:`control_effort_gradient`."""
        effort, q_high, grad_t = self.effort_terms()
        grad_c = np.zeros_like(self._coefficients)
        grad_c[:, self._s :, :] = 2.0 * q_high
        return effort, grad_c, grad_t

    def effort_terms(self) -> tuple[float, np.ndarray, np.ndarray]:
        """Control effort with the factors of its gradient, without the ``(N, 2s, 3)`` array.

        With ``Q_i`` the effort matrix of piece i (:meth:`control_effort`,
        ``J = sum_i c_i,high . Q_i c_i,high`` over the coefficients of order >= s):

        Returns:
            ``(J, q_high, dJ/dT)``: the effort (float); ``q_high = Q_i c_i[s:]``,
            ``(N, s, 3)``, so that ``dJ/dc[:, s:] = 2 q_high`` and
            ``dJ/dc[:, :s] = 0``; and ``dJ/dT_i = ||p_i^(s)(T_i)||^2``, ``(N,)``, at
            fixed coefficients. :meth:`control_effort_with_gradient` assembles
            the full gradient from these.

        """
        s = self._s
        gain, exponent = _effort_tables(s)
        high = self._coefficients[:, s:, :]
        q_high = (gain * self._powers[:, exponent]) @ high
        end = self._end_values[:, s, :]
        return float(np.einsum("ikx,ikx->", high, q_high)), q_high, np.einsum("ix,ix->i", end, end)

    def control_effort_gradient(self) -> tuple[np.ndarray, np.ndarray]:
        """Partial gradients of :meth:`control_effort`.

        Returns:
            ``(dJ/dc, dJ/dT)``: ``(N, 2s, 3)`` with respect to the coefficients
            at fixed durations, and ``(N,)`` with respect to the durations at
            fixed coefficients (``||p_i^(s)(T_i)||^2``). Feed both to
            :meth:`propagate_gradient` for the total gradient.

        """
        _, grad_c, grad_t = self.control_effort_with_gradient()
        return grad_c, grad_t

    def propagate_gradient(self, grad_coefficients: np.ndarray, grad_durations: np.ndarray) -> MincoGradient:
        """Chain a cost's partial gradients through the MINCO map (adjoint solve).

        For ``M(T) c = b(head, waypoints, tail)`` and a cost ``K(c, T)``:
        ``lambda = M^-T dK/dc``; ``dK/db = lambda`` and
        ``dK/dT_i = dK/dT_i|_c - lambda . (dM/dT_i c)``, where ``dM/dT_i c``
        holds the next derivative of piece i at ``T_i`` in each row that
        evaluates piece i at its end.

        Args:
            grad_coefficients: ``(N, 2s, 3)`` partial gradient wrt coefficients.
            grad_durations: ``(N,)`` partial gradient wrt durations.

        Returns:
            The total :class:`MincoGradient`.

        """
        lay = self._layout
        grad_c = np.asarray(grad_coefficients, dtype=float)
        if grad_c.shape != self._coefficients.shape:
            raise ValueError(
                f"grad_coefficients must have shape {self._coefficients.shape}, got {grad_c.shape}"
            )
        grad_t = np.asarray(grad_durations, dtype=float)
        if grad_t.shape != (lay.pieces,):
            raise ValueError(f"grad_durations must have shape ({lay.pieces},), got {grad_t.shape}")
        adjoint, total_t = self.adjoint(grad_c, grad_t)
        return MincoGradient(
            head=adjoint[lay.head_rows].T.copy(),
            waypoints=adjoint[lay.waypoint_rows].T.copy(),
            tail=adjoint[lay.tail_rows].T.copy(),
            durations=total_t,
        )

    def adjoint(self, grad_c: np.ndarray, grad_t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The adjoint solve of :meth:`propagate_gradient`, without input checks.

        Args:
            grad_c: ``(N, 2s, 3)`` float partial gradient ``dK/dc`` (not checked).
            grad_t: ``(N,)`` float partial gradient ``dK/dT`` at fixed coefficients.

        Returns:
            ``(lambda, dK/dT)``: ``lambda = M^-T dK/dc``, ``(2sN, 3)``, one row per
            system row, so ``dK/d head[:, d] = lambda[head_rows[d]]``,
            ``dK/d waypoints[:, i] = lambda[waypoint_rows[i]]`` and
            ``dK/d tail[:, d] = lambda[tail_rows[d]]``; and the total duration
            gradient, ``(N,)``.

        """
        lay = self._layout
        adjoint, _ = lapack.dgbtrs(
            self._lu, lay.kl, lay.ku, grad_c.reshape(-1, 3), self._piv, trans=1, overwrite_b=1
        )
        next_derivative = self._end_values[lay.end_piece, lay.end_order + 1]
        through_system = np.einsum("rx,rx->r", adjoint[lay.end_rows], next_derivative)
        return adjoint, grad_t - np.bincount(lay.end_piece, weights=through_system, minlength=lay.pieces)

    def grid_values(self, samples_per_piece: int, max_order: int) -> np.ndarray:
        """Derivatives on the uniform grid of :meth:`grid`, without the basis (an optimiser's inner loop).

        Args:
            samples_per_piece: K >= 1; sample j of piece i is at local time ``j T_i / K``.
            max_order: highest derivative returned.

        Returns:
            ``(N, K+1, max_order+1, 3)``: ``values[i, j, d] = p_i^(d)(j T_i / K)``,
            computed as ``T_i^-d sum_m unit[j, d, m] c_m T_i^m`` (:func:`grid_tables`).

        Raises:
            ValueError: for ``samples_per_piece < 1``.

        """
        if samples_per_piece < 1:
            raise ValueError(f"samples_per_piece must be >= 1, got {samples_per_piece}")
        unit = grid_tables(samples_per_piece, max_order, 2 * self._s)[0]
        raw = unit.reshape(-1, 2 * self._s) @ self._scaled
        shape = (self._layout.pieces, samples_per_piece + 1, max_order + 1, 3)
        return raw.reshape(shape) * self._inverse_powers[:, None, : max_order + 1, None]

    def grid(self, samples_per_piece: int, max_order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Evaluate derivatives on a uniform grid of ``samples_per_piece + 1`` points per piece.

        Args:
            samples_per_piece: K; sample j of piece i is at local time ``j T_i / K``.
            max_order: highest derivative returned.

        Returns:
            ``(basis, values, fractions)``: basis ``(N, K+1, max_order+1, 2s)``,
            values ``(N, K+1, max_order+1, 3)``, fractions ``(K+1,)`` = j / K.

        """
        values = self.grid_values(samples_per_piece, max_order)
        unit, fractions = grid_tables(samples_per_piece, max_order, 2 * self._s)
        scale = self._powers[:, None, :] * self._inverse_powers[:, : max_order + 1, None]
        basis = unit[None] * scale[:, None]
        return basis, values, fractions
