"""The plane frame helpers: rotation and quaternion agree."""

import mujoco
import numpy as np
import pytest

from perch_gym.sim.frames import plane_quaternion, plane_rotation

CASES = [(0.0, 0.0), (45.0, 30.0), (90.0, -60.0), (135.0, 10.0), (180.0, 0.0)]


@pytest.mark.parametrize("incline, yaw", CASES)
def test_plane_quaternion_is_the_plane_rotation(incline, yaw):
    rot = plane_rotation(incline, yaw)
    quat = plane_quaternion(rot)
    assert quat.shape == (4,) and quat.dtype == np.float64
    assert np.linalg.norm(quat) == pytest.approx(1.0)
    back = np.empty(9)
    mujoco.mju_quat2Mat(back, quat)
    np.testing.assert_allclose(back.reshape(3, 3), rot, atol=1e-12)


def test_plane_quaternion_reads_any_memory_layout():
    rot = plane_rotation(60.0, 20.0)
    np.testing.assert_array_equal(plane_quaternion(np.asfortranarray(rot)), plane_quaternion(rot))
