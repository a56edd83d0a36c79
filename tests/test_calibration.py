"""The calibrated vehicle against the paper's measurements, and the fitter against known parameters.

Paper (Zou et al.): free-air hover 517 W at throttle 0.5; ceiling T_min 0.29,
held at T_perch = T_min + 0.05 for 340 W (Fig. 8); perch 340 / 394 / 348 W at
0 / 45 / 90 deg, savings 35 / 24 / 33% (Fig. 9); 135 and 180 deg with the
rotors off. The targets (issue 8): hover 517 W +- 2%; ceiling T_min / T_hover
in [0.52, 0.64]; savings within +-5 points, 45 deg the most expensive of
0 / 45 / 90; rotors off at 135 / 180 deg with < 1 mm creep in 10 s.

Every check here is a static hold in the simulator (press on, hold a command,
watch the pads and the position), seconds each; the full fit is slow-marked.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from perch_gym.params import PLAUSIBLE_RANGES, VehicleParams, apply_overrides
from perch_gym.sim import QuadSim
from perch_gym.tools import calibration

HOVER_W = 517.0  # the point of these tests: the paper's free-air hover power, quoted (the fit's target)


@pytest.fixture(scope="module")
def hover(sim):
    return calibration.hover_throttle(sim)  # (command, power)


def held(sim, incline, command, hover_command, seconds=calibration.DWELL_S):
    calibration.press_on(sim, incline, min(calibration.PRESS_FRACTION * hover_command, 1.0))
    return calibration.holds(sim, command, seconds)[0]


def t_min(sim, incline, hover_command):
    """Highest failing command: bisection of press-and-hold trials, to 0.2% of hover."""
    fail, hold = 0.2 * hover_command, hover_command
    assert held(sim, incline, hold, hover_command) and not held(sim, incline, fail, hover_command)
    while hold - fail > 0.002 * hover_command:
        mid = 0.5 * (fail + hold)
        fail, hold = (fail, mid) if held(sim, incline, mid, hover_command) else (mid, hold)
    return fail


@pytest.fixture(scope="module")
def perch_power(sim, hover):
    """Perch power (W) at T_perch = T_min + 0.1 x hover command (paper: +0.05 at hover 0.5)."""
    cache = {}

    def power(incline):
        if incline not in cache:
            command = t_min(sim, incline, hover[0]) + calibration.PERCH_MARGIN * hover[0]
            calibration.press_on(sim, incline, calibration.PRESS_FRACTION * hover[0])
            ok, watts = calibration.holds(sim, command, 3.0)
            assert ok, f"T_perch does not hold at {incline} deg"
            cache[incline] = watts
        return cache[incline]

    return power


def test_free_air_hover_power_and_throttle(hover):
    command, power = hover
    assert power == pytest.approx(HOVER_W, rel=0.02)
    assert command == pytest.approx(0.5, abs=0.01)  # the paper's hover throttle (ESC curve)


def test_ceiling_t_min_ratio_in_paper_band(sim, hover):
    """Paper 0.29 / 0.5 = 0.58; target band [0.52, 0.64] of the hover command."""
    assert held(sim, 0.0, 0.64 * hover[0], hover[0])
    assert not held(sim, 0.0, 0.52 * hover[0], hover[0])


@pytest.mark.parametrize("incline, saving", [(0.0, 35.0), (45.0, 24.0), (90.0, 33.0)])
def test_perch_saving_matches_paper(perch_power, incline, saving):
    assert 100.0 * (1.0 - perch_power(incline) / HOVER_W) == pytest.approx(saving, abs=5.0)


def test_45_deg_is_the_most_expensive(perch_power):
    assert perch_power(45.0) > max(perch_power(0.0), perch_power(90.0))


@pytest.mark.parametrize("incline", [135.0, 180.0])
def test_rotors_off_perch_creeps_under_1_mm_in_10_s(sim, hover, incline):
    assert held(sim, incline, sim.params.rotor.deadband, hover[0])  # holds down to the deadband: no T_min
    calibration.press_on(sim, incline, hover[0])
    start = sim.plane_frame_state()[0].copy()
    positions, on_board, _ = calibration.run_command(sim, 0.0, 10.0)
    assert on_board
    assert np.linalg.norm(positions - start, axis=1).max() < 1e-3
    assert sim.power_w() == pytest.approx(sim.params.power.avionics_power_w, abs=0.01)


def test_defaults_inside_plausible_ranges(sim):
    p = VehicleParams()
    values = {
        "thrust_curve": p.rotor.thrust_curve,
        "guard_gap_m": sim.guard_gap_m,
        "ceiling_a0": p.proximity.ceiling_a0,
        "no_load_power_w": p.power.no_load_power_w,
        "pad_friction": p.contact.pad_friction,
        "pad_adhesion_n": p.contact.pad_adhesion_n,
    }
    assert set(values) == set(PLAUSIBLE_RANGES) == set(calibration.FIT_NAMES)
    for name, value in values.items():
        lo, hi, _ = PLAUSIBLE_RANGES[name]
        assert lo <= value <= hi, name
    assert 0.6 < sim.efficiency < 0.9  # motor x ESC efficiency beyond the no-load loss


def _write_csv(path, rows, hover_throttle):
    lines = ["incline_deg,perch_power_w,t_min,t_perch,hover_throttle"]
    for incline, power, tmin in rows:
        lines.append(
            f"{incline},{'' if power is None else power},{'' if tmin is None else tmin},,{hover_throttle}"
        )
    path.write_text("\n".join(lines) + "\n")


def test_fitter_recovers_known_esc_curve_and_no_load_loss(tmp_path):
    """A CSV the simulator made with THR_MDL_FAC 0.3 and P0 = 25 W gives them back (CLI end to end)."""
    truth = apply_overrides(VehicleParams(), {"thrust_curve": 0.3, "no_load_power_w": 25.0})
    made = QuadSim(truth)
    hover_command, _ = calibration.hover_throttle(made)
    search = calibration.stepped_throttle_search(made, 0.0, hover_command)
    _write_csv(tmp_path / "m.csv", [(0.0, search.perch_power_w, None)], hover_command)
    from perch_gym.cli import main

    assert (
        main(["calibrate", "--data", str(tmp_path / "m.csv"), "--curve-step", "0", "--out", str(tmp_path)])
        == 0
    )
    result = json.loads((tmp_path / "calibration.json").read_text())
    fitted = {row["parameter"]: row["value"] for row in result["parameters"]}
    assert fitted["thrust_curve"] == pytest.approx(0.3, abs=2e-3)
    assert fitted["no_load_power_w"] == pytest.approx(25.0, abs=0.5)
    assert (tmp_path / "calibration.md").read_text().startswith("# perch-gym calibrate")
    assert (tmp_path / "calibration.png").stat().st_size > 1000


@pytest.mark.slow
def test_fitter_recovers_every_parameter(tmp_path):
    """All blocks: ESC curve, guard gap, no-load loss, mu0 and A, from 0 / 45 / 90 deg made with them."""
    known = {
        "thrust_curve": 0.35,
        "guard_gap_m": 0.012,
        "no_load_power_w": 30.0,
        "pad_friction": 0.8,
        "pad_adhesion_n": 3.0,
    }
    truth = apply_overrides(VehicleParams(), known)
    made = calibration.evaluate(truth, [0.0, 45.0, 90.0])
    hover_command = made.hover_command
    rows = [
        (s.incline_deg, s.perch_power_w, s.t_min if s.incline_deg == 0.0 else None) for s in made.searches
    ]
    _write_csv(tmp_path / "m.csv", rows, hover_command)
    targets = dataclasses.replace(calibration.read_targets(tmp_path / "m.csv"), hover_power_w=HOVER_W)
    fit = calibration.calibrate(targets)
    tolerances = {
        "thrust_curve": 2e-3,
        "guard_gap_m": 2e-4,
        "no_load_power_w": 1.0,
        "pad_friction": 0.05,
        "pad_adhesion_n": 0.3,
    }
    for name, value in known.items():
        assert fit.values[name] == pytest.approx(value, abs=tolerances[name]), name


@pytest.mark.parametrize(
    "cell, column, shown",
    [
        ("0,-340", "perch_power_w", "'-340'"),
        ("400,340", "incline_deg", "'400'"),
        ("0,nan", "perch_power_w", "'nan'"),
        ("0,lots", "perch_power_w", "'lots'"),
        (",340", "incline_deg", "empty"),
    ],
)
def test_a_bad_csv_cell_exits_2_naming_its_line_column_value_and_range(tmp_path, capsys, cell, column, shown):
    from perch_gym.cli import main

    data = tmp_path / "m.csv"
    data.write_text("incline_deg,perch_power_w\n45,394\n" + cell + "\n")
    assert main(["calibrate", "--data", str(data), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    low, high, _ = calibration.CSV_COLUMNS[column]
    assert f"m.csv, line 3, column {column}: {shown}" in err and f"[{low:g}, {high:g}]" in err
    assert "Traceback" not in err and not (tmp_path / "out").exists()


def test_unknown_columns_and_bad_options_are_refused_before_the_fit(tmp_path, capsys):
    from perch_gym.cli import main

    data = tmp_path / "m.csv"
    data.write_text("incline_deg,perch_power_w,tmin\n0,340,0.29\n")
    assert main(["calibrate", "--data", str(data), "--out", str(tmp_path)]) == 2
    assert "unknown ['tmin']" in capsys.readouterr().err
    assert main(["calibrate", "--curve-step", "-15", "--out", str(tmp_path)]) == 2
    assert "--curve-step must be" in capsys.readouterr().err
