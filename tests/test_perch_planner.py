"""Tests for perch_gym.baselines.scripted.perch_planner.

Objective gradients and the paper's perching plans.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from perch_gym.baselines.scripted import flatness
from perch_gym.baselines.scripted.minco import MincoTrajectory
from perch_gym.baselines.scripted.perch_planner import PerchPlan, PerchPlanner, PlannerConfig
from perch_gym.baselines.scripted.perch_problem import PerchProblem
from perch_gym.params import GRAVITY, nominal_mass_kg
from tests.gradcheck import assert_gradient, central_difference

MASS_KG = nominal_mass_kg()  # the vehicle's, from quadrotor.xml (paper: 1.131 kg); passed explicitly


def test_planner_config_rejects_bad_s() -> None:
    with pytest.raises(ValueError, match="s must be 3 or 4"):
        PlannerConfig(s=2)


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "reference"])
@pytest.mark.parametrize("incline", [90.0, 45.0, 135.0])
def test_objective_gradient_matches_central_differences_1e5(incline: float, compiled: bool) -> None:
    """Whole cost (effort + time + active penalties) against differences (1e-5 rel)."""
    planner = PerchPlanner(PerchProblem(incline_deg=incline, mass_kg=MASS_KG))
    head = planner.hover_state()
    # A deliberately fast initial guess so that every penalty is active somewhere.
    x = planner.initial_guess(head)
    x[planner._n_q : planner._n_q + planner.config.num_pieces] -= 1.2
    x += np.random.default_rng(5).normal(scale=0.05, size=x.shape)
    traj = planner.trajectory(x, head)
    _, values, _ = traj.grid(planner.config.samples_per_piece, 4)
    assert planner._sample_penalty(values)[0].max() > 0.0  # penalties really are active
    objective = planner.objective if compiled else planner.objective_reference
    value, grad = objective(x, head)
    numeric = central_difference(lambda y: objective(y, head)[0], x, 1e-6)
    assert_gradient(grad, numeric)


@pytest.mark.parametrize(("s", "pieces"), [(3, 1), (3, 2), (4, 3)])
@pytest.mark.parametrize("incline", [30.0, 90.0, 110.0, 150.0])
def test_compiled_objective_equals_the_reference_to_rounding(incline: float, s: int, pieces: int) -> None:
    # Every term active somewhere: the least height, the slide bound, the thrust cap (reversed above 95 deg).
    problem = PerchProblem(
        incline_deg=incline,
        mass_kg=MASS_KG,
        min_height_m=-0.3,
        max_terminal_slide_m_s=0.2,
        max_terminal_thrust_m_s2=5.0,
        min_terminal_normal_speed_m_s=0.1,
    )
    planner = PerchPlanner(problem, PlannerConfig(s=s, num_pieces=pieces, time_weight=800.0))
    rng = np.random.default_rng(int(incline) + 10 * s + pieces)
    head = planner.hover_state() + rng.normal(scale=0.3, size=(3, s))
    for _ in range(5):
        x = planner.initial_guess(head) + rng.normal(scale=0.4, size=planner.initial_guess(head).shape)
        value, grad = planner.objective(x, head)
        ref_value, ref_grad = planner.objective_reference(x, head)
        assert value == pytest.approx(ref_value, rel=1e-11)
        np.testing.assert_allclose(grad, ref_grad, rtol=1e-9, atol=1e-11 * np.abs(ref_grad).max())


def test_penalty_gradient_matches_central_differences_1e5() -> None:
    planner = PerchPlanner(PerchProblem(incline_deg=90.0, mass_kg=MASS_KG))
    rng = np.random.default_rng(6)
    head = planner.hover_state()
    tail = np.zeros((3, 3))
    tail[:, 0] = planner.problem.end_position()
    tail[:, 2] = [0.0, 3.0, -GRAVITY]
    waypoints, durations = rng.normal(size=(3, 2)), np.array([0.2, 0.3, 0.25])
    traj = MincoTrajectory(head, tail, waypoints, durations)
    pen, grad_c, grad_t = planner.penalty(traj)
    assert pen > 0.0
    total = traj.propagate_gradient(grad_c, grad_t)

    def penalty(q: np.ndarray, d: np.ndarray) -> float:
        return planner.penalty(MincoTrajectory(head, tail, q, d))[0]

    assert_gradient(total.waypoints, central_difference(lambda q: penalty(q, durations), waypoints, 1e-7))
    assert_gradient(total.durations, central_difference(lambda d: penalty(waypoints, d), durations, 1e-8))


@pytest.fixture(scope="module")
def paper_plans() -> dict[float, object]:
    plans = {}
    for incline in (90.0, 45.0, 135.0):
        plans[incline] = PerchPlanner(PerchProblem(incline_deg=incline, mass_kg=MASS_KG)).plan()
    return plans


@pytest.mark.parametrize("incline", [90.0, 45.0, 135.0])
def test_paper_case_terminal_thrust_direction_within_1_deg(paper_plans: dict, incline: float) -> None:
    plan = paper_plans[incline]
    problem = plan.problem
    end = plan.sample(plan.duration)
    force = end.a + np.array([0.0, 0.0, GRAVITY])
    angle = math.degrees(math.acos(np.clip(force @ problem.thrust_direction / np.linalg.norm(force), -1, 1)))
    assert angle < 1.0
    # Perched attitude: body +z along plane +z (top side to the surface), both signs.
    z_body = flatness.quaternion_to_rotation(end.quaternion)[:, 2]
    assert math.degrees(math.acos(np.clip(z_body @ problem.rotation[:, 2], -1, 1))) < 1.0
    assert np.sign(end.thrust) == (-1 if incline > 120 else 1)


def _assert_within_limits_on_dense_grid(plan: PerchPlan) -> None:
    """Every limit holds to 2% on a 4001-point grid (~0.5 ms spacing), not only at samples."""
    limits = plan.problem.limits
    ref = plan.sample(np.linspace(0.0, plan.duration, 4001))
    assert np.linalg.norm(ref.v, axis=1).max() <= 1.02 * limits.max_speed_m_s
    assert np.abs(ref.thrust).max() <= 1.02 * plan.problem.max_thrust()
    assert np.abs(ref.thrust).min() >= 0.98 * limits.min_thrust_m_s2
    assert np.linalg.norm(ref.body_rates[:, :2], axis=1).max() <= 1.02 * limits.max_tilt_rate_rad_s
    # Yaw is held and the motion is planar, so the full body rate obeys the limit too.
    assert np.linalg.norm(ref.body_rates, axis=1).max() <= 1.02 * limits.max_tilt_rate_rad_s
    # The path never comes closer to the surface than the clearance (2% slack).
    depth = ref.p @ plan.problem.rotation[:, 2]
    assert depth.max() <= -0.98 * plan.problem.clearance_m


@pytest.mark.parametrize("incline", [90.0, 45.0, 135.0])
def test_paper_case_limits_within_2_percent_on_dense_grid(paper_plans: dict, incline: float) -> None:
    _assert_within_limits_on_dense_grid(paper_plans[incline])


@pytest.mark.parametrize("incline", [90.0, 45.0, 135.0])
def test_paper_case_reaches_target_attitude_under_2_s_from_hover(paper_plans: dict, incline: float) -> None:
    plan = paper_plans[incline]
    assert plan.converged
    assert plan.duration < 2.0
    start = plan.sample(0.0)
    np.testing.assert_allclose(start.p, plan.problem.start_position(), atol=1e-12)
    # Hover: zero velocity and acceleration (for s = 3 the start jerk is free).
    np.testing.assert_allclose(np.concatenate([start.v, start.a]), 0.0, atol=1e-12)
    np.testing.assert_allclose(plan.sample(plan.duration).p, plan.problem.end_position(), atol=1e-9)


# Best known minima of J + rho T + P for the paper cases; the worse local minima that other
# settings fall into sit at >= 600 (wall) and >= 379 (slopes).
@pytest.mark.parametrize(("incline", "best"), [(90.0, 560.06), (45.0, 361.18), (135.0, 361.18)])
def test_paper_case_reaches_best_known_minimum(paper_plans: dict, incline: float, best: float) -> None:
    assert paper_plans[incline].cost <= 1.005 * best


def test_wall_cold_plans_from_perturbed_starts_stay_in_the_good_basin() -> None:
    planner = PerchPlanner(PerchProblem(incline_deg=90.0, mass_kg=MASS_KG))
    rng = np.random.default_rng(8)
    for _ in range(5):
        plan = planner.plan(start=planner.problem.start_position() + rng.uniform(-0.03, 0.03, 3))
        assert plan.converged
        assert plan.cost < 580.0
        _assert_within_limits_on_dense_grid(plan)


def test_sample_shapes_and_clamping(paper_plans: dict) -> None:
    plan = paper_plans[45.0]
    p, v, a, j, thrust, quaternion, body_rates = plan.sample(np.array([0.0, 0.5, 10.0]))
    assert p.shape == v.shape == a.shape == j.shape == body_rates.shape == (3, 3)
    assert thrust.shape == (3,) and quaternion.shape == (3, 4)
    np.testing.assert_allclose(p[2], plan.sample(plan.duration).p)  # clamped to the end
    scalar = plan.sample(0.3)
    assert scalar.p.shape == (3,) and np.ndim(scalar.thrust) == 0


def test_warm_start_from_perturbed_start_converges_fast(paper_plans: dict) -> None:
    plan = paper_plans[90.0]
    planner = PerchPlanner(plan.problem)
    start = plan.problem.start_position() + np.array([0.02, -0.01, 0.015])
    warm = planner.plan(start=start, warm_start=plan)
    cold = planner.plan(start=start)
    assert warm.converged
    assert warm.iterations < cold.iterations / 2
    _assert_within_limits_on_dense_grid(warm)
    assert warm.cost == pytest.approx(cold.cost, rel=2e-2)
    np.testing.assert_allclose(warm.sample(0.0).p, start, atol=1e-12)


def test_terminal_normal_speed_floor_is_met_by_a_reversed_plan() -> None:
    # The scripted pipeline's reversed-thrust approach at 120 deg: end still moving toward the plane.
    problem = PerchProblem(
        incline_deg=120.0,
        mass_kg=MASS_KG,
        standoff_m=0.07,
        clearance_m=0.055,
        min_terminal_normal_speed_m_s=0.4,
        max_terminal_normal_speed_m_s=0.6,
    )
    plan = PerchPlanner(problem).plan()
    normal_speed = float(plan.sample(plan.duration).v @ problem.rotation[:, 2])
    assert 0.4 - 1e-6 <= normal_speed <= 0.6 + 1e-6


def test_terminal_thrust_cap_is_met_by_a_reversed_plan_onto_a_steep_slope() -> None:
    # 112 deg: uncapped, this reversed plan ends braking its approach at 5 m/s^2 of reversed thrust.
    kwargs = dict(
        incline_deg=112.0,
        mass_kg=MASS_KG,
        standoff_m=0.07,
        clearance_m=0.055,
        min_terminal_normal_speed_m_s=0.4,
        max_terminal_normal_speed_m_s=0.6,
    )
    free = PerchPlanner(PerchProblem(**kwargs)).plan()
    capped = PerchPlanner(PerchProblem(max_terminal_thrust_m_s2=3.0, **kwargs)).plan()
    assert abs(free.sample(free.duration).thrust) > 4.5
    assert abs(capped.sample(capped.duration).thrust) <= 3.0 + 1e-6
    _assert_within_limits_on_dense_grid(capped)


def test_plan_optimises_on_one_blas_thread_and_restores_the_count() -> None:
    # The optimiser's BLAS calls are tiny: more threads only cost hand-offs (docs/performance.md).
    from threadpoolctl import threadpool_info, threadpool_limits

    planner = PerchPlanner(PerchProblem(incline_deg=45.0, mass_kg=MASS_KG))
    seen: list[set[int]] = []
    objective = planner.objective

    def recording(x: np.ndarray, head: np.ndarray) -> tuple[float, np.ndarray]:
        seen.append({lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"})
        return objective(x, head)

    planner.objective = recording
    with threadpool_limits(limits=2, user_api="blas"):
        plan = planner.plan()
        after = {lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"}
    assert plan.converged and seen
    assert all(counts == {1} for counts in seen)
    assert after == {2}
