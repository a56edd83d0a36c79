"""Electrical power: avionics, each driven motor's no-load loss, and shaft power over drivetrain efficiency.

Shaft power of one rotor is ``Q |w| = k_m |w|^3``, unchanged by the proximity
gain (torque at a given speed is taken as unchanged near a plane; see
docs/physics.md, "Power"), so at equal thrust the ceiling effect saves shaft power in
proportion to ``gain^-1.5``. Each motor the ESC drives also draws a no-load
loss ``P0`` (motor no-load current times voltage, ESC switching and quiescent
losses; a datasheet-order figure, fitted by ``perch-gym calibrate``) that does
not fall with thrust. The efficiency is calibrated so that free-air hover of
the nominal vehicle draws the paper's 517 W.

The formulas are written once each: ``_shaft_power`` (one rotor) and
``electrical_from_shaft`` (a set of rotors' total shaft power and no-load
losses to electrical power). ``shaft_power`` is the compiled ``_shaft_power``
that the physics kernel calls; compiled ``x ** 3`` may round 1 ulp away from
the interpreter's ``pow``, so each caller keeps the one it has always used.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

from perch_gym.params import GRAVITY, PowerParams, RotorParams
from perch_gym.util.jit import jit


def _shaft_power(omega: float, torque_coeff: float) -> float:
    """Mechanical power of one rotor, W: ``k_m |w|^3``."""
    return torque_coeff * abs(omega) ** 3


shaft_power = jit(_shaft_power)


def electrical_from_shaft(
    shaft_w: float, efficiency: float, avionics_w: float, no_load_w: float = 0.0
) -> float:
    """Electrical power (W) for ``shaft_w`` of shaft power: avionics + no-load losses + shaft / efficiency.

    ``no_load_w`` is the sum of the driven motors' no-load losses.
    """
    return avionics_w + no_load_w + shaft_w / efficiency


def electrical_power(
    omegas: Iterable[float],
    torque_coeff: float,
    efficiency: float,
    avionics_w: float,
    no_load_w: float = 0.0,
) -> float:
    """Electrical power (W) of a set of rotors: ``avionics + sum (P0 + k_m |w|^3 / efficiency)``.

    Sums the compiled :func:`shaft_power` of each rotor speed (rad/s) in order
    with ``sum``, as ``QuadSim.reset`` has always done; every spinning rotor
    counts as driven (``no_load_w`` = P0 each).
    """
    omegas = list(omegas)
    driven = sum(1 for w in omegas if w != 0.0)
    return electrical_from_shaft(
        sum(shaft_power(w, torque_coeff) for w in omegas), efficiency, avionics_w, driven * no_load_w
    )


def hover_speed(rotor: RotorParams, mass_kg: float) -> float:
    """Free-air speed (rad/s) at which four rotors carry ``mass_kg``."""
    return math.sqrt(mass_kg * GRAVITY / (4.0 * rotor.thrust_coeff))


def _hover_shaft_power(rotor: RotorParams, mass_kg: float) -> float:
    """Shaft power (W) of the four rotors in free-air hover of ``mass_kg``."""
    return 4.0 * _shaft_power(hover_speed(rotor, mass_kg), rotor.torque_coeff)


def calibrated_efficiency(rotor: RotorParams, power: PowerParams, mass_kg: float) -> float:
    """Drivetrain efficiency that makes free-air hover of ``mass_kg`` draw the target power.

    Raises:
        ValueError: if avionics and the four no-load losses leave nothing for the rotors.

    """
    electrical_budget = power.hover_power_target_w - power.avionics_power_w - 4.0 * power.no_load_power_w
    if electrical_budget <= 0.0:
        raise ValueError(
            "vehicle['hover_power_target_w'] must exceed vehicle['avionics_power_w'] "
            "+ 4 * vehicle['no_load_power_w']"
        )
    return _hover_shaft_power(rotor, mass_kg) / electrical_budget


def hover_power(rotor: RotorParams, power: PowerParams, mass_kg: float, efficiency: float) -> float:
    """Electrical power (W) of free-air hover for this vehicle."""
    return electrical_from_shaft(
        _hover_shaft_power(rotor, mass_kg), efficiency, power.avionics_power_w, 4.0 * power.no_load_power_w
    )
