"""perch-gym reproduce: the paper's experiments, checked against the paper's numbers.

The full run (five scripted episodes and the gust, about 30 s) is slow-marked.
Faster checks of the same physics run by default: the scripted perch of each
paper case (tests/test_scripted.py), the calibrated savings, T_min and the
rotors-off holds by static trials (tests/test_calibration.py), the perched and
hovering gust (tests/test_benchmark.py, tests/test_gust.py); the table this
command writes is checked here on hand-made results.
"""

import argparse
import json
import math

import pytest

from perch_gym.baselines.benchmark import reproduce


def demo(hover, held, success=True, phase="hold", t_min=None, t_perch=None, tilt=None):
    """The fields of a reproduce.demonstration result that the table reads."""
    return {
        "hover_power_w": hover, "holding_power_w": held, "success": success, "throttle_phase": phase,
        "t_min": t_min, "t_perch": t_perch, "tilt_time_s": tilt,
    }  # fmt: skip


def test_the_table_quotes_the_paper_beside_the_simulated_figures():
    demos = {
        0.0: demo(520.0, 338.0, t_min=0.291, t_perch=0.341, tilt=1.2),
        45.0: demo(520.0, 400.0, success=False),  # saving 1 - 400 / 520 = 23%
        90.0: demo(520.0, None, tilt=0.8),
        135.0: demo(520.0, 21.0, phase="rotors_off", tilt=1.5),
        180.0: demo(520.0, 30.0, t_perch=0.12, tilt=1.9),
    }
    gusts = {"hovering": {"rmse_m": 0.06}, "perched": {"rmse_m": 0.002}, "seconds": 5.0, "turbulence": None}
    assert reproduce.paper_table(demos, gusts) == [
        ["free-air hover power", "517 W", "520 W"],
        ["perch power at 0 deg (saving)", "340 W (35%)", "338 W (35%)"],
        ["perch power at 45 deg (saving)", "394 W (24%)", "400 W (23%), not perched"],
        ["perch power at 90 deg (saving)", "348 W (33%)", "- (-)"],
        ["perch at 135 deg", "rotors off, ~0 W", "rotors off, 21 W"],
        ["perch at 180 deg", "rotors off, ~0 W", "held at T = 0.12, 30 W"],
        ["throttle search at 0 deg: T_min, T_perch", "0.29, 0.34", "0.291, 0.341"],
        ["tilt to the target angle", "< 2 s", "1.90 s at most"],
        ["gust 5 m/s steady for 5 s: RMSE hovering, perched", "60 mm, 3 mm", "60 mm, 2 mm"],
    ]


@pytest.mark.parametrize(
    ("gust_seconds", "turbulence", "steady", "named"),
    [(0.5, None, False, "--gust-seconds"), (5.0, (2.0, 3.0), False, "--gust-turbulence INTENSITY"),
     (5.0, (0.2, math.inf), False, "--gust-turbulence LENGTH_M"),
     (5.0, (0.2, 3.0), True, "--steady-gust and --gust-turbulence")],
)  # fmt: skip
def test_bad_options_are_refused_before_any_work(tmp_path, gust_seconds, turbulence, steady, named):
    args = argparse.Namespace(
        out=str(tmp_path / "out"),
        seed=0,
        gust_seconds=gust_seconds,
        gust_turbulence=turbulence,
        steady_gust=steady,
    )
    with pytest.raises(ValueError, match=named):
        reproduce.main(args)
    assert not (tmp_path / "out").exists()


@pytest.fixture(scope="module")
def summary(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    return reproduce.run(out, seed=0, gust_seconds=5.0), out


@pytest.mark.slow
def test_writes_the_table_and_every_figure(summary):
    result, out = summary
    names = {p.name for p in out.iterdir()}
    assert {"reproduce.json", "reproduce.md"} <= names
    assert {
        f"fig{n}" for n in ("5_trajectories", "6_wall_roll", "8_throttle_search", "9_power", "11_gust")
    } <= {p.stem for p in out.glob("*.png")}
    saved = json.loads((out / "reproduce.json").read_text())
    assert saved["table"] == result["table"] and len(saved["table"]) == 9
    assert "| perch power at 45 deg (saving) | 394 W (24%) |" in (out / "reproduce.md").read_text()


@pytest.mark.slow
def test_perch_power_saving_within_5_points_of_the_paper(summary):
    demos = summary[0]["demonstrations"]
    for incline, paper_saving in reproduce.PAPER["saving"].items():
        d = demos[f"{incline:.0f}"]
        assert d["success"], incline
        saving = 1.0 - d["holding_power_w"] / d["hover_power_w"]
        assert saving == pytest.approx(paper_saving, abs=0.05), incline
    assert demos["0"]["hover_power_w"] == pytest.approx(reproduce.PAPER["hover_power_w"], rel=0.02)


@pytest.mark.slow
def test_rotors_off_beyond_case_c_and_the_ceilings_throttle_search(summary):
    demos = summary[0]["demonstrations"]
    for incline in ("135", "180"):
        assert demos[incline]["success"] and demos[incline]["throttle_phase"] == "rotors_off"
    ceiling = demos["0"]
    assert ceiling["t_min"] == pytest.approx(reproduce.PAPER["t_min_ceiling"], abs=0.03)
    assert ceiling["t_perch"] == pytest.approx(ceiling["t_min"] + 0.05)


@pytest.mark.slow
def test_gust_moves_the_hovering_vehicle_far_more_than_the_perched_one(summary):
    gust = summary[0]["gust"]
    assert gust["perched"]["held"] and gust["hovering"]["held"]
    assert gust["perched"]["rmse_m"] <= 0.005
    assert gust["hovering"]["rmse_m"] >= 10 * gust["perched"]["rmse_m"]
