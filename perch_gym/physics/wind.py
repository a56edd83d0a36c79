"""The wind: quadratic body drag, and the air velocity at the vehicle over time.

The drag acts on the air-relative velocity, ``F = -1/2 rho CdA |v - w| (v - w)``.
The wind w is the mean wind plus Dryden turbulence about it
(:mod:`perch_gym.physics.dryden`) plus deterministic gusts
(:mod:`perch_gym.physics.gusts`). :class:`WindSeries` makes w one value per
step of ``dt_s`` (the env's control period), a block at a time; the physics
holds each value over its step.
"""

from __future__ import annotations

import math

import numpy as np

from perch_gym.params import TurbulenceParams
from perch_gym.physics.dryden import DrydenTurbulence
from perch_gym.physics.gusts import Gust
from perch_gym.util.jit import jit

BLOCK_STEPS = 512  # wind values made at a time (5.12 s at the 10 ms control period)


@jit
def drag_force(velocity: np.ndarray, wind: np.ndarray, half_rho_cda: float, out: np.ndarray) -> None:
    """Write ``F = -1/2 rho CdA |v - w| (v - w)`` (N, world frame) into ``out[:3]``."""
    rx = velocity[0] - wind[0]
    ry = velocity[1] - wind[1]
    rz = velocity[2] - wind[2]
    scale = -half_rho_cda * math.sqrt(rx * rx + ry * ry + rz * rz)
    out[0] = scale * rx
    out[1] = scale * ry
    out[2] = scale * rz


def wind_vector(speed_m_s: float, heading_deg: float) -> np.ndarray:
    """Horizontal wind velocity (m/s, world) blowing toward ``heading_deg`` (0 = +x)."""
    heading = math.radians(heading_deg)
    return np.array([speed_m_s * math.cos(heading), speed_m_s * math.sin(heading), 0.0])


def wind_axes(mean_m_s: np.ndarray) -> np.ndarray:
    """World-from-wind rotation (3, 3): columns u along the mean wind, v horizontal across it, w.

    For a horizontal mean wind w is world +z. A vertical mean wind takes v
    along world y.
    """
    along = np.asarray(mean_m_s, dtype=float) / np.linalg.norm(mean_m_s)
    across = np.cross([0.0, 0.0, 1.0], along)
    if np.linalg.norm(across) < 1e-9:
        across = np.array([0.0, 1.0, 0.0])
    across /= np.linalg.norm(across)
    return np.column_stack((along, across, np.cross(along, across)))


class WindSeries:
    """The air velocity at the vehicle (world frame, m/s), one value per step, a block at a time.

    Args:
        mean_m_s: the mean wind (3,), world frame.
        dt_s: the step between values, s.
        turbulence: Dryden turbulence about the mean (None: none); needs a non-zero mean.
        gusts: deterministic gusts added on top.
        block_steps: values per :meth:`next_block`.

    Value k is the wind at time ``k dt_s`` since :meth:`reset`. The
    turbulence draws its noise from the generator given to :meth:`reset`, so
    the same generator state gives the same wind.

    """

    def __init__(
        self,
        mean_m_s: np.ndarray,
        dt_s: float,
        turbulence: TurbulenceParams | None = None,
        gusts: tuple[Gust, ...] = (),
        block_steps: int = BLOCK_STEPS,
    ) -> None:
        self.mean_m_s = np.asarray(mean_m_s, dtype=float).reshape(3).copy()
        self.dt_s, self.gusts, self.block_steps = float(dt_s), tuple(gusts), int(block_steps)
        self.turbulence: DrydenTurbulence | None = None
        if turbulence is not None:
            speed = float(np.linalg.norm(self.mean_m_s))
            self.turbulence = DrydenTurbulence(turbulence, speed, self.dt_s)
            self._axes = wind_axes(self.mean_m_s)
        self._rng: np.random.Generator | None = None
        self._state = np.zeros(0)
        self._next_step = 0

    def reset(self, rng: np.random.Generator) -> np.ndarray:
        """Start over at time 0 with noise from ``rng``; return the first block (block_steps, 3)."""
        self._rng, self._next_step = rng, 0
        if self.turbulence is not None:
            self._state = self.turbulence.initial_state(rng)
        return self.next_block()

    def next_block(self) -> np.ndarray:
        """The next ``block_steps`` values (block_steps, 3), m/s, world frame."""
        if self._rng is None:
            raise RuntimeError("WindSeries.reset(rng) must come before next_block()")
        steps = np.arange(self._next_step, self._next_step + self.block_steps)
        self._next_step += self.block_steps
        block = np.tile(self.mean_m_s, (self.block_steps, 1))
        if self.turbulence is not None:
            block += self.turbulence.sample(self.block_steps, self._rng, self._state) @ self._axes.T
        times = steps * self.dt_s
        for gust in self.gusts:
            block += gust.velocity(times)
        return block
