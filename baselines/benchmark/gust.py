"""The paper's gust test: position RMSE under a 5 m/s wind for 25 s, perched and hovering.

The paper (Sec. V) puts a fan 1 m from the vehicle and turns it on for 25 s,
once while the vehicle hovers and once while it is perched: hovering RMSE
0.06 m, perched 0.003 m. Here the wind is along the plane's x axis — the one
horizontal direction that lies in the plane at every incline — so that it
shears the perched vehicle along the surface, as a fan beside the board
would, and pushes the hovering one sideways. The RMSE is that of the
plane-frame position about its mean over the window
(:func:`perch_gym.baselines.benchmark.metrics.position_rmse_m`).

The gust is the paper's fan (:data:`PAPER_FAN`, a round free jet,
:mod:`perch_gym.physics.fan_jet`) at :data:`FAN_DISTANCE_M`: its mean speed
there plus Dryden turbulence with the jet's intensity and length scale there
(:data:`FAN_TURBULENCE`), one value per control step
(:class:`~perch_gym.physics.wind.WindSeries`), drawn from a generator spawned
from the env's: the same seed gives the same gust. ``turbulence=None`` gives
the steady gust instead, any other :class:`~perch_gym.params.TurbulenceParams`
that turbulence. The hovering reference holds its point with PX4's position
loops and default gains (:class:`~perch_gym.control.px4_hover.PX4HoverController`),
as the paper's PX4-based vehicle does.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from perch_gym.baselines.benchmark.metrics import position_rmse_m
from perch_gym.control.px4_hover import PX4HoverController
from perch_gym.envs.episode_wind import spawn_generator
from perch_gym.params import TurbulenceParams
from perch_gym.physics.fan_jet import FanJet
from perch_gym.physics.wind import WindSeries

PAPER_FAN = FanJet()  # the paper's fan: 5 m/s at 1 m (the sizes are our assumptions; see FanJet)
FAN_DISTANCE_M = 1.0  # the paper's fan-to-vehicle distance
GUST_SPEED_M_S = PAPER_FAN.speed_m_s(FAN_DISTANCE_M)  # 5 m/s, the paper's
FAN_TURBULENCE = PAPER_FAN.turbulence(FAN_DISTANCE_M)  # sigma_u / V 0.165, L_u 0.2 m
GUST_SECONDS = 25.0  # how long the paper's fan blew
PERCHED_BEFORE_GUST_S = 1.0  # perched this long without a break before the fan starts
PERCH_DEADLINE_S = 15.0  # a policy that has not perched by then fails the perched test


def gust_wind(env: Any, speed_m_s: float) -> np.ndarray:
    """World wind vector: ``speed_m_s`` along the plane's x axis (horizontal and in the plane)."""
    return speed_m_s * env.unwrapped.sim.plane_rot[:, 0].copy()


def hover_reference(env: Any, position: np.ndarray) -> PX4HoverController:
    """The hovering reference's controller for ``env``'s vehicle, holding ``position`` (plane frame)."""
    sim = env.unwrapped.sim
    return PX4HoverController(sim.mass_kg, sim.params.rotor.max_thrust_n, position, env.unwrapped.dt)


def gust_winds(env: Any, speed_m_s: float, turbulence: TurbulenceParams | None) -> Iterator[np.ndarray]:
    """The gust's wind (world, m/s) for each control step in turn: steady, or Dryden turbulence about it."""
    mean = gust_wind(env, speed_m_s)
    if turbulence is None:
        while True:
            yield mean
    series = WindSeries(mean, env.unwrapped.dt, turbulence)
    block = series.reset(spawn_generator(env.unwrapped.np_random))
    while True:
        yield from block
        block = series.next_block()


def gust_episode_seconds(
    seconds: float = GUST_SECONDS,
    perch_deadline_s: float = PERCH_DEADLINE_S,
    settle_s: float = PERCHED_BEFORE_GUST_S,
) -> float:
    """The ``max_episode_seconds`` an env needs for the perched gust test."""
    return perch_deadline_s + settle_s + seconds + 0.5


class PerchedGust:
    """One vehicle's perched gust test, step by step: wait for the perch, then blow and record.

    The perched gust loop (:func:`perch_gym.baselines.benchmark.flights.fly_perched_gust`)
    drives one for each vehicle: before each step :meth:`wind` gives the wind
    to set (None: leave it off), after each step :meth:`observe` takes the
    step's ``info`` and says whether the test is over.

    Args:
        env: the vehicle's PerchEnv (its wind generator and time step).
        speed_m_s: wind speed, m/s.
        seconds: the gust window, s.
        perch_deadline_s: the policy must have perched by this time, s (and then stay ``settle_s``).
        settle_s: perched time without a break before the gust, s.
        turbulence: turbulence about the gust's mean (the fan's by default; None: a steady gust).

    """

    def __init__(
        self,
        env: Any,
        speed_m_s: float = GUST_SPEED_M_S,
        seconds: float = GUST_SECONDS,
        perch_deadline_s: float = PERCH_DEADLINE_S,
        settle_s: float = PERCHED_BEFORE_GUST_S,
        turbulence: TurbulenceParams | None = FAN_TURBULENCE,
    ) -> None:
        self.env, self.speed_m_s, self.seconds, self.turbulence = env, speed_m_s, seconds, turbulence
        self.perch_deadline_s, self.settle_s = perch_deadline_s, settle_s
        self.perched_since: float | None = None
        self.gust_start: float | None = None
        self.window: list[np.ndarray] = []
        self._winds: Iterator[np.ndarray] | None = None

    def wind(self) -> np.ndarray | None:
        """The wind (world, m/s) to set for the next step; None before the gust starts."""
        return None if self._winds is None else next(self._winds)

    def observe(self, info: dict[str, Any]) -> bool:
        """Take one step's ``info``; True when the test is over (the window full, or no perch in time)."""
        now = float(info["time_s"])
        if self.gust_start is None:
            since = self.perched_since
            self.perched_since = (since if since is not None else now) if info["perched"] else None
            if self.perched_since is not None and now - self.perched_since >= self.settle_s - 1e-9:
                self.gust_start = now
                self._winds = gust_winds(self.env, self.speed_m_s, self.turbulence)
                return False
            return now >= self.perch_deadline_s + self.settle_s
        self.window.append(np.array(info["position"], dtype=float))
        return now - self.gust_start >= self.seconds - 1e-9

    def result(self, crashed: bool, compute: list[float]) -> dict[str, Any]:
        """The test's result (:func:`gust_result`) once it is over; ``crashed``: at its end."""
        dt = self.env.unwrapped.dt
        held = self.gust_start is not None and not crashed and len(self.window) >= round(self.seconds / dt)
        return gust_result(self.gust_start is not None, held, self.gust_start, self.window, compute, dt)


ERROR_EVERY = 10  # steps between stored samples of the error series


def gust_result(
    perched: bool, held: bool, gust_start: float | None, window: list, compute: list, dt: float
) -> dict:
    """A gust test's result from its window of positions and its predict wall times, s.

    Returns:
        ``perched`` (it perched in time), ``held`` (no crash in the window), ``rmse_m``
        (None unless both), ``gust_start_s``, ``error_m`` (distance from the window's
        mean position, every ``error_dt_s``) and ``compute_s`` (predict wall times).

    """
    positions = np.array(window).reshape(-1, 3)
    error = np.linalg.norm(positions - positions.mean(axis=0), axis=1) if len(window) else np.zeros(0)
    return {
        "perched": bool(perched),
        "held": bool(held),
        "rmse_m": position_rmse_m(positions) if held else None,
        "gust_start_s": gust_start,
        "error_m": error[::ERROR_EVERY].round(6).tolist(),
        "error_dt_s": ERROR_EVERY * dt,
        "compute_s": compute,
    }
