"""Throttle control once the guards touch the plane (paper Sec. II-B-3): a ramp, in flight.

This is the scripted policy's search, a continuous ramp run step by step
from the observations. The calibration's search
(:func:`perch_gym.tools.calibration.stepped_throttle_search`) measures the
same ``T_min`` offline, in fixed steps on a bare simulator.

The paper's logic, as a state machine over the throttle ``T`` (the ESC
command, the paper's scale: free-air hover near 0.5):

``push`` high positive thrust presses the vehicle on the plane until it is
still; ``search`` ramps the throttle down from hover while the pads hold;
the throttle at which the position slips is ``T_min``; ``recover`` pushes
again until still; ``settle`` ramps down to ``T_perch = T_min + margin``
(0.05 in the paper); ``hold`` keeps it. Where the ramp reaches the ESC
deadband without a slip (the ground, steep slopes), ``T_min`` does not exist
and the rotors stay off (``rotors_off``). A slip in ``hold`` or
``rotors_off`` (never expected; a safeguard) pushes again and raises
``T_min`` by the margin. Angular-rate commands are zero throughout (the
policy's part).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from perch_gym.util.validation import check_number

PHASES = ("push", "search", "recover", "settle", "hold", "rotors_off")


@dataclass(frozen=True)
class ThrottleConfig:
    """Settings of the throttle search, in throttle units (ESC command, 0..1) and seconds.

    Attributes:
        push_throttle: the push, as high as the rotors allow with a margin:
            on steep planes only friction stops the slide, and friction grows
            with the normal force.
        still_speed_m_s: the push ends once the speed stays below this ...
        still_seconds: ... for this long,
        max_push_seconds: or after this long in any case.
        search_rate: throttle decrease per second while searching.
        settle_rate: throttle decrease per second on the way to ``T_perch``.
        margin: ``T_perch = T_min + margin`` (paper: 0.05).
        slip_m: a displacement this large from where the vehicle came to rest,
            or fewer than ``min_pads`` pads on the plane, is a slip.
        min_pads: pads that must stay on the plane.
        rotors_off_throttle: at or below this the rotors stop (the ESC deadband).

    """

    push_throttle: float = 0.95
    still_speed_m_s: float = 0.05
    still_seconds: float = 0.2
    max_push_seconds: float = 1.5
    search_rate: float = 0.12
    settle_rate: float = 0.3
    margin: float = 0.05
    slip_m: float = 0.008
    min_pads: int = 4
    rotors_off_throttle: float = 0.06
    reapproach_speed_m_s: float = 0.3
    reapproach_gain: float = 0.5

    def __post_init__(self) -> None:
        for name, lo, hi in (
            ("push_throttle", 0.0, 1.0),
            ("still_speed_m_s", 0.0, 1.0),
            ("still_seconds", 0.0, 5.0),
            ("max_push_seconds", 0.01, 10.0),
            ("search_rate", 1e-3, 10.0),
            ("settle_rate", 1e-3, 10.0),
            ("margin", 0.0, 0.5),
            ("slip_m", 1e-4, 0.5),
            ("rotors_off_throttle", 0.0, 0.5),
            ("reapproach_speed_m_s", 0.0, 1.5),
            ("reapproach_gain", 0.0, 10.0),
        ):
            check_number(name, getattr(self, name), lo, hi)
        if self.min_pads not in (1, 2, 3, 4):
            raise ValueError(f"min_pads must be 1..4, got {self.min_pads!r}")


class ThrottleController:
    """The throttle state machine for one perch.

    Args:
        hover_throttle: the free-air hover throttle of this vehicle.
        dt: control period, s.
        config: :class:`ThrottleConfig`.

    """

    def __init__(self, hover_throttle: float, dt: float, config: ThrottleConfig | None = None) -> None:
        if not (math.isfinite(hover_throttle) and 0.0 < hover_throttle < 1.0):
            raise ValueError(f"hover_throttle must be in (0, 1), got {hover_throttle!r}")
        if not (math.isfinite(dt) and 0.0 < dt <= 0.1):
            raise ValueError(f"dt must be in (0, 0.1] s, got {dt!r}")
        self.config = config or ThrottleConfig()
        self.hover_throttle, self.dt = float(hover_throttle), float(dt)
        self.push_throttle = max(self.config.push_throttle, hover_throttle)
        self.reset()

    def reset(self) -> None:
        """Start over at first contact: push."""
        self.phase = "push"
        self.throttle = self.push_throttle
        self.t_min: float | None = None
        self.rest_position: np.ndarray | None = None
        self._phase_time = 0.0
        self._still_time = 0.0

    @property
    def t_perch(self) -> float | None:
        """``T_min + margin``, once a ``T_min`` is known."""
        return None if self.t_min is None else min(self.t_min + self.config.margin, 1.0)

    def _enter(self, phase: str) -> None:
        self.phase, self._phase_time, self._still_time = phase, 0.0, 0.0

    def _slipped(self, position: np.ndarray, pads_on: int) -> bool:
        if pads_on < self.config.min_pads:
            return True
        return (
            self.rest_position is not None
            and float(np.linalg.norm(position - self.rest_position)) > self.config.slip_m
        )

    def step(self, position: np.ndarray, velocity: np.ndarray, pads_on: int) -> float:
        """Advance one control period from the plane-frame position, velocity and pad count; the throttle."""
        c = self.config
        position = np.asarray(position, dtype=np.float64)
        self._phase_time += self.dt
        if self.phase in ("push", "recover"):
            self.throttle = self.push_throttle
            if pads_on == 0:  # bounced off: come back gently, not at full push
                approach = float(np.asarray(velocity)[2])  # plane +z: toward the plane
                wanted = self.hover_throttle + c.reapproach_gain * (c.reapproach_speed_m_s - approach)
                self.throttle = min(max(wanted, 0.0), self.push_throttle)
            still = float(np.linalg.norm(velocity)) < c.still_speed_m_s and pads_on >= c.min_pads
            self._still_time = self._still_time + self.dt if still else 0.0
            if self._still_time >= c.still_seconds or self._phase_time >= c.max_push_seconds:
                self.rest_position = position.copy()
                if self.phase == "push":
                    self._enter("search")
                    self.throttle = self.hover_throttle  # the search starts from hover, as in the paper
                else:
                    self._enter("settle")
        elif self.phase == "search":
            if self._slipped(position, pads_on):
                self.t_min = self.throttle
                self._enter("recover")
                self.throttle = self.push_throttle
            else:
                self.throttle -= c.search_rate * self.dt
                if self.throttle <= c.rotors_off_throttle:
                    self.throttle = 0.0
                    self._enter("rotors_off")
        elif self.phase == "settle":
            target = self.t_perch
            self.throttle = max(self.throttle - c.settle_rate * self.dt, target)
            if self._slipped(position, pads_on):
                self._raise_t_min()
            elif self.throttle <= target:
                self._enter("hold")
        elif self.phase in ("hold", "rotors_off"):
            if self._slipped(position, pads_on):
                self._raise_t_min()
        return self.throttle

    def _raise_t_min(self) -> None:
        """A slip where the throttle should hold: push again and hold a margin higher."""
        base = self.t_min if self.t_min is not None else self.config.rotors_off_throttle
        self.t_min = min(base + self.config.margin, 1.0 - self.config.margin)
        self._enter("recover")
        self.throttle = self.push_throttle
