"""Tests for perch_gym.baselines.scripted.minco: MINCO algebra, effort, gradients and grid sampling."""

from __future__ import annotations

import math

import numpy as np
import pytest

from perch_gym.baselines.scripted.minco import MincoTrajectory, check_state, grid_tables, system_pattern
from tests.gradcheck import assert_gradient, central_difference


def _random_problem(rng: np.random.Generator, s: int, pieces: int) -> tuple[np.ndarray, ...]:
    head = rng.normal(size=(3, s))
    tail = rng.normal(size=(3, s))
    waypoints = rng.normal(size=(3, pieces - 1))
    durations = rng.uniform(0.4, 1.5, pieces)
    return head, tail, waypoints, durations


def _quintic_closed_form(p0, v0, a0, p1, v1, a1, T):  # noqa: ANN001, ANN202, N803
    """Textbook coefficients of the quintic with given end states (per axis)."""
    d = p1 - p0
    c3 = (20 * d - (8 * v1 + 12 * v0) * T - (3 * a0 - a1) * T**2) / (2 * T**3)
    c4 = (-30 * d + (14 * v1 + 16 * v0) * T + (3 * a0 - 2 * a1) * T**2) / (2 * T**4)
    c5 = (12 * d - 6 * (v1 + v0) * T + (a1 - a0) * T**2) / (2 * T**5)
    return np.stack([p0, v0, a0 / 2, c3, c4, c5])


# ---- MINCO algebra -----------------------------------------------------------


def test_single_min_jerk_piece_equals_closed_form_quintic_1e9() -> None:
    rng = np.random.default_rng(0)
    head, tail, _, _ = _random_problem(rng, 3, 1)
    T = 1.3
    traj = MincoTrajectory(head, tail, np.zeros((3, 0)), [T], s=3)
    expected = _quintic_closed_form(head[:, 0], head[:, 1], head[:, 2], tail[:, 0], tail[:, 1], tail[:, 2], T)
    np.testing.assert_allclose(traj.coefficients[0], expected, atol=1e-9)
    times = np.linspace(0.0, T, 50)
    poly = np.stack([np.polyval(expected[::-1, k], times) for k in range(3)], axis=1)
    np.testing.assert_allclose(traj.evaluate(times), poly, atol=1e-9)


@pytest.mark.parametrize("s", [3, 4])
@pytest.mark.parametrize("pieces", [1, 2, 5])
def test_boundary_waypoints_and_continuity_to_order_2s_minus_2_within_1e9(s: int, pieces: int) -> None:
    rng = np.random.default_rng(10 * s + pieces)
    head, tail, waypoints, durations = _random_problem(rng, s, pieces)
    traj = MincoTrajectory(head, tail, waypoints, durations, s=s)
    joints = traj.joint_times
    for order in range(s):
        np.testing.assert_allclose(traj.evaluate(0.0, order), head[:, order], atol=1e-9)
        np.testing.assert_allclose(traj.evaluate(joints[-1], order), tail[:, order], atol=1e-9)
    np.testing.assert_allclose(traj.evaluate(joints[1:-1]), waypoints.T, atol=1e-9)
    coeffs = traj.coefficients
    for i in range(pieces - 1):
        for order in range(2 * s - 1):  # derivatives 0..2s-2 continuous
            left = sum(
                math.perm(m, order) * durations[i] ** (m - order) * coeffs[i, m] for m in range(order, 2 * s)
            )
            right = math.factorial(order) * coeffs[i + 1, order]
            np.testing.assert_allclose(left, right, atol=1e-9)


def test_evaluate_is_vectorised_over_any_shape() -> None:
    rng = np.random.default_rng(1)
    traj = MincoTrajectory(*_random_problem(rng, 3, 3), s=3)
    times = np.linspace(0.0, traj.duration, 12).reshape(3, 4)
    values = traj.evaluate(times, 2)
    assert values.shape == (3, 4, 3)
    np.testing.assert_allclose(values[1, 2], traj.evaluate(times[1, 2], 2))
    assert traj.evaluate(0.5, 2 * 3).shape == (3,)  # above the degree: zero
    np.testing.assert_array_equal(traj.evaluate(0.5, 6), 0.0)


@pytest.mark.parametrize("s", [3, 4])
def test_control_effort_matches_quadrature_1e9(s: int) -> None:
    rng = np.random.default_rng(2)
    traj = MincoTrajectory(*_random_problem(rng, s, 3), s=s)
    nodes, weights = np.polynomial.legendre.leggauss(12)  # exact for degree 23
    total = 0.0
    for start, length in zip(traj.joint_times[:-1], traj.durations):
        times = start + 0.5 * length * (nodes + 1.0)
        times = np.clip(times, start + 1e-12, start + length - 1e-12)
        values = traj.evaluate(times, s)
        total += 0.5 * length * np.sum(weights * np.sum(values**2, axis=1))
    assert traj.control_effort() == pytest.approx(total, rel=1e-9)


@pytest.mark.parametrize("s", [3, 4])
def test_effort_gradients_match_central_differences_1e5(s: int) -> None:
    rng = np.random.default_rng(3)
    head, tail, waypoints, durations = _random_problem(rng, s, 4)
    traj = MincoTrajectory(head, tail, waypoints, durations, s=s)
    grad = traj.propagate_gradient(*traj.control_effort_gradient())

    def effort(h: np.ndarray, t: np.ndarray, q: np.ndarray, d: np.ndarray) -> float:
        return MincoTrajectory(h, t, q, d, s=s).control_effort()

    assert_gradient(
        grad.waypoints, central_difference(lambda q: effort(head, tail, q, durations), waypoints, 1e-6)
    )
    assert_gradient(
        grad.durations, central_difference(lambda d: effort(head, tail, waypoints, d), durations, 1e-7)
    )
    assert_gradient(
        grad.tail, central_difference(lambda t: effort(head, t, waypoints, durations), tail, 1e-6)
    )
    assert_gradient(
        grad.head, central_difference(lambda h: effort(h, tail, waypoints, durations), head, 1e-6)
    )
    # The coefficient gradient at fixed durations (2 Q c) against differences of J in c.
    grad_c, grad_t = traj.control_effort_gradient()
    assert grad_t == pytest.approx(
        np.sum(traj.evaluate(traj.joint_times[1:] - 1e-12, s) ** 2, axis=1), rel=1e-6
    )
    high = traj.coefficients[:, s:, :]
    q_mats = traj._effort_matrices()
    num = central_difference(lambda c: float(np.einsum("ikx,ikl,ilx->", c, q_mats, c)), high.copy(), 1e-6)
    assert_gradient(grad_c[:, s:, :], num)


def test_adjoint_propagates_an_arbitrary_linear_cost() -> None:
    """K = <W, c> + <w, T>: the adjoint result equals differences of K (1e-5)."""
    rng = np.random.default_rng(4)
    head, tail, waypoints, durations = _random_problem(rng, 3, 3)
    weight_c = rng.normal(size=(3, 6, 3))
    weight_t = rng.normal(size=3)

    def cost(q: np.ndarray, d: np.ndarray, t: np.ndarray) -> float:
        traj = MincoTrajectory(head, t, q, d, s=3)
        return float(np.sum(weight_c * traj.coefficients) + weight_t @ d)

    grad = MincoTrajectory(head, tail, waypoints, durations, s=3).propagate_gradient(weight_c, weight_t)
    assert_gradient(grad.waypoints, central_difference(lambda q: cost(q, durations, tail), waypoints, 1e-6))
    assert_gradient(grad.durations, central_difference(lambda d: cost(waypoints, d, tail), durations, 1e-7))
    assert_gradient(grad.tail, central_difference(lambda t: cost(waypoints, durations, t), tail, 1e-6))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"s": 5}, "s must be 3"),
        ({"durations": [0.5, 0.0, 1.0]}, "durations"),
        ({"durations": [0.5, -1.0, 1.0]}, "durations"),
        ({"waypoints": np.zeros((3, 3))}, "waypoints"),
        ({"head": np.zeros((3, 4))}, "head"),
        ({"tail": np.zeros((2, 3))}, "tail"),
    ],
)
def test_bad_inputs_raise_value_error(kwargs: dict, match: str) -> None:
    args = {
        "head": np.zeros((3, 3)),
        "tail": np.ones((3, 3)),
        "waypoints": np.zeros((3, 2)),
        "durations": [1.0] * 3,
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        MincoTrajectory(args["head"], args["tail"], args["waypoints"], args["durations"], s=args.get("s", 3))


@pytest.mark.parametrize("s", [3, 4])
def test_grid_matches_evaluate_and_basis_1e9(s: int) -> None:
    """The unit-time grid (the planner's inner loop) equals direct evaluation."""
    rng = np.random.default_rng(7)
    traj = MincoTrajectory(*_random_problem(rng, s, 3), s=s)
    basis, values, fractions = traj.grid(5, 4)
    starts = traj.joint_times[:-1]
    for i, (start, length) in enumerate(zip(starts, traj.durations)):
        times = np.minimum(start + fractions * length, traj.duration)
        for order in range(5):
            np.testing.assert_allclose(values[i, :, order], traj.evaluate(times, order), atol=1e-9)
    np.testing.assert_allclose(np.einsum("ikdm,imx->ikdx", basis, traj.coefficients), values, atol=1e-9)


@pytest.mark.parametrize("s", [3, 4])
def test_unchecked_inner_loop_api_matches_checked_paths_exactly(s: int) -> None:
    """unchecked / effort_terms / adjoint / grid_values: the same numbers as the public checked calls."""
    rng = np.random.default_rng(9)
    head, tail, waypoints, durations = _random_problem(rng, s, 3)
    traj = MincoTrajectory(head, tail, waypoints, durations, s=s)
    fast = MincoTrajectory.unchecked(head, tail, waypoints, durations, s)
    np.testing.assert_array_equal(fast.coefficients, traj.coefficients)
    np.testing.assert_array_equal(fast.powers, durations[:, None] ** np.arange(2 * s))
    np.testing.assert_array_equal(fast.inverse_powers, 1.0 / fast.powers)
    assert not fast.powers.flags.writeable and not fast.inverse_powers.flags.writeable
    effort, q_high, effort_t = fast.effort_terms()
    full_j, full_c, full_t = traj.control_effort_with_gradient()
    assert effort == full_j
    np.testing.assert_array_equal(2.0 * q_high, full_c[:, s:])
    np.testing.assert_array_equal(effort_t, full_t)
    weight_c, weight_t = rng.normal(size=(3, 2 * s, 3)), rng.normal(size=3)
    adjoint, total_t = fast.adjoint(weight_c, weight_t)
    grad = traj.propagate_gradient(weight_c, weight_t)
    np.testing.assert_array_equal(adjoint[fast.head_rows].T, grad.head)
    np.testing.assert_array_equal(adjoint[fast.waypoint_rows].T, grad.waypoints)
    np.testing.assert_array_equal(adjoint[fast.tail_rows].T, grad.tail)
    np.testing.assert_array_equal(total_t, grad.durations)
    np.testing.assert_array_equal(fast.grid_values(5, 4), traj.grid(5, 4)[1])
    unit, fractions = grid_tables(5, 4, 2 * s)
    assert unit.shape == (6, 5, 2 * s) and not unit.flags.writeable
    np.testing.assert_array_equal(fractions, np.arange(6) / 5)
    with pytest.raises(ValueError, match="samples_per_piece"):
        fast.grid_values(0, 4)
    with pytest.raises(ValueError, match="start"):
        check_state("start", np.zeros((3, s + 1)), s)


def test_evaluate_outside_trajectory_raises() -> None:
    traj = MincoTrajectory(np.zeros((3, 3)), np.ones((3, 3)), np.zeros((3, 0)), [1.0])
    with pytest.raises(ValueError, match="t must lie"):
        traj.evaluate(1.5)


@pytest.mark.parametrize(("s", "pieces"), [(3, 1), (3, 3), (4, 2)])
def test_system_pattern_rebuilds_the_minco_system_and_effort(s: int, pieces: int) -> None:
    # The dense pattern compiled code uses: M c = b with b the boundary values at their rows
    # (0 on continuity rows), and the effort sum_i c_high . (gain T_i^exponent) c_high.
    rng = np.random.default_rng(40 + s + pieces)
    head, tail, waypoints, durations = _random_problem(rng, s, pieces)
    traj = MincoTrajectory(head, tail, waypoints, durations, s)
    pattern = system_pattern(s, pieces)
    n = 2 * s * pieces
    matrix = np.zeros((n, n))
    matrix[pattern.const_rows, pattern.const_cols] = pattern.const_vals
    powers = durations[pattern.var_piece] ** pattern.var_exponent
    matrix[pattern.var_rows, pattern.var_cols] = pattern.var_gain * powers
    rhs = np.zeros((n, 3))
    rhs[pattern.head_rows], rhs[pattern.waypoint_rows], rhs[pattern.tail_rows] = head.T, waypoints.T, tail.T
    np.testing.assert_allclose(matrix @ traj.coefficients.reshape(n, 3), rhs, atol=1e-9)
    high = traj.coefficients[:, s:]
    gains = [pattern.effort_gain * t**pattern.effort_exponent for t in durations]
    effort = sum(np.einsum("kx,kl,lx->", high[i], gains[i], high[i]) for i in range(pieces))
    assert effort == pytest.approx(traj.control_effort(), rel=1e-10)
    with pytest.raises(ValueError, match="s in"):
        system_pattern(5, 2)
