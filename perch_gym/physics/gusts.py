"""Deterministic gust shapes: wind velocity (m/s, world frame) as a function of time.

Both shapes use the cosine rise of MIL-F-8785C's discrete gust (section 3.7),
``v = v_m / 2 (1 - cos(pi x / d_m))`` over the gust length d_m, written in
time (the gust passes a hovering vehicle; x / d_m = t / rise time):

- :class:`OneCosineGust`: a full 1-cosine pulse, up and back down
  (the shape of CS-25.341's discrete gust);
- :class:`RampedGust`: on with a cosine ramp, held, off with the same ramp,
  as a fan that is switched on and off.

Each is zero outside its window, continuous, with a continuous rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from perch_gym.util.validation import check_number, check_vector3

MAX_GUST_M_S = 50.0  # m/s per world axis


@dataclass(frozen=True)
class OneCosineGust:
    """``peak / 2 (1 - cos(2 pi (t - start) / duration))`` for start <= t <= start + duration, else 0."""

    start_s: float
    duration_s: float
    peak_m_s: np.ndarray = field(repr=False)

    def __post_init__(self) -> None:
        check_number("start_s", self.start_s, 0.0, math.inf)
        check_number("duration_s", self.duration_s, 1e-3, math.inf)
        object.__setattr__(self, "peak_m_s", check_vector3("peak_m_s", self.peak_m_s, MAX_GUST_M_S))

    def velocity(self, time_s: np.ndarray) -> np.ndarray:
        """Wind velocity (n, 3) m/s at the times ``time_s`` (n,)."""
        phase = (np.asarray(time_s, dtype=float) - self.start_s) / self.duration_s
        inside = (phase >= 0.0) & (phase <= 1.0)
        shape = np.where(inside, 0.5 * (1.0 - np.cos(2.0 * math.pi * phase)), 0.0)
        return shape[:, None] * self.peak_m_s


@dataclass(frozen=True)
class RampedGust:
    """On at ``on_s`` with a cosine ramp of ``ramp_s`` up to ``velocity_m_s``, off from ``off_s`` alike.

    ``off_s`` = inf leaves it on (MIL-F-8785C's discrete gust exactly); a
    ``ramp_s`` of 0 switches it as a step. The off ramp starts at ``off_s``,
    which must not come before the on ramp has ended.
    """

    on_s: float
    off_s: float
    ramp_s: float
    velocity_m_s: np.ndarray = field(repr=False)

    def __post_init__(self) -> None:
        check_number("on_s", self.on_s, 0.0, math.inf)
        check_number("ramp_s", self.ramp_s, 0.0, math.inf)
        off = float(self.off_s)
        if not (off == math.inf or off >= self.on_s + self.ramp_s):
            raise ValueError(
                f"off_s must be >= on_s + ramp_s ({self.on_s + self.ramp_s}) or inf, got {off!r}"
            )
        object.__setattr__(
            self, "velocity_m_s", check_vector3("velocity_m_s", self.velocity_m_s, MAX_GUST_M_S)
        )

    def velocity(self, time_s: np.ndarray) -> np.ndarray:
        """Wind velocity (n, 3) m/s at the times ``time_s`` (n,)."""
        t = np.asarray(time_s, dtype=float)
        shape = _cosine_rise(t - self.on_s, self.ramp_s)
        if self.off_s != math.inf:
            shape = shape - _cosine_rise(t - self.off_s, self.ramp_s)
        return shape[:, None] * self.velocity_m_s


def _cosine_rise(elapsed_s: np.ndarray, ramp_s: float) -> np.ndarray:
    """0 before, ``(1 - cos(pi elapsed / ramp)) / 2`` during, 1 after the ramp (a step if ramp_s = 0)."""
    if ramp_s == 0.0:
        return (elapsed_s >= 0.0).astype(float)
    phase = np.clip(elapsed_s / ramp_s, 0.0, 1.0)
    return 0.5 * (1.0 - np.cos(math.pi * phase))


Gust = OneCosineGust | RampedGust
