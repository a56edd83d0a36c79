"""The env's wind: its kwargs checked, and the wind of an episode played one value per control step.

A steady wind (``turbulence="none"``) is set once and costs a step nothing.
Otherwise :class:`EpisodeWind` holds a block of :class:`~perch_gym.physics.wind.WindSeries`
values and a cursor: value k is the wind over the control step that starts
at ``k * control_dt`` (the physics holds it over that step's substeps). The
turbulence's generator is spawned from the env's at each reset, so the same
seed gives the same wind and the env's own draws (start, randomisation) are
those of the same env without turbulence.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from perch_gym.params import TurbulenceParams
from perch_gym.physics.wind import WindSeries, wind_vector
from perch_gym.util.validation import check_real

TURBULENCE_MODELS = ("none", "dryden")
INTENSITY_RANGE = (0.0, 1.0)  # sigma_u / wind_speed; jets and severe weather stay below ~0.3
LENGTH_RANGE_M = (0.1, 1000.0)  # L_u; 8785C's largest is 1750 ft = 533 m (medium/high altitude)


class EpisodeWind:
    """The mean wind, and (with turbulence) its series played step by step.

    Args:
        speed_m_s, dir_deg: the mean wind (``wind_speed``, ``wind_dir_deg``, already checked).
        turbulence: ``"none"`` or ``"dryden"``.
        intensity: sigma of the along-wind component / ``speed_m_s``.
        length_m: along-wind length scale L_u, m (the others follow :class:`TurbulenceParams`' ratios).
        control_dt: s between two wind values.

    Raises:
        ValueError: naming the parameter and its allowed range or values.

    """

    def __init__(
        self,
        speed_m_s: float,
        dir_deg: float,
        turbulence: str,
        intensity: float,
        length_m: float,
        control_dt: float,
    ) -> None:
        if turbulence not in TURBULENCE_MODELS:
            raise ValueError(f"turbulence must be one of {TURBULENCE_MODELS}, got {turbulence!r}")
        intensity = check_real("turbulence_intensity", intensity, *INTENSITY_RANGE)
        length_m = check_real("turbulence_length_m", length_m, *LENGTH_RANGE_M)
        if turbulence != "none" and speed_m_s <= 0.0:
            raise ValueError(
                f"turbulence={turbulence!r} needs wind_speed > 0 (the mean wind carries the turbulence past "
                f"the vehicle; sigma_u = turbulence_intensity x wind_speed), got wind_speed={speed_m_s!r}"
            )
        self.mean_m_s = wind_vector(speed_m_s, dir_deg)
        self.series: WindSeries | None = None
        if turbulence == "dryden":
            params = dataclasses.replace(TurbulenceParams(), intensity=intensity, length_m=length_m)
            self.series = WindSeries(self.mean_m_s, control_dt, turbulence=params)
        self.block = np.tile(self.mean_m_s, (1, 1))
        self.cursor = 0

    @property
    def steady(self) -> bool:
        """True if the wind never changes (nothing to do per step)."""
        return self.series is None

    def reset(self, rng: np.random.Generator) -> np.ndarray:
        """The wind at time 0 of a new episode; a generator spawned from ``rng`` drives the turbulence."""
        if self.series is not None:
            self.block, self.cursor = self.series.reset(spawn_generator(rng)), 0
        return self.block[self.cursor].copy()

    def advance(self) -> np.ndarray:
        """The wind over the next control step (call once per step)."""
        if self.series is not None:
            self.cursor += 1
            if self.cursor == self.block.shape[0]:
                self.next_block()
        return self.block[self.cursor].copy()

    def next_block(self) -> np.ndarray:
        """Move on to the series' next block (the batched env, which keeps its own cursors, calls this)."""
        self.block, self.cursor = self.series.next_block(), 0
        return self.block


def spawn_generator(rng: np.random.Generator) -> np.random.Generator:
    """A child of ``rng`` (its seed sequence's next spawn); ``rng``'s own stream is not advanced."""
    return rng.spawn(1)[0]
