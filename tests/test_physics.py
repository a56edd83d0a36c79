"""Rotor/ESC, proximity, power and drag models against their formulas (no MuJoCo)."""

import math

import numpy as np
import pytest

from perch_gym.params import GRAVITY, DragParams, PowerParams, ProximityParams, RotorParams, nominal_mass_kg
from perch_gym.physics import power, proximity, rotor, wind

R = RotorParams()
P = ProximityParams()
PAPER_MASS_KG = 1.131  # paper (Zou et al.): the vehicle's mass, for the checks against its figures


@pytest.mark.parametrize(
    "h_over_r, expected",
    # docs/physics.md's table of g_c = 1/2 + 1/2 sqrt(1 + a0 (R/h)^2 / 8), a0 = 1; quoted to 2-3 digits.
    [(0.25, 1.37), (0.5, 1.11), (1.0, 1.03), (2.0, 1.008)],
)
def test_ceiling_gain_matches_physics_table(h_over_r, expected):
    radius = R.prop_radius_m
    gain = proximity.ceiling_gain(
        h_over_r * radius, radius, 1.0, P.ceiling_min_h_ratio, P.max_h_ratio, P.taper_start_h_ratio
    )
    exact = 0.5 + 0.5 * math.sqrt(1.0 + (1.0 / h_over_r) ** 2 / 8.0)
    assert gain == pytest.approx(exact, rel=1e-12)
    assert gain == pytest.approx(expected, abs=0.006)


@pytest.mark.parametrize("h_over_r", [0.6, 1.0, 2.0, 2.99])
def test_ground_gain_matches_cheeseman_bennett(h_over_r):
    radius = R.prop_radius_m
    gain = proximity.ground_gain(h_over_r * radius, radius, P.ground_min_h_ratio, P.max_h_ratio, 3.0)
    assert gain == pytest.approx(1.0 / (1.0 - (1.0 / (4.0 * h_over_r)) ** 2), rel=1e-12)


@pytest.mark.parametrize("which", ["ceiling", "ground"])
def test_proximity_gain_reaches_one_smoothly_at_cutoff(which):
    """Value and slope continuous at the taper's start (3R) and at the cut-off (5R), where the gain is 1.

    The raw formulas are 1.00125 (ceiling, a0 = 1) and 1.0025 (ground) at 5R:
    without the taper the gain would jump there.
    """
    radius = R.prop_radius_m

    def gain(ratio):
        if which == "ceiling":
            return proximity.ceiling_gain(ratio * radius, radius, 1.0, 0.1, 5.0, 3.0)
        return proximity.ground_gain(ratio * radius, radius, 0.5, 5.0, 3.0)

    eps = 1e-6
    for knot in (3.0, 5.0):
        left, right = gain(knot - eps), gain(knot + eps)
        assert abs(right - left) < 1e-8  # value: no jump
        slope_left = (gain(knot - eps) - gain(knot - 2 * eps)) / eps
        slope_right = (gain(knot + 2 * eps) - gain(knot + eps)) / eps
        assert abs(slope_right - slope_left) < 1e-4  # slope: no kink (formula slope ~ -5e-4 at 5R)
    assert gain(5.0) == 1.0 and gain(4.999) > 1.0
    # Monotone: the gain falls toward 1 across the taper.
    ratios = np.linspace(2.5, 5.5, 301)
    assert np.all(np.diff([gain(r) for r in ratios]) <= 0.0)


def test_proximity_clamps_and_cutoffs():
    radius = R.prop_radius_m
    # Ceiling: h/R clamped at 0.1; gain 1 beyond 5R and with no surface (h < 0).
    at_clamp = proximity.ceiling_gain(0.1 * radius, radius, 1.0, 0.1, 5.0, 3.0)
    assert proximity.ceiling_gain(0.01 * radius, radius, 1.0, 0.1, 5.0, 3.0) == at_clamp
    assert proximity.ceiling_gain(5.01 * radius, radius, 1.0, 0.1, 5.0, 3.0) == 1.0
    assert proximity.ceiling_gain(-1.0, radius, 1.0, 0.1, 5.0, 3.0) == 1.0
    # Ground: clamp at 0.5R caps the gain at 4/3.
    assert proximity.ground_gain(0.01, radius, 0.5, 5.0, 3.0) == pytest.approx(4.0 / 3.0, rel=1e-12)


def test_rotor_gain_picks_inflow_side_by_spin_direction():
    radius = R.prop_radius_m
    args = (radius, 1.0, 0.1, 0.5, 5.0, 3.0)
    near, far = 0.5 * radius, -1.0
    ceiling = proximity.ceiling_gain(near, radius, 1.0, 0.1, 5.0, 3.0)
    ground = proximity.ground_gain(near, radius, 0.5, 5.0, 3.0)
    # Forward spin draws air from +z: a surface above is a ceiling, below a ground.
    assert proximity.rotor_gain(2000.0, near, far, *args, True, True) == pytest.approx(ceiling)
    assert proximity.rotor_gain(2000.0, far, near, *args, True, True) == pytest.approx(ground)
    # Reversed spin swaps the sides.
    assert proximity.rotor_gain(-2000.0, far, near, *args, True, True) == pytest.approx(ceiling)
    assert proximity.rotor_gain(-2000.0, near, far, *args, True, True) == pytest.approx(ground)
    # Switches off -> no gain.
    assert proximity.rotor_gain(2000.0, near, far, *args, False, True) == 1.0
    assert proximity.rotor_gain(2000.0, far, near, *args, True, False) == 1.0


def test_rotor_constants_give_paper_thrust_to_weight():
    # The point of the test, the paper's figures: thrust-to-weight 2.5 for 1.131 kg -> 6.93 N per rotor.
    assert R.max_thrust_n == pytest.approx(6.93, rel=0.01)
    assert 4 * R.max_thrust_n / (PAPER_MASS_KG * GRAVITY) == pytest.approx(2.5, rel=0.01)


@pytest.mark.parametrize("curve", [0.0, 0.4, 1.0])
@pytest.mark.parametrize("command", [-1.0, -0.5, -0.07, 0.07, 0.4, 1.0])
def test_command_follows_px4_thrust_curve(command, curve):
    """PX4 THR_MDL_FAC: free-air thrust = ((1 - k) |u| + k u^2) * max thrust, signed like u."""
    speed = rotor.target_speed(command, R.max_speed_rad_s, R.deadband, curve)
    expected = ((1.0 - curve) * abs(command) + curve * command**2) * R.max_thrust_n
    assert rotor.thrust(speed, R.thrust_coeff, 1.0, 1.0) == pytest.approx(
        math.copysign(expected, command), rel=1e-12
    )


@pytest.mark.parametrize("curve", [0.0, 0.25, 0.4, 0.7, 1.0])
def test_esc_curve_inverse_round_trips(curve):
    fractions = np.linspace(0.0, 1.0, 41)
    commands = [rotor.command_for_fraction(f, curve) for f in fractions]
    assert all(0.0 <= u <= 1.0 + 1e-15 for u in commands)
    np.testing.assert_allclose([rotor.thrust_fraction(u, curve) for u in commands], fractions, atol=1e-14)


def test_default_esc_curve_puts_hover_at_the_paper_throttle():
    """T/W = 2.5 means hover at thrust fraction 0.4; the paper hovers at throttle 0.5 (Fig. 8)."""
    hover_fraction = PAPER_MASS_KG * GRAVITY / (4 * R.max_thrust_n)
    assert rotor.command_for_fraction(hover_fraction, R.thrust_curve) == pytest.approx(0.5, abs=0.005)


def test_deadband_and_clipping():
    k = R.thrust_curve
    db = R.deadband
    assert rotor.target_speed(db - 0.01, R.max_speed_rad_s, db, k) == 0.0
    assert rotor.target_speed(-(db - 0.001), R.max_speed_rad_s, db, k) == 0.0
    assert rotor.target_speed(3.0, R.max_speed_rad_s, db, k) == R.max_speed_rad_s
    assert rotor.target_speed(-3.0, R.max_speed_rad_s, db, k) == -R.max_speed_rad_s


def test_first_order_lag_is_exact_exponential():
    dt, tau = 0.002, R.motor_time_constant_s
    omega, left = 0.0, 0.0
    for _ in range(15):  # 0.03 s = one time constant
        omega, left = rotor.step_speed(omega, left, 2000.0, dt, math.exp(-dt / tau), 0.05, 100.0)
    assert omega == pytest.approx(2000.0 * (1.0 - math.exp(-1.0)), rel=1e-9)
    assert left == 0.0


def test_reversal_dead_time_then_lag():
    """+1 -> -1: no reversed thrust during the dead time, >= 90% within dead time + 3 tau."""
    dt, tau, dead = 0.0005, R.motor_time_constant_s, R.reversal_dead_time_s
    decay = math.exp(-dt / tau)
    omega, left = R.max_speed_rad_s, 0.0
    target = rotor.target_speed(-1.0, R.max_speed_rad_s, R.deadband, R.thrust_curve)
    full_reverse = rotor.thrust(target, R.thrust_coeff, 1.0, 1.0)
    t, thrusts = 0.0, []
    while t < dead + 3 * tau - 1e-12:
        omega, left = rotor.step_speed(omega, left, target, dt, decay, dead, 0.05 * R.max_speed_rad_s)
        t += dt
        thrusts.append((t, rotor.thrust(omega, R.thrust_coeff, 1.0, 1.0)))
    during = [f for s, f in thrusts if s <= dead + 1e-12]
    assert min(during) >= 0.0  # braking: never reversed thrust
    assert thrusts[-1][1] <= 0.9 * full_reverse  # negative: >= 90% of reversed thrust


def test_no_dead_time_when_rotor_stopped():
    dt = 0.002
    stopped = R.stopped_speed_ratio * R.max_speed_rad_s  # 10 rad/s is below it: counts as stopped
    lag = math.exp(-dt / R.motor_time_constant_s)
    omega, left = rotor.step_speed(10.0, 0.0, -2000.0, dt, lag, R.reversal_dead_time_s, stopped)
    assert omega < 0.0 and left == 0.0


def test_hover_power_follows_momentum_theory_scaling():
    """Shaft power at hover ~ (m g)^1.5 / sqrt(k_f^3 / k_m^2): check the exponents, not the anchor."""
    pw, mass = PowerParams(), nominal_mass_kg()
    eta = power.calibrated_efficiency(R, pw, mass)
    assert 0.4 < eta < 0.9  # a plausible motor x ESC x propeller-drive efficiency for 517 W
    fixed = pw.avionics_power_w + 4 * pw.no_load_power_w  # avionics + four motors' no-load losses
    rotors = lambda m: power.hover_power(R, pw, m, eta) - fixed  # noqa: E731
    assert rotors(1.5) / rotors(1.0) == pytest.approx(1.5**1.5, rel=1e-12)
    stiffer = RotorParams(thrust_coeff=2.0 * R.thrust_coeff)  # k_m = k_f * torque_to_thrust doubles too
    ratio = (power.hover_power(stiffer, pw, mass, eta) - fixed) / rotors(mass)
    assert ratio == pytest.approx(2.0 / 2.0**1.5, rel=1e-12)  # k_m w^3 with w ~ k_f^-1/2
    w = power.hover_speed(R, mass)
    assert 4 * R.thrust_coeff * w**2 == pytest.approx(mass * GRAVITY, rel=1e-12)
    assert power.shaft_power(-w, R.torque_coeff) == power.shaft_power(w, R.torque_coeff)


def test_electrical_power_is_avionics_plus_shaft_over_efficiency():
    omegas = [1500.0, -1400.0, 1600.0, 0.0]
    expected = 20.0 + sum(R.torque_coeff * abs(w) ** 3 for w in omegas) / 0.7
    assert power.electrical_power(omegas, R.torque_coeff, 0.7, 20.0) == pytest.approx(expected, rel=1e-14)
    assert power.electrical_power([], R.torque_coeff, 0.7, 20.0) == 20.0
    # Each spinning (driven) rotor adds its no-load loss; a stopped one does not.
    with_loss = power.electrical_power(omegas, R.torque_coeff, 0.7, 20.0, no_load_w=23.0)
    assert with_loss == pytest.approx(expected + 3 * 23.0, rel=1e-14)


@pytest.mark.parametrize("mass", [0.5, 1.131, 1.7, 2.345, 4.9])
def test_hover_power_and_efficiency_keep_their_bits(mass):
    """The helpers give exactly what the formulas written out gave (not 1 ulp off)."""
    pw = PowerParams()
    speed = math.sqrt(mass * GRAVITY / (4.0 * R.thrust_coeff))
    assert power.hover_speed(R, mass) == speed
    budget = pw.hover_power_target_w - pw.avionics_power_w - 4.0 * pw.no_load_power_w
    eta = 4.0 * R.torque_coeff * speed**3 / budget
    assert power.calibrated_efficiency(R, pw, mass) == eta
    assert (
        power.hover_power(R, pw, mass, 0.61)
        == pw.avionics_power_w + 4.0 * pw.no_load_power_w + 4.0 * R.torque_coeff * speed**3 / 0.61
    )


def test_ceiling_effect_saves_power_as_gain_to_minus_1_5():
    # Same thrust with gain g needs speed / sqrt(g) -> shaft power / g^1.5.
    w = power.hover_speed(R, nominal_mass_kg())
    gain = 1.3
    ratio = power.shaft_power(w / math.sqrt(gain), R.torque_coeff) / power.shaft_power(w, R.torque_coeff)
    assert ratio == pytest.approx(gain**-1.5, rel=1e-12)


def test_drag_formula_with_wind():
    out = np.zeros(3)
    v, w = np.array([1.0, -2.0, 0.5]), np.array([3.0, 0.0, 0.0])
    d = DragParams()
    wind.drag_force(v, w, 0.5 * d.air_density * d.drag_area_m2, out)
    rel = v - w
    expected = -0.5 * d.air_density * d.drag_area_m2 * np.linalg.norm(rel) * rel
    np.testing.assert_allclose(out, expected, rtol=1e-12)
    np.testing.assert_allclose(wind.wind_vector(5.0, 90.0), [0.0, 5.0, 0.0], atol=1e-12)
