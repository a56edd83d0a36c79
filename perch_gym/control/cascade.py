"""The outer loops of the cascade, shared by the hover controller, the demo and the scripted pipeline.

Plane frame throughout (the observation's frame). A wanted specific force
(mass-normalised thrust vector, m/s^2) becomes an env action in two steps:

1. which of its two solutions to fly — positive thrust along ``f/|f|`` or
   reversed thrust along ``-f/|f|`` — by the one rule of
   :func:`perch_gym.control.thrust_sign` (closer to the current body +z), unless
   the caller fixes the sign for a phase (the paper's cases do);
2. the thrust along the *current* body axis (the part of ``f`` it can deliver
   now) as the collective, and the attitude as body rates (``rates`` action,
   reduced-attitude law of :func:`perch_gym.control.rates_from_attitude`, plus
   any feed-forward rates) or as plane-relative roll and pitch (``attitude``
   action, paper eq. 2): the target at which the env's attitude loop turns
   at those same rates.

The collective is a thrust fraction; ``hover_fraction`` is the fraction that
holds 1 g on this vehicle, read by the policies from the rotor speeds of the
start hover (thrust ~ speed^2), so heavier or lighter vehicles need no
configuration.
"""

from __future__ import annotations

import math

import numpy as np

from perch_gym.control import ControllerGains, choose_thrust_attitude, rates_from_attitude
from perch_gym.envs.observation import OBS_SLICES
from perch_gym.params import GRAVITY
from perch_gym.sim.frames import rotate_about

CASCADE_ACTION_TYPES = ("rates", "attitude")
_ROTOR = OBS_SLICES["rotor_speed"]


def hover_fraction_from_rotors(observation: np.ndarray) -> float:
    """Thrust fraction that holds 1 g: mean (rotor speed / max)^2 of a vehicle hovering in free air."""
    speeds = np.asarray(observation[_ROTOR], dtype=np.float64)
    return float(np.mean(speeds * speeds))


def plane_roll_pitch(axis: np.ndarray) -> tuple[float, float]:
    """Plane-relative (roll, pitch) whose body +z is ``axis`` (paper eq. 2 inverted)."""
    pitch = -math.asin(max(-1.0, min(1.0, float(axis[0]))))
    roll = math.atan2(float(axis[1]), float(axis[2]))
    return roll, pitch


class CascadeController:
    """Wanted specific force (plane frame) -> ``rates`` or ``attitude`` action in [-1, 1].

    Args:
        hover_fraction: collective thrust fraction that holds 1 g (positive thrust).
        action_type: ``"rates"`` or ``"attitude"``.
        gains: the env's inner-loop gains (for the attitude gain and the action scaling).
        reverse_ratio: reverse / forward maximum thrust of the rotors.
        kp, kd: position-loop gains (1/s^2, 1/s) of :meth:`track`.

    """

    def __init__(
        self,
        hover_fraction: float,
        action_type: str = "rates",
        gains: ControllerGains | None = None,
        reverse_ratio: float = 1.0,
        kp: float = 4.0,
        kd: float = 3.0,
    ) -> None:
        if action_type not in CASCADE_ACTION_TYPES:
            raise ValueError(
                f"action_type must be one of {CASCADE_ACTION_TYPES} for a cascade controller, "
                f"got {action_type!r}"
            )
        if not (math.isfinite(hover_fraction) and 0.0 < hover_fraction < 1.0):
            raise ValueError(f"hover_fraction must be in (0, 1), got {hover_fraction!r}")
        self.hover_fraction = float(hover_fraction)
        self.action_type = action_type
        self.gains = gains or ControllerGains()
        self.reverse_ratio = float(reverse_ratio)
        self.kp, self.kd = float(kp), float(kd)
        self._max_rates = np.asarray(self.gains.max_rate_rad_s, dtype=np.float64)
        self.last_axis = np.array([0.0, 0.0, 1.0])  # the latest body +z target (plane frame), for plots

    def collective(self, thrust: float) -> float:
        """Collective action for a signed specific thrust ``thrust`` (m/s^2)."""
        scale = self.hover_fraction / GRAVITY
        return thrust * scale / (self.reverse_ratio if thrust < 0.0 else 1.0)

    def force_action(
        self,
        force: np.ndarray,
        rotation: np.ndarray,
        sign: int | None = None,
        rates_feedforward: np.ndarray | None = None,
        yaw_gain: float = 2.0,
    ) -> np.ndarray:
        """Action that produces the specific force ``force`` (plane frame, m/s^2).

        ``rotation`` is the plane-from-body rotation; ``sign`` fixes the thrust
        direction (+1/-1) or leaves it to the two-solution rule (None).
        """
        body_z = rotation[:, 2]
        magnitude = float(np.linalg.norm(force))
        if sign is None:
            thrust, axis = choose_thrust_attitude(force, body_z)
        elif magnitude < 1e-9:
            thrust, axis = 0.0, body_z
        else:
            thrust, axis = sign * magnitude, sign * force / magnitude
        # Only the component along the current body axis helps right now.
        thrust *= max(float(np.dot(axis, body_z)), 0.0)
        return self.axis_action(thrust, axis, rotation, rates_feedforward, yaw_gain)

    def axis_action(
        self,
        thrust: float,
        axis: np.ndarray,
        rotation: np.ndarray,
        rates_feedforward: np.ndarray | None = None,
        yaw_gain: float = 2.0,
    ) -> np.ndarray:
        """Action for signed thrust ``thrust`` (m/s^2) with body +z turned to ``axis`` (plane frame)."""
        self.last_axis = np.asarray(axis, dtype=np.float64)
        # Keep the nose along plane x: yaw rate from (body x cross plane x) . body z.
        bx, bz = rotation[:, 0], rotation[:, 2]
        yaw_rate = yaw_gain * float(bx[2] * bz[1] - bx[1] * bz[2])
        action = np.empty(4)
        action[0] = self.collective(thrust)
        rates = np.empty(3)
        rates_from_attitude(
            np.ascontiguousarray(rotation).reshape(9),
            np.asarray(axis, dtype=np.float64),
            yaw_rate,
            self.gains.attitude_gain,
            rates,
        )
        if rates_feedforward is not None:
            rates[:2] += rates_feedforward[:2]
        if self.action_type == "rates":
            action[1:] = rates / self._max_rates
        else:
            roll, pitch = plane_roll_pitch(self._attitude_target(rates, rotation))
            action[1] = roll / self.gains.max_roll_rad
            action[2] = pitch / self.gains.max_pitch_rad
            action[3] = yaw_rate / self.gains.max_rate_rad_s[2]
        return np.clip(action, -1.0, 1.0).astype(np.float32)

    def _attitude_target(self, rates: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        """Body +z target (plane frame) at which the env's attitude loop turns at ``rates``' tilt rates.

        That loop turns body +z toward its target at ``attitude_gain`` times the
        angle between them, so a target that angle ahead along the wanted turn
        gives the turn (with its feed-forward) at once, where the wanted axis
        itself would lag a turn of rate w by w / gain.
        """
        body_z = rotation[:, 2]
        turn = rotation @ np.array([rates[0], rates[1], 0.0])  # plane frame, normal to body +z
        speed = float(np.linalg.norm(turn))
        if speed < 1e-12:
            return body_z
        angle = min(speed / self.gains.attitude_gain, math.pi - 1e-3)
        return rotate_about(body_z, turn / speed, angle)

    def track(
        self,
        position: np.ndarray,
        velocity: np.ndarray,
        rotation: np.ndarray,
        up: np.ndarray,
        target: np.ndarray,
        target_velocity: np.ndarray | None = None,
        feedforward_accel: np.ndarray | None = None,
        sign: int | None = None,
        rates_feedforward: np.ndarray | None = None,
    ) -> np.ndarray:
        """PD position/velocity loop with feed-forward acceleration -> action (all plane frame)."""
        accel = self.kp * (np.asarray(target) - position)
        accel -= self.kd * (velocity - (0.0 if target_velocity is None else target_velocity))
        if feedforward_accel is not None:
            accel += feedforward_accel
        return self.force_action(accel + GRAVITY * up, rotation, sign, rates_feedforward)
