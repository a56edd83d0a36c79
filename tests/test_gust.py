"""The gust tests with a turbulent gust: the wind they blow, determinism, and the steady default unchanged."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import perch_gym  # noqa: F401
from perch_gym.baselines.benchmark import gust
from perch_gym.params import TurbulenceParams
from tests.helpers import CEILING

TURBULENT = dataclasses.replace(TurbulenceParams(), intensity=0.25, length_m=3.0)


def hover(turbulence, seed=0, seconds=5.0):
    env = gym.make(CEILING, max_episode_seconds=seconds + 1.0)
    return gust.hover_gust_test(env, seed, seconds=seconds, turbulence=turbulence)


def test_the_gust_wind_is_the_mean_along_plane_x_with_the_requested_turbulence():
    env = gym.make(CEILING, max_episode_seconds=300.0)
    env.reset(seed=1)
    winds = gust.gust_winds(env, 5.0, dataclasses.replace(TURBULENT, length_m=1.0))
    blown = np.array([next(winds) for _ in range(20_000)])  # 200 s of control steps: 1,000 times L / V
    np.testing.assert_allclose(blown.mean(axis=0), [5.0, 0.0, 0.0], atol=0.1)  # plane x is world x at 0 deg
    assert blown[:, 0].std() == pytest.approx(0.25 * 5.0, rel=0.10)
    steady = gust.gust_winds(env, 5.0, None)
    np.testing.assert_array_equal([next(steady) for _ in range(3)], np.tile([5.0, 0.0, 0.0], (3, 1)))


def test_a_turbulent_gust_moves_the_hovering_vehicle_more_and_is_seeded():
    steady = hover(None, seconds=10.0)
    turbulent = [hover(TURBULENT, seed=seed, seconds=10.0) for seed in range(3)]
    assert steady["held"] and all(r["held"] for r in turbulent)
    assert hover(TURBULENT, seed=0, seconds=10.0)["rmse_m"] == turbulent[0]["rmse_m"]
    assert len({r["rmse_m"] for r in turbulent}) == 3
    # sigma_u = 1.25 m/s on a 5 m/s mean: the drag's fluctuation is half the mean drag's
    # step, and it keeps coming, where the steady gust's transient dies out.
    assert np.mean([r["rmse_m"] for r in turbulent]) > 1.5 * steady["rmse_m"]


def test_the_steady_hover_gust_is_the_uniform_wind_of_before():
    """The default gust (no turbulence) is the steady wind set once, as the test set it before."""
    seconds = 5.0
    env = gym.make(CEILING, max_episode_seconds=seconds + 1.0)
    obs, info = env.reset(seed=0)
    sim = env.unwrapped.sim
    controller = gust.HoverController(sim.mass_kg, sim.params.rotor.max_thrust_n, np.array(info["position"]))
    sim.set_wind(gust.gust_wind(env, gust.GUST_SPEED_M_S))
    window = []
    for _ in range(round(seconds / env.unwrapped.dt)):
        obs, *_, info = env.step(gust.act(controller, obs, not window)[0])
        window.append(info["position"])
    expected = gust.position_rmse_m(np.array(window))
    assert hover(None, seconds=seconds)["rmse_m"] == expected


@pytest.mark.parametrize(("values", "name"), [((1.5, 3.0), "INTENSITY"), ((0.2, 0.0), "LENGTH_M")])
def test_reproduce_rejects_a_bad_gust_turbulence_before_any_work(values, name, tmp_path):
    import argparse

    from perch_gym.baselines.benchmark import reproduce

    args = argparse.Namespace(
        out=str(tmp_path / "out"), seed=0, gust_seconds=5.0, gust_turbulence=list(values)
    )
    with pytest.raises(ValueError, match=f"--gust-turbulence {name}"):
        reproduce.main(args)
    assert not (tmp_path / "out").exists()


def test_reproduce_gust_experiment_flies_the_turbulent_gust():
    from perch_gym.baselines.benchmark import reproduce

    steady = reproduce.gust_experiment(0, 3.0)
    turbulent = reproduce.gust_experiment(0, 3.0, TURBULENT)
    assert steady["turbulence"] is None
    assert turbulent["turbulence"] == {"intensity": 0.25, "length_m": 3.0}
    assert turbulent["perched"]["held"] and turbulent["hovering"]["held"]
    assert turbulent["hovering"]["rmse_m"] != steady["hovering"]["rmse_m"]
