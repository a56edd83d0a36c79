"""Shared pytest set-up: headless rendering before MuJoCo is imported anywhere, and the shared fixtures.

Constants that a ``parametrize`` needs at import time (the env ids) live in
``tests/helpers.py``: pytest advises against importing ``conftest.py``.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402  (after MUJOCO_GL)


@pytest.fixture(scope="module")
def sim():
    """One nominal QuadSim per test module; each test poses the board and the vehicle before use."""
    from perch_gym.sim import QuadSim

    return QuadSim()


@pytest.fixture
def make_env():
    """``make_env(env_id=CEILING, **kwargs)``: ``gym.make`` with no defaults of its own.

    The envs it made are closed when the test ends.
    """
    import gymnasium as gym

    from tests.helpers import CEILING

    made = []

    def make(env_id: str = CEILING, **kwargs) -> gym.Env:
        made.append(gym.make(env_id, **kwargs))
        return made[-1]

    yield make
    for env in made:
        env.close()
