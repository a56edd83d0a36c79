"""Electrical power: avionics plus shaft power over drivetrain efficiency.

Shaft power of one rotor is ``Q |w| = k_m |w|^3``, unchanged by the proximity
gain, so at equal thrust the ceiling effect saves power in proportion to
``gain^-1.5``. The efficiency is calibrated so that free-air hover of the
nominal vehicle draws the paper's 517 W.
"""

from __future__ import annotations

import math

from perch_gym._jit import jit
from perch_gym.params import GRAVITY, PowerParams, RotorParams


@jit
def shaft_power(omega: float, torque_coeff: float) -> float:
    """Mechanical power of one rotor, W."""
    return torque_coeff * abs(omega) ** 3


def hover_speed(rotor: RotorParams, mass_kg: float) -> float:
    """Free-air speed (rad/s) at which four rotors carry ``mass_kg``."""
    return math.sqrt(mass_kg * GRAVITY / (4.0 * rotor.thrust_coeff))


def calibrated_efficiency(rotor: RotorParams, power: PowerParams, mass_kg: float) -> float:
    """Drivetrain efficiency that makes free-air hover of ``mass_kg`` draw the target power."""
    shaft = 4.0 * rotor.torque_coeff * hover_speed(rotor, mass_kg) ** 3
    electrical_budget = power.hover_power_target_w - power.avionics_power_w
    if electrical_budget <= 0.0:
        raise ValueError("vehicle['hover_power_target_w'] must exceed vehicle['avionics_power_w']")
    return shaft / electrical_budget


def hover_power(rotor: RotorParams, power: PowerParams, mass_kg: float, efficiency: float) -> float:
    """Electrical power (W) of free-air hover for this vehicle."""
    shaft = 4.0 * rotor.torque_coeff * hover_speed(rotor, mass_kg) ** 3
    return power.avionics_power_w + shaft / efficiency
