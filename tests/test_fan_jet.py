"""The fan jet: a round free jet's centreline speed, intensity and length scale against distance."""

import pytest

from perch_gym.physics.fan_jet import FanJet

# A round jet's developed-region constants (Hussein, Capp & George 1994, via Pope 2000, section 5.1).
B, S, AXIS_INTENSITY = 5.8, 0.094, 0.25


def test_the_potential_core_keeps_the_outlet_speed_then_the_speed_falls_as_one_over_x():
    fan = FanJet(outlet_diameter_m=0.5, outlet_speed_m_s=8.0, outlet_intensity=0.1)
    core = B * 0.5  # 2.9 m
    assert fan.core_length_m == pytest.approx(core)
    assert fan.speed_m_s(0.0) == fan.speed_m_s(core) == pytest.approx(8.0)
    assert fan.speed_m_s(2 * core) == pytest.approx(4.0)
    assert fan.speed_m_s(10.0) == pytest.approx(8.0 * B * 0.5 / 10.0)


def test_the_intensity_grows_from_the_outlets_to_the_developed_jets():
    fan = FanJet(outlet_diameter_m=0.5, outlet_speed_m_s=8.0, outlet_intensity=0.1)
    assert fan.intensity(0.0) == pytest.approx(0.1)
    assert fan.intensity(B * 0.25) == pytest.approx(0.5 * (0.1 + AXIS_INTENSITY))  # halfway along the core
    assert fan.intensity(20.0) == pytest.approx(AXIS_INTENSITY)


def test_the_length_scale_is_the_jets_half_width():
    fan = FanJet(outlet_diameter_m=0.4)
    assert fan.length_scale_m(1.0) == pytest.approx(0.2)  # the outlet's radius near the fan
    assert fan.length_scale_m(10.0) == pytest.approx(S * 10.0)


def test_the_papers_fan_gives_5_m_s_at_1_m_with_fan_sized_turbulence():
    fan = FanJet()
    assert fan.speed_m_s(1.0) == pytest.approx(5.0)
    turbulence = fan.turbulence(1.0)
    assert turbulence.intensity == pytest.approx(0.1 + 0.15 / (B * 0.4))
    assert turbulence.length_m == pytest.approx(0.2)
    assert turbulence.lateral_sigma_ratio == turbulence.vertical_sigma_ratio == pytest.approx(0.8)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [({"outlet_diameter_m": 0.0}, "outlet_diameter_m"), ({"outlet_speed_m_s": -1.0}, "outlet_speed_m_s"),
     ({"outlet_intensity": float("nan")}, "outlet_intensity")],
)  # fmt: skip
def test_bad_fans_are_refused_by_name(kwargs, name):
    with pytest.raises(ValueError, match=name):
        FanJet(**kwargs)


def test_a_negative_distance_is_refused():
    with pytest.raises(ValueError, match="distance_m"):
        FanJet().speed_m_s(-0.5)
