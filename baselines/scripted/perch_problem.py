"""The perching-trajectory problem: plane, start and end points and limits (paper Sec. II-B-1).

:class:`PerchProblem` defines one perching manoeuvre in the world frame: from
hover in front of a plane of incline alpha to a point near it with the thrust
direction parallel to the plane normal (positive thrust up to 95 deg; reversed
thrust above, as the paper's case c, which starts at 120 deg: see
``REVERSED_TRAJECTORY_ABOVE_DEG``). :class:`PerchLimits` holds the speed,
thrust and tilt-rate limits along the way. The problem only states what is
wanted; :mod:`perch_gym.baselines.scripted.perch_planner` solves it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from perch_gym.params import GRAVITY, RotorParams
from perch_gym.sim.frames import plane_rotation

# The paper's three cases split at these inclines (Sec. II-B): (b) below
# CASE_A_FROM_DEG, (a) up to CASE_C_ABOVE_DEG, (c) beyond.
CASE_A_FROM_DEG = 60.0
CASE_C_ABOVE_DEG = 120.0
# Above this incline the trajectory flies reversed thrust (the upside-down
# solution the paper uses in case c). A positive-thrust tilt toward a plane
# past the vertical pushes the vehicle down it: the planner's plans stay inside
# the limits up to about 100 deg and violate them at 105-120 deg (measured);
# from 95 deg on, the reversed plan is feasible and cheaper.
REVERSED_TRAJECTORY_ABOVE_DEG = 95.0


@dataclass(frozen=True)
class PerchLimits:
    """Kinematic limits enforced (as penalties) along the perching trajectory.

    Attributes:
        max_speed_m_s: speed limit, m/s.
        min_thrust_m_s2: lower bound on |mass-normalised thrust|, m/s^2 (keeps
            the rotors spinning and the attitude defined).
        max_thrust_m_s2: upper bound on |thrust|, m/s^2; None = all four rotors
            at full command over the mass (reverse ratio applied in case c).
        max_tilt_rate_rad_s: bound on the tilt rate ``||(p, q)||`` = the rate of
            the thrust axis, rad/s.

    """

    max_speed_m_s: float = 3.0
    min_thrust_m_s2: float = 2.0
    max_thrust_m_s2: float | None = None
    max_tilt_rate_rad_s: float = 4.0

    def __post_init__(self) -> None:
        for name in ("max_speed_m_s", "min_thrust_m_s2", "max_tilt_rate_rad_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if self.max_thrust_m_s2 is not None and not self.max_thrust_m_s2 > max(self.min_thrust_m_s2, GRAVITY):
            raise ValueError(
                f"max_thrust_m_s2 must exceed max(min_thrust_m_s2, g={GRAVITY}), got {self.max_thrust_m_s2!r}"
            )


@dataclass(frozen=True)
class PerchProblem:
    """One perching trajectory problem, in the world frame.

    Attributes:
        incline_deg: plane incline alpha in [0, 180] deg (0 ceiling, 90 wall, 180 ground).
        plane_yaw_deg: plane yaw, deg; the vehicle keeps this heading.
        plane_centre: world position of the plane centre, m.
        start_distance_m: the start hover point is this far from the centre
            along the plane's -z, m.
        standoff_m: the end point is this far back from the surface (plane -z), m.
        fall_reserve_m: the end point is shifted up-slope (plane -y) by
            ``fall_reserve_m * sin(alpha)``, leaving room for the slide under
            gravity's in-plane component during the following steps, m.
        clearance_m: the path must stay this far from the surface, m.
        min_height_m: the path must stay above this world height, m, or
            None (no bound). Near a wall the fastest plans swing the vehicle
            down before they throw it at the plane; this keeps them off the floor.
        max_terminal_normal_speed_m_s: the end velocity along plane +z
            (towards the surface) is free in ``[min_terminal_normal_speed_m_s,
            this]``, m/s; the following MPC step brakes it (paper Sec. II-B-2).
        min_terminal_normal_speed_m_s: lower end of that range, m/s (0: the
            plan may stop short of the plane; a reversed-thrust approach, which
            cannot thrust toward the plane, needs to arrive still moving).
        max_terminal_slide_m_s: bound on the end velocity down the slope
            (plane +y), m/s, or None (free, like the plane-x component). The
            scripted policy bounds it: once parallel to a steep plane nothing
            but friction stops the slide, so the trajectory should end near
            the top of its arc.
        max_terminal_thrust_m_s2: cap on the thrust acceleration at the end, m/s^2,
            or None (the thrust limit). A reversed-thrust plan onto a steep
            slope otherwise ends braking its approach at nearly full reversed
            thrust, a state the vehicle cannot hand on to the next phase.
        mass_kg: vehicle mass, kg; None = :func:`perch_gym.params.nominal_mass_kg`
            (read from the MJCF, resolved only when needed).
        limits: the :class:`PerchLimits`.
        rotor: rotor parameters (for the maximum thrust).

    """

    incline_deg: float
    plane_yaw_deg: float = 0.0
    plane_centre: tuple[float, float, float] = (0.0, 0.0, 0.0)
    start_distance_m: float = 1.0
    standoff_m: float = 0.2
    fall_reserve_m: float = 0.3
    clearance_m: float = 0.1
    min_height_m: float | None = None
    max_terminal_normal_speed_m_s: float = 1.0
    min_terminal_normal_speed_m_s: float = 0.0
    max_terminal_slide_m_s: float | None = None
    max_terminal_thrust_m_s2: float | None = None
    mass_kg: float | None = None
    limits: PerchLimits = field(default_factory=PerchLimits)
    rotor: RotorParams = field(default_factory=RotorParams)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.incline_deg) and 0.0 <= self.incline_deg <= 180.0):
            raise ValueError(f"incline_deg must be in [0, 180], got {self.incline_deg!r}")
        if not math.isfinite(self.plane_yaw_deg):
            raise ValueError(f"plane_yaw_deg must be finite, got {self.plane_yaw_deg!r}")
        if np.shape(self.plane_centre) != (3,):
            raise ValueError(f"plane_centre must have 3 elements, got {self.plane_centre!r}")
        if not (0.0 <= self.clearance_m < self.standoff_m < self.start_distance_m <= 20.0):
            raise ValueError(
                "need 0 <= clearance_m < standoff_m < start_distance_m <= 20 m, got "
                f"{self.clearance_m!r}, {self.standoff_m!r}, {self.start_distance_m!r}"
            )
        if not (math.isfinite(self.fall_reserve_m) and 0.0 <= self.fall_reserve_m <= 5.0):
            raise ValueError(f"fall_reserve_m must be in [0, 5] m, got {self.fall_reserve_m!r}")
        if not (
            math.isfinite(self.max_terminal_normal_speed_m_s)
            and 0.0 <= self.max_terminal_normal_speed_m_s <= 10.0
        ):
            raise ValueError(
                "max_terminal_normal_speed_m_s must be in [0, 10] m/s, "
                f"got {self.max_terminal_normal_speed_m_s!r}"
            )
        if not (
            math.isfinite(self.min_terminal_normal_speed_m_s)
            and 0.0 <= self.min_terminal_normal_speed_m_s <= self.max_terminal_normal_speed_m_s
        ):
            raise ValueError(
                "min_terminal_normal_speed_m_s must be in [0, max_terminal_normal_speed_m_s="
                f"{self.max_terminal_normal_speed_m_s}] m/s, got {self.min_terminal_normal_speed_m_s!r}"
            )
        if self.min_height_m is not None and not math.isfinite(self.min_height_m):
            raise ValueError(f"min_height_m must be None or finite, got {self.min_height_m!r}")
        if self.max_terminal_slide_m_s is not None and not (
            math.isfinite(self.max_terminal_slide_m_s) and -5.0 <= self.max_terminal_slide_m_s <= 10.0
        ):
            raise ValueError(
                f"max_terminal_slide_m_s must be None or in [-5, 10] m/s, got {self.max_terminal_slide_m_s!r}"
            )
        if self.max_terminal_thrust_m_s2 is not None and not (
            math.isfinite(self.max_terminal_thrust_m_s2)
            and self.limits.min_thrust_m_s2 <= self.max_terminal_thrust_m_s2 <= 100.0
        ):
            raise ValueError(
                "max_terminal_thrust_m_s2 must be None or in [limits.min_thrust_m_s2="
                f"{self.limits.min_thrust_m_s2}, 100] m/s^2, got {self.max_terminal_thrust_m_s2!r}"
            )
        if self.mass_kg is not None and not (0.2 <= self.mass_kg <= 5.0):
            raise ValueError(f"mass_kg must be in [0.2, 5.0], got {self.mass_kg!r}")

    @property
    def case(self) -> str:
        """Paper case: "a" (60-120 deg), "b" (< 60 deg) or "c" (> 120 deg)."""
        if self.incline_deg > CASE_C_ABOVE_DEG:
            return "c"
        return "a" if self.incline_deg >= CASE_A_FROM_DEG else "b"

    @property
    def thrust_sign(self) -> int:
        """Thrust sign of the trajectory: -1 (reversed) above ``REVERSED_TRAJECTORY_ABOVE_DEG``, else +1."""
        return -1 if self.incline_deg > REVERSED_TRAJECTORY_ABOVE_DEG else 1

    @property
    def rotation(self) -> np.ndarray:
        """``(3, 3)`` plane-to-world rotation."""
        return plane_rotation(self.incline_deg, self.plane_yaw_deg)

    @property
    def yaw_rad(self) -> float:
        """Vehicle heading along the trajectory, rad."""
        return math.radians(self.plane_yaw_deg)

    @property
    def thrust_direction(self) -> np.ndarray:
        """Required terminal direction of ``a + g e_z``: plane +z (a, b) or -z (c)."""
        return self.thrust_sign * self.rotation[:, 2]

    def start_position(self) -> np.ndarray:
        """Nominal hover start, world frame, m."""
        return np.asarray(self.plane_centre, dtype=float) - self.start_distance_m * self.rotation[:, 2]

    def end_position(self) -> np.ndarray:
        """Trajectory end point, world frame, m."""
        shift = np.array(
            [0.0, -self.fall_reserve_m * math.sin(math.radians(self.incline_deg)), -self.standoff_m]
        )
        return np.asarray(self.plane_centre, dtype=float) + self.rotation @ shift

    def max_thrust(self) -> float:
        """Bound on |mass-normalised thrust| for this case, m/s^2."""
        if self.limits.max_thrust_m_s2 is not None:
            return self.limits.max_thrust_m_s2
        mass = self.mass_kg
        if mass is None:
            from perch_gym.params import nominal_mass_kg

            mass = nominal_mass_kg()
        ratio = self.rotor.reverse_thrust_ratio if self.thrust_sign < 0 else 1.0
        return 4.0 * self.rotor.max_thrust_n * ratio / mass
