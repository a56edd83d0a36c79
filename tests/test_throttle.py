"""The throttle state machine of the paper's Sec. II-B-3: each transition."""

import numpy as np
import pytest

from perch_gym.baselines.scripted.throttle_ramp import ThrottleConfig, ThrottleController

DT = 0.01
HOVER = 0.5
STILL = np.zeros(3)


def run(controller, steps, position=STILL, velocity=STILL, pads=4):
    out = []
    for _ in range(steps):
        out.append(controller.step(position, velocity, pads))
    return out


def test_push_until_still_then_search_from_hover():
    c = ThrottleController(HOVER, DT)
    assert c.phase == "push" and c.throttle == pytest.approx(0.95)
    moving = run(c, 30, velocity=np.array([0.0, 0.3, 0.0]))  # still sliding: keeps pushing
    assert c.phase == "push" and all(m == pytest.approx(0.95) for m in moving)
    run(c, round(c.config.still_seconds / DT))
    assert c.phase == "search" and c.throttle == pytest.approx(HOVER)


def test_push_ends_after_its_time_limit_anyway():
    c = ThrottleController(HOVER, DT)
    run(c, round(c.config.max_push_seconds / DT) + 1, velocity=np.array([0.0, 0.3, 0.0]))
    assert c.phase == "search"


def _to_search(c):
    run(c, round(c.config.still_seconds / DT))
    assert c.phase == "search"


def test_search_ramps_down_and_marks_t_min_at_the_slip():
    c = ThrottleController(HOVER, DT)
    _to_search(c)
    values = run(c, 100)
    np.testing.assert_allclose(np.diff(values), -c.config.search_rate * DT, atol=1e-12)
    slipping_at = c.throttle
    c.step(np.array([0.0, 0.0, -0.02]), STILL, 4)  # 2 cm off where it came to rest
    assert c.phase == "recover"
    assert c.t_min == pytest.approx(slipping_at)
    assert c.throttle == pytest.approx(0.95)


def test_losing_a_pad_is_a_slip():
    c = ThrottleController(HOVER, DT)
    _to_search(c)
    run(c, 10)
    c.step(np.zeros(3), STILL, 3)
    assert c.phase == "recover" and c.t_min is not None


def test_recover_then_settle_at_t_min_plus_margin_and_hold():
    c = ThrottleController(HOVER, DT)
    _to_search(c)
    run(c, 150)
    c.step(np.array([0.0, 0.0, -0.02]), STILL, 4)
    t_min = c.t_min
    run(c, round(c.config.still_seconds / DT), position=np.array([0.0, 0.0, -0.02]))
    assert c.phase == "settle"
    values = run(c, 300, position=np.array([0.0, 0.0, -0.02]))
    assert c.phase == "hold"
    assert c.t_perch == pytest.approx(t_min + 0.05)
    assert values[-1] == pytest.approx(t_min + 0.05)
    assert min(values) == pytest.approx(t_min + 0.05)  # never below T_perch on the way down


def test_no_slip_down_to_the_deadband_turns_the_rotors_off():
    c = ThrottleController(HOVER, DT)
    _to_search(c)
    run(c, round(HOVER / (c.config.search_rate * DT)) + 5)
    assert c.phase == "rotors_off"
    assert c.throttle == 0.0 and c.t_min is None


def test_a_slip_while_holding_pushes_again_and_holds_higher():
    c = ThrottleController(HOVER, DT)
    _to_search(c)
    run(c, round(HOVER / (c.config.search_rate * DT)) + 5)
    c.step(np.array([0.0, 0.02, 0.0]), STILL, 4)  # slid 2 cm with the rotors off
    assert c.phase == "recover"
    assert c.t_min == pytest.approx(c.config.rotors_off_throttle + c.config.margin)


def test_bad_settings_name_the_parameter():
    with pytest.raises(ValueError, match="hover_throttle"):
        ThrottleController(1.5, DT)
    with pytest.raises(ValueError, match="margin"):
        ThrottleConfig(margin=-0.1)


def test_a_bounce_during_the_push_comes_back_gently():
    c = ThrottleController(HOVER, DT)
    away = c.step(STILL, np.array([0.0, 0.0, -0.2]), 0)  # no pad on, moving off the plane
    at_speed = c.step(STILL, np.array([0.0, 0.0, 0.3]), 0)  # coming back at the re-approach speed
    fast = c.step(STILL, np.array([0.0, 0.0, 0.8]), 0)
    gain = c.config.reapproach_gain
    assert away == pytest.approx(HOVER + gain * 0.5) and at_speed == pytest.approx(HOVER)
    assert fast == pytest.approx(HOVER - gain * 0.5)
    assert c.phase == "push" and c.step(STILL, STILL, 2) == pytest.approx(0.95)  # touching again: full push


def test_the_pipelines_ceiling_hold_has_a_margin_and_half_of_it_falls():
    """The throttle search settles above the slip point: its collective holds, half of it cannot.

    At 0 deg the thrust alone holds the pads on the ceiling; half the hold's collective is far
    below the slip point (the perch was lost at 0.8 of it on 2026-12-24), so the vehicle falls.
    """
    from perch_gym.baselines.scripted.hold_floor import fly

    own = fly(0.0, None, hold_from=12.0, test_seconds=4.0, seed=0)
    half = fly(0.0, 0.5, hold_from=12.0, test_seconds=4.0, seed=0)
    assert own.held and 250.0 < own.power_w < 420.0  # the paper's 340 W ceiling hold, within 25%
    assert not half.held


def test_the_hold_floor_study_refuses_a_bad_fraction_before_flying(capsys):
    from perch_gym.baselines.scripted.hold_floor import main

    with pytest.raises(SystemExit):
        main(["--fractions", "2"])
    assert "--fractions must be a number in [0, 1.5]" in capsys.readouterr().err
