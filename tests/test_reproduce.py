"""perch-gym reproduce: the paper's experiments, checked against the paper's numbers."""

import json

import pytest

from perch_gym.baselines.benchmark import reproduce


@pytest.fixture(scope="module")
def summary(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    return reproduce.run(out, seed=0, gust_seconds=5.0), out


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


def test_perch_power_saving_within_5_points_of_the_paper(summary):
    demos = summary[0]["demonstrations"]
    for incline, paper_saving in reproduce.PAPER["saving"].items():
        d = demos[f"{incline:.0f}"]
        assert d["success"], incline
        saving = 1.0 - d["holding_power_w"] / d["hover_power_w"]
        assert saving == pytest.approx(paper_saving, abs=0.05), incline
    assert demos["0"]["hover_power_w"] == pytest.approx(reproduce.PAPER["hover_power_w"], rel=0.02)


def test_rotors_off_beyond_case_c_and_the_ceilings_throttle_search(summary):
    demos = summary[0]["demonstrations"]
    for incline in ("135", "180"):
        assert demos[incline]["success"] and demos[incline]["throttle_phase"] == "rotors_off"
    ceiling = demos["0"]
    assert ceiling["t_min"] == pytest.approx(reproduce.PAPER["t_min_ceiling"], abs=0.03)
    assert ceiling["t_perch"] == pytest.approx(ceiling["t_min"] + 0.05)


def test_gust_moves_the_hovering_vehicle_far_more_than_the_perched_one(summary):
    gust = summary[0]["gust"]
    assert gust["perched"]["held"] and gust["hovering"]["held"]
    assert gust["perched"]["rmse_m"] <= 0.005
    assert gust["hovering"]["rmse_m"] >= 10 * gust["perched"]["rmse_m"]
