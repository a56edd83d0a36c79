"""The guard-gap design study: the calibrated gap gives the paper's perch; gap: saving against clearance."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from perch_gym.tools import calibration, design

# Fig. 8 and Fig. 9 of the paper, for the calibrated vehicle (gap 10.9 mm) on the ceiling:
# T_min 0.29 and 340 W held; free-air hover 517 W.
PAPER_CEILING_T_MIN, PAPER_CEILING_POWER_W, PAPER_HOVER_W = 0.29, 340.0, 517.0


@pytest.fixture(scope="module")
def ceiling_points():
    return {gap: design.design_point(gap, 0.0, design.DEFAULT_TOUCH_SPEED) for gap in (6.0, 10.9, 25.0)}


def test_the_calibrated_gap_gives_the_papers_ceiling_perch(ceiling_points):
    point = ceiling_points[10.9]
    assert point.held
    assert point.t_min == pytest.approx(PAPER_CEILING_T_MIN, abs=0.01)
    assert point.perch_power_w == pytest.approx(PAPER_CEILING_POWER_W, rel=0.03)
    assert point.hover_power_w == pytest.approx(PAPER_HOVER_W, rel=0.01)
    assert point.saving == pytest.approx(1.0 - point.perch_power_w / point.hover_power_w, rel=1e-12)


def test_a_smaller_gap_saves_more_on_the_ceiling(ceiling_points):
    """The ceiling effect grows as the rotors come closer to the plane (h/R falls): less throttle holds."""
    small, calibrated, large = (ceiling_points[g] for g in (6.0, 10.9, 25.0))
    assert small.t_min < calibrated.t_min < large.t_min
    assert small.saving > calibrated.saving > large.saving > 0.0
    assert design.best_gaps([small, calibrated, large]) == {0.0: 6.0}


def test_the_touch_leaves_less_than_the_gap_and_a_small_gap_too_little(ceiling_points):
    for gap, point in ceiling_points.items():
        # The pads' soft contact gives under a 1.5 m/s touch: the disks come closer than the gap.
        assert 0.0 < point.touch_clearance_mm < gap
    # The compression is the pads', the same whatever the gap (within 0.5 mm).
    compressions = [gap - p.touch_clearance_mm for gap, p in ceiling_points.items()]
    assert max(compressions) - min(compressions) < 0.5
    assert ceiling_points[6.0].touch_clearance_mm < design.PROP_CLEARANCE_MM
    assert ceiling_points[25.0].touch_clearance_mm > design.PROP_CLEARANCE_MM


def test_a_softer_touch_keeps_more_clearance():
    params = design.vehicle_with_gap(10.9)
    hover, _ = calibration.hover_throttle(calibration.make_sim(params))
    hard = design.touch_clearance_mm(params, 0.0, 1.5, hover)
    soft = design.touch_clearance_mm(params, 0.0, 0.3, hover)
    assert soft > hard


def test_outputs_hold_the_records(tmp_path, ceiling_points):
    points = list(ceiling_points.values())
    paths = design.write_outputs(points, tmp_path, design.DEFAULT_TOUCH_SPEED)
    assert sorted(p.name for p in paths) == ["design.json", "design.md", "design.png"]
    record = json.loads((tmp_path / "design.json").read_text())
    assert [r["guard_gap_mm"] for r in record["records"]] == [6.0, 10.9, 25.0]
    for key in ("guard_gap_mm", "incline_deg", "t_min", "perch_power_w", "saving", "touch_clearance_mm"):
        assert key in record["records"][0]
    assert record["best_gap_mm_by_incline"] == {"0": 6.0}
    assert "| 10.9 | 0 |" in (tmp_path / "design.md").read_text()
    assert not list(tmp_path.glob(".*"))  # no temporary file left behind


@pytest.mark.parametrize("option, value", [("--gaps-mm", "4"), ("--inclines", "190"), ("--touch-speed", "0")])
def test_the_cli_refuses_a_bad_option_before_any_work(tmp_path, option, value):
    result = subprocess.run(
        [sys.executable, "-m", "perch_gym", "design", option, value, "--out", str(tmp_path / "d")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2 and option in result.stderr
    assert not (tmp_path / "d").exists()
