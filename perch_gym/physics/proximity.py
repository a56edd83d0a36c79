"""Ceiling and ground effect on one rotor, as a gain on thrust at fixed speed.

``h`` is the distance from the rotor disk to the nearest surface along the
rotor axis (found by ray casts in the simulation, so any plane angle works).
The ceiling effect acts on the inflow side (body +z for positive thrust), the
ground effect on the outflow side. Formulas and clamps: ``perch_gym.params``.
"""

from __future__ import annotations

import math

from perch_gym.util.jit import jit


@jit
def taper(ratio: float, start_ratio: float, max_ratio: float) -> float:
    """Smoothstep weight: 1 for h/R <= ``start_ratio``, 0 from ``max_ratio`` on, C1 between.

    ``1 - (3x^2 - 2x^3)`` with ``x = (ratio - start) / (max - start)``: value
    and slope continuous at both ends, so a gain ``1 + (g - 1) * taper`` meets
    1 with zero slope at the cut-off instead of jumping there.
    """
    if ratio <= start_ratio:
        return 1.0
    if ratio >= max_ratio:
        return 0.0
    x = (ratio - start_ratio) / (max_ratio - start_ratio)
    return 1.0 - x * x * (3.0 - 2.0 * x)


@jit
def ceiling_gain(
    h: float, radius: float, a0: float, min_ratio: float, max_ratio: float, taper_ratio: float
) -> float:
    """Hsiao & Chirarattananon (2019): ``1/2 + 1/2 sqrt(1 + a0 (R/h)^2 / 8)``, tapered to 1.

    ``h < 0`` means no surface on that side (gain 1); h/R is clamped below at
    ``min_ratio``; between ``taper_ratio`` and ``max_ratio`` the excess over 1
    is blended out by :func:`taper` (the formula itself is 1.001 at 5 R).
    """
    if h < 0.0:
        return 1.0
    ratio = h / radius
    if ratio >= max_ratio:
        return 1.0
    clamped = max(ratio, min_ratio)
    gain = 0.5 + 0.5 * math.sqrt(1.0 + a0 / (8.0 * clamped * clamped))
    return 1.0 + (gain - 1.0) * taper(ratio, taper_ratio, max_ratio)


@jit
def ground_gain(h: float, radius: float, min_ratio: float, max_ratio: float, taper_ratio: float) -> float:
    """Cheeseman & Bennett (1955): ``1 / (1 - (R / 4h)^2)``, h/R clamped at ``min_ratio``, tapered to 1."""
    if h < 0.0:
        return 1.0
    ratio = h / radius
    if ratio >= max_ratio:
        return 1.0
    inverse = 1.0 / (4.0 * max(ratio, min_ratio))
    gain = 1.0 / (1.0 - inverse * inverse)
    return 1.0 + (gain - 1.0) * taper(ratio, taper_ratio, max_ratio)


@jit
def rotor_gain(
    omega: float,
    h_up: float,
    h_down: float,
    radius: float,
    a0: float,
    ceiling_min_ratio: float,
    ground_min_ratio: float,
    max_ratio: float,
    taper_ratio: float,
    ceiling_on: bool,
    ground_on: bool,
) -> float:
    """Thrust gain of one rotor given the surfaces above (+z) and below (-z).

    The inflow side is +z for positive spin and -z for reversed spin; a
    stopped rotor (``omega == 0``, of either sign) has no flow and gain 1.
    """
    if omega == 0.0:
        return 1.0
    inflow, outflow = (h_up, h_down) if omega >= 0.0 else (h_down, h_up)
    gain = 1.0
    if ceiling_on:
        gain *= ceiling_gain(inflow, radius, a0, ceiling_min_ratio, max_ratio, taper_ratio)
    if ground_on:
        gain *= ground_gain(outflow, radius, ground_min_ratio, max_ratio, taper_ratio)
    return gain
