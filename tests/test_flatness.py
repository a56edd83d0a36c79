"""Tests for perch_gym.baselines.scripted.flatness: round trips, both thrust signs, body rates."""

from __future__ import annotations

import numpy as np
import pytest

from perch_gym import control
from perch_gym.baselines.scripted import flatness
from perch_gym.params import GRAVITY


def _random_accelerations(rng: np.random.Generator, count: int) -> np.ndarray:
    return rng.normal(scale=8.0, size=(count, 3))


# Accelerations whose thrust vector a + g e_z is vertical, reversed (needs
# the upside-down attitude for positive thrust), horizontal along each
# axis, and tilted 1e-4 rad from vertical.
_SPECIAL_ACCELERATIONS = np.array(
    [
        [0.0, 0.0, 0.0],
        [0.0, 0.0, -2.0 * GRAVITY],
        [5.0, 0.0, -GRAVITY],
        [0.0, 5.0, -GRAVITY],
        [0.0, -5.0, -GRAVITY],
        [1e-4 * GRAVITY, 0.0, 0.0],
        [0.0, 1e-4 * GRAVITY, -2.0 * GRAVITY],
    ]
)


@pytest.mark.parametrize("sign", [1, -1])
def test_round_trip_attitude_to_acceleration_within_1e9(sign: int) -> None:
    rng = np.random.default_rng(0)
    acc = np.concatenate([_random_accelerations(rng, 200), _SPECIAL_ACCELERATIONS])
    jerk = rng.normal(size=acc.shape)
    yaw = rng.uniform(-np.pi, np.pi, len(acc))
    state = flatness.flat_to_state(acc, jerk, yaw, 0.3, thrust_sign=sign)
    back = flatness.thrust_acceleration(state.thrust, state.quaternion)
    np.testing.assert_allclose(back, acc, rtol=0.0, atol=1e-9)
    assert np.all(np.sign(state.thrust) == sign)


@pytest.mark.parametrize("sign", [1, -1])
def test_body_z_along_signed_thrust_vector_and_rotation_orthonormal(sign: int) -> None:
    rng = np.random.default_rng(1)
    acc = np.concatenate([_random_accelerations(rng, 50), _SPECIAL_ACCELERATIONS])
    state = flatness.flat_to_state(acc, np.zeros_like(acc), 0.7, 0.0, thrust_sign=sign)
    force = acc + np.array([0.0, 0.0, GRAVITY])
    expected_z = sign * force / np.linalg.norm(force, axis=1, keepdims=True)
    np.testing.assert_allclose(state.rotation[:, :, 2], expected_z, atol=1e-12)
    eye = np.einsum("nji,njk->nik", state.rotation, state.rotation)
    np.testing.assert_allclose(eye, np.broadcast_to(np.eye(3), eye.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(state.rotation), 1.0, atol=1e-12)
    # Quaternion and matrix describe the same rotation (1e-12).
    np.testing.assert_allclose(flatness.quaternion_to_rotation(state.quaternion), state.rotation, atol=1e-12)


def test_negative_solution_is_positive_rolled_180_deg_about_body_x() -> None:
    acc = np.array([[1.0, 2.0, 3.0], [0.0, 5.0, -GRAVITY]])
    positive, negative = flatness.both_solutions(acc, np.zeros_like(acc), 0.4)
    np.testing.assert_allclose(negative.rotation[:, :, 0], positive.rotation[:, :, 0], atol=1e-12)
    np.testing.assert_allclose(negative.rotation[:, :, 1:], -positive.rotation[:, :, 1:], atol=1e-12)
    np.testing.assert_allclose(
        flatness.attitude_distance(positive.quaternion, negative.quaternion), np.pi, atol=1e-7
    )
    np.testing.assert_allclose(negative.thrust, -positive.thrust)


def test_upside_down_hover_with_negative_thrust() -> None:
    state = flatness.flat_to_state(np.zeros(3), np.zeros(3), 0.0, 0.0, thrust_sign=-1)
    np.testing.assert_allclose(state.rotation[:, 2], [0.0, 0.0, -1.0], atol=1e-15)
    assert state.thrust == pytest.approx(-GRAVITY, abs=1e-12)


def test_yaw_is_respected_when_level() -> None:
    state = flatness.flat_to_state(np.zeros(3), np.zeros(3), 1.2, 0.0)
    np.testing.assert_allclose(state.rotation[:, 0], [np.cos(1.2), np.sin(1.2), 0.0], atol=1e-12)


@pytest.mark.parametrize("sign", [1, -1])
@pytest.mark.parametrize("case", ["generic", "heading_parallel_to_thrust"])
def test_body_rates_match_finite_difference_of_attitude_1e6(sign: int, case: str) -> None:
    """omega_body = vee(R^T dR/dt), R from central differences (h = 1e-5 s)."""
    rng = np.random.default_rng(3)

    def flat(t: float) -> tuple[np.ndarray, np.ndarray, float]:
        if case == "generic":
            acc = np.array([2.0 * np.sin(t), 3.0 * np.cos(2 * t), 1.5 * t])
            jerk = np.array([2.0 * np.cos(t), -6.0 * np.sin(2 * t), 1.5])
        else:  # thrust axis sweeps through the heading direction (fallback branch)
            acc = np.array([GRAVITY + 2.0 * t, 0.0, -GRAVITY + 1e-7 * t])
            jerk = np.array([2.0, 0.0, 1e-7])
        return acc, jerk, 0.5 * t

    for t in rng.uniform(0.2, 1.0, 5):
        h = 1e-5
        rot = [
            flatness.flat_to_state(*flat(tt)[:2], flat(tt)[2], 0.5, thrust_sign=sign).rotation
            for tt in (t - h, t + h)
        ]
        acc, jerk, yaw = flat(t)
        state = flatness.flat_to_state(acc, jerk, yaw, 0.5, thrust_sign=sign)
        omega_hat = state.rotation.T @ (rot[1] - rot[0]) / (2 * h)
        fd = np.array([omega_hat[2, 1], omega_hat[0, 2], omega_hat[1, 0]])
        np.testing.assert_allclose(state.body_rates, fd, atol=1e-6 * max(1.0, np.abs(fd).max()))


def test_closest_solution_avoids_flips() -> None:
    acc = np.array([[0.0, 3.0, 0.0], [0.0, 3.0, 0.0]])
    upright = np.array([1.0, 0.0, 0.0, 0.0])
    inverted = np.array([0.0, 1.0, 0.0, 0.0])  # 180 deg about x
    state, sign = flatness.closest_solution(acc, np.zeros_like(acc), np.stack([upright, inverted]))
    np.testing.assert_array_equal(sign, [1, -1])
    assert state.thrust[0] > 0 > state.thrust[1]
    assert state.rotation[1, 2, 2] < 0  # the inverted one keeps body z down


def test_quaternion_conversion_round_trip_all_branches() -> None:
    rng = np.random.default_rng(4)
    quats = rng.normal(size=(500, 4))
    quats = np.concatenate([quats, np.eye(4), -np.eye(4)])
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    back = flatness.rotation_to_quaternion(flatness.quaternion_to_rotation(quats))
    np.testing.assert_allclose(np.abs(np.einsum("ni,ni->n", back, quats)), 1.0, atol=1e-12)
    assert np.all(back[:, 0] >= 0.0)


def test_bad_inputs_raise() -> None:
    with pytest.raises(ValueError, match="thrust_sign"):
        flatness.flat_to_state(np.zeros(3), np.zeros(3), thrust_sign=0)
    with pytest.raises(ValueError, match="acceleration"):
        flatness.flat_to_state(np.zeros(2), np.zeros(3))
    with pytest.raises(ValueError, match="free fall"):
        flatness.flat_to_state(np.array([0.0, 0.0, -GRAVITY]), np.zeros(3))
    with pytest.raises(ValueError, match="velocity"):
        flatness.flat_to_state(np.zeros(3), np.zeros(3), drag_per_mass=0.1)


def test_linear_drag_adds_to_required_force() -> None:
    vel = np.array([1.0, 0.0, 0.0])
    state = flatness.flat_to_state(np.zeros(3), np.zeros(3), velocity=vel, drag_per_mass=0.5)
    expected = np.array([0.5, 0.0, GRAVITY])
    assert state.thrust == pytest.approx(np.linalg.norm(expected), rel=1e-12)
    np.testing.assert_allclose(state.rotation[:, 2], expected / np.linalg.norm(expected), atol=1e-12)


def test_one_thrust_sign_rule_even_with_a_large_yaw_error() -> None:
    """Hover wanted (yaw 0); the vehicle is yawed 180 deg and pitched 60 deg, body +z still half up.

    By attitude distance (the old flatness rule, yaw included) the reversed solution was nearer
    (120 deg against 180 deg) and would flip the vehicle; by body +z (the controller's rule) the
    positive one is. Now both use control.thrust_sign and agree: positive, no flip.
    """
    c, s = np.cos(np.radians(60.0)), np.sin(np.radians(60.0))
    yawed = np.diag([-1.0, -1.0, 1.0])  # Rz(180 deg)
    pitched = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # Ry(60 deg)
    current = flatness.rotation_to_quaternion(yawed @ pitched)
    acc = np.zeros(3)
    positive, negative = flatness.both_solutions(acc, acc)
    old_rule_negative = flatness.attitude_distance(negative.quaternion, current) < flatness.attitude_distance(
        positive.quaternion, current
    )
    assert old_rule_negative  # the case where the two old rules disagreed

    state, sign = flatness.closest_solution(acc, acc, current)
    current_z = flatness.quaternion_to_rotation(current)[:, 2]
    controller_thrust, _ = control.choose_thrust_attitude(acc + [0.0, 0.0, GRAVITY], current_z)
    assert sign == 1 and state.thrust > 0 and controller_thrust > 0
    assert control.thrust_sign(positive.rotation[:, 2], current_z) == sign


def test_closest_solution_sign_is_thrust_sign_for_random_attitudes() -> None:
    rng = np.random.default_rng(11)
    acc = rng.normal(0.0, 6.0, (400, 3))
    current = rng.normal(size=(400, 4))
    _, sign = flatness.closest_solution(acc, np.zeros_like(acc), current, yaw=rng.uniform(-3, 3, 400))
    current_z = flatness.quaternion_to_rotation(current)[:, :, 2]
    for k in range(400):
        thrust, _ = control.choose_thrust_attitude(acc[k] + [0.0, 0.0, GRAVITY], current_z[k])
        assert np.sign(thrust) == sign[k]
