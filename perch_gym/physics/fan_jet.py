"""A fan's jet as a round free jet: the mean speed and the turbulence on its axis against distance.

The paper's gust test puts a fan 1 m from the vehicle. Its air leaves the
outlet (diameter D) at U0 and spreads as a round turbulent jet. Two regions:

- **The potential core**, x <= x_c = B D: the shear layer has not yet reached
  the axis, so the axis keeps the outlet's speed U0.
- **The developed jet**, x > x_c: the self-similar round jet,
  ``U_c = U0 B D / x``, half-width ``r_1/2 = S x``, and on the axis
  ``u'/U_c = 0.25``. B = 5.8 and S = 0.094 are Hussein, Capp & George's
  (J. Fluid Mech. 258, 1994) laser-Doppler values, as tabulated by Pope
  (*Turbulent Flows*, 2000, section 5.1); 0.25 is the axis intensity of the
  same measurements. The virtual origin is taken at the outlet.

Our own assumptions, where the literature gives no single figure for a fan:

- in the core, the axis intensity grows linearly from the outlet's
  (``outlet_intensity``: blade wakes and swirl make a fan's outlet turbulent)
  to the developed jet's 0.25 at x_c;
- the turbulence's length scale L_u is the jet's half-width,
  ``max(D / 2, S x)``: the eddies of a shear layer are of the layer's size;
- the cross-stream components have 0.8 of the axial sigma (the developed jet's
  transverse intensities are about 0.2 U_c against 0.25) and the same length
  scale.

:meth:`FanJet.turbulence` turns these into the Dryden parameters of
:class:`~perch_gym.params.TurbulenceParams` at a distance.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from perch_gym.params import TurbulenceParams
from perch_gym.util.validation import check_number

DECAY_CONSTANT = 5.8  # B, U_c / U0 = B D / x in the developed round jet (HCG 1994 via Pope 2000)
SPREADING_RATE = 0.094  # S, half-width r_1/2 = S x (same source)
DEVELOPED_INTENSITY = 0.25  # u' / U_c on the developed jet's axis (same source)
TRANSVERSE_SIGMA_RATIO = 0.8  # sigma_v / sigma_u and sigma_w / sigma_u, about 0.2 / 0.25 (same source)


@dataclass(frozen=True)
class FanJet:
    """A fan blowing along its axis; distances are from its outlet, in metres.

    Args:
        outlet_diameter_m: the outlet's diameter D, m, in [0.05, 3].
        outlet_speed_m_s: the air's speed leaving the outlet U0, m/s, in (0, 30].
        outlet_intensity: sigma_u / U0 at the outlet, in [0, 0.5].

    The defaults stand for the paper's fan, which the paper describes only as
    giving 5 m/s at 1 m: a floor fan 0.4 m across (our assumption), whose axis
    at 1 m (x / D = 2.5) is inside the potential core, so U0 = 5 m/s; and a
    10% outlet intensity (our assumption).

    """

    outlet_diameter_m: float = 0.4
    outlet_speed_m_s: float = 5.0
    outlet_intensity: float = 0.10

    def __post_init__(self) -> None:
        check_number("outlet_diameter_m", self.outlet_diameter_m, 0.05, 3.0)
        check_number("outlet_speed_m_s", self.outlet_speed_m_s, 1e-9, 30.0)
        check_number("outlet_intensity", self.outlet_intensity, 0.0, 0.5)

    @property
    def core_length_m(self) -> float:
        """x_c = B D, where the developed jet's speed law reaches the outlet speed."""
        return DECAY_CONSTANT * self.outlet_diameter_m

    def speed_m_s(self, distance_m: float) -> float:
        """The mean speed on the axis at ``distance_m`` from the outlet, m/s."""
        check_number("distance_m", distance_m, 0.0, 1000.0)
        return self.outlet_speed_m_s * min(1.0, self.core_length_m / max(distance_m, 1e-12))

    def intensity(self, distance_m: float) -> float:
        """sigma_u / mean speed on the axis at ``distance_m``."""
        check_number("distance_m", distance_m, 0.0, 1000.0)
        share = min(1.0, distance_m / self.core_length_m)
        return self.outlet_intensity + (DEVELOPED_INTENSITY - self.outlet_intensity) * share

    def length_scale_m(self, distance_m: float) -> float:
        """The turbulence's length scale L_u at ``distance_m``: the jet's half-width, m."""
        check_number("distance_m", distance_m, 0.0, 1000.0)
        return max(0.5 * self.outlet_diameter_m, SPREADING_RATE * distance_m)

    def turbulence(self, distance_m: float) -> TurbulenceParams:
        """Dryden parameters for the jet's turbulence at ``distance_m`` (about :meth:`speed_m_s`)."""
        return dataclasses.replace(
            TurbulenceParams(),
            intensity=self.intensity(distance_m),
            length_m=self.length_scale_m(distance_m),
            lateral_sigma_ratio=TRANSVERSE_SIGMA_RATIO,
            vertical_sigma_ratio=TRANSVERSE_SIGMA_RATIO,
            lateral_length_ratio=1.0,
            vertical_length_ratio=1.0,
        )
