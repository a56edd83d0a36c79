"""The gust tests: the wind they blow (the fan jet by default), determinism, the PX4 hovering reference."""

import dataclasses

import numpy as np
import pytest

import perch_gym  # noqa: F401
from perch_gym.baselines.benchmark import gust
from perch_gym.baselines.benchmark.flights import hover_gust_episode
from perch_gym.baselines.benchmark.pilots import act
from perch_gym.control.px4_hover import PX4HoverController
from perch_gym.params import TurbulenceParams
from tests.helpers import CEILING

TURBULENT = dataclasses.replace(TurbulenceParams(), intensity=0.25, length_m=3.0)


def hover(turbulence, seed=0, seconds=5.0):
    return hover_gust_episode(seed, seconds, turbulence=turbulence)  # over the ceiling


def test_the_gust_wind_is_the_mean_along_plane_x_with_the_requested_turbulence(make_env):
    env = make_env(CEILING, max_episode_seconds=300.0)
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
    # step, and it keeps coming, where the steady gust's transient dies out. Over 10 s
    # the transient is most of the steady RMSE (54 mm); the turbulence adds about as much
    # again in quadrature.
    excess = np.sqrt(np.mean([r["rmse_m"] for r in turbulent]) ** 2 - steady["rmse_m"] ** 2)
    assert excess > 0.5 * steady["rmse_m"]


def test_the_steady_hover_gust_is_the_uniform_wind_set_once_under_the_px4_loops(make_env):
    """turbulence=None is the steady wind set once; the hovering reference is PX4HoverController."""
    seconds = 5.0
    env = make_env(CEILING, max_episode_seconds=seconds + 1.0)
    obs, info = env.reset(seed=0)
    sim = env.unwrapped.sim
    controller = PX4HoverController(
        sim.mass_kg, sim.params.rotor.max_thrust_n, np.array(info["position"]), env.unwrapped.dt
    )
    sim.set_wind(gust.gust_wind(env, gust.GUST_SPEED_M_S))
    window = []
    for _ in range(round(seconds / env.unwrapped.dt)):
        obs, *_, info = env.step(act(controller, obs, not window)[0])
        window.append(info["position"])
    expected = gust.position_rmse_m(np.array(window))
    assert hover(None, seconds=seconds)["rmse_m"] == expected


def test_the_default_gust_is_the_paper_fan_jet_at_1_m(make_env):
    assert gust.GUST_SPEED_M_S == pytest.approx(5.0)  # the paper's 5 m/s at the vehicle
    assert gust.FAN_TURBULENCE == gust.PAPER_FAN.turbulence(1.0)
    env = make_env(CEILING, max_episode_seconds=40.0)
    env.reset(seed=3)
    fan = gust.gust_winds(env, gust.GUST_SPEED_M_S, gust.FAN_TURBULENCE)
    blown = np.array([next(fan) for _ in range(40_000)])  # 400 s: 10,000 times L / V
    sigma_u = gust.FAN_TURBULENCE.intensity * 5.0
    assert blown[:, 0].std() == pytest.approx(sigma_u, rel=0.10)
    assert blown[:, 1].std() == pytest.approx(0.8 * sigma_u, rel=0.10)  # the jet's transverse ratio


@pytest.mark.parametrize(("values", "name"), [((1.5, 3.0), "INTENSITY"), ((0.2, 0.0), "LENGTH_M")])
def test_reproduce_rejects_a_bad_gust_turbulence_before_any_work(values, name, tmp_path):
    import argparse

    from perch_gym.baselines.benchmark import reproduce

    args = argparse.Namespace(
        out=str(tmp_path / "out"), seed=0, gust_seconds=5.0, gust_turbulence=list(values), steady_gust=False
    )
    with pytest.raises(ValueError, match=f"--gust-turbulence {name}"):
        reproduce.main(args)
    assert not (tmp_path / "out").exists()


def test_reproduce_gust_experiment_flies_the_turbulent_gust():
    from perch_gym.baselines.benchmark import reproduce

    steady = reproduce.gust_experiment(0, 3.0, None)
    turbulent = reproduce.gust_experiment(0, 3.0, TURBULENT)
    fan = reproduce.gust_experiment(0, 3.0)
    assert steady["turbulence"] is None
    assert turbulent["turbulence"] == {"source": "Dryden", "intensity": 0.25, "length_m": 3.0}
    assert fan["turbulence"]["source"] == "fan jet at 1 m"
    assert turbulent["perched"]["held"] and turbulent["hovering"]["held"]
    assert turbulent["hovering"]["rmse_m"] != steady["hovering"]["rmse_m"]


@pytest.mark.parametrize("seed", [0, 1])
def test_the_fan_moves_the_hovering_vehicle_by_the_papers_60_mm_within_25_percent(seed):
    result = hover(gust.FAN_TURBULENCE, seed=seed, seconds=gust.GUST_SECONDS)
    assert result["held"]
    assert 0.045 <= result["rmse_m"] <= 0.075
