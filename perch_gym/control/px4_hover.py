"""A position hold with PX4's loop structure and default gains: the gust test's hovering reference.

The paper's vehicle flies a cascaded controller based on PX4 (Sec. III): a P
loop on position gives a velocity setpoint, a PID loop on velocity gives the
wanted acceleration, and the thrust and attitude follow from it. How far a
hovering vehicle is pushed by a gust depends on those loops, so the gust
test's hovering reference uses the same structure. The paper does not give its
gains; :class:`PX4PositionGains` holds PX4's defaults
(``src/modules/mc_pos_control``, parameters ``MPC_XY_P``, ``MPC_XY_VEL_*_ACC``,
``MPC_Z_P``, ``MPC_Z_VEL_*_ACC``, ``MPC_VELD_LP``).

Left out of PX4's position controller: its velocity and tilt limits (a
hovering vehicle in a 5 m/s gust stays far inside them) and the integrator's
anti-windup clamp.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from perch_gym.control import ControllerGains
from perch_gym.control.cascade import CascadeController
from perch_gym.control.hover import plane_vectors
from perch_gym.envs.observation import OBS_SIZE
from perch_gym.params import GRAVITY
from perch_gym.util.validation import check_number


@dataclass(frozen=True)
class PX4PositionGains:
    """PX4's multicopter position-control gains (its parameter defaults), horizontal and vertical."""

    xy_p: float = 0.95  # MPC_XY_P, 1/s: position error -> velocity setpoint
    xy_vel_p: float = 1.8  # MPC_XY_VEL_P_ACC, 1/s: velocity error -> acceleration
    xy_vel_i: float = 0.4  # MPC_XY_VEL_I_ACC, 1/s^2: integral of the velocity error
    xy_vel_d: float = 0.2  # MPC_XY_VEL_D_ACC: acceleration (the velocity's derivative) fed back
    z_p: float = 1.0  # MPC_Z_P
    z_vel_p: float = 4.0  # MPC_Z_VEL_P_ACC
    z_vel_i: float = 2.0  # MPC_Z_VEL_I_ACC
    z_vel_d: float = 0.0  # MPC_Z_VEL_D_ACC
    derivative_cutoff_hz: float = 5.0  # MPC_VELD_LP: low-pass on the differentiated velocity

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            check_number(name, value, 1e-9 if name == "derivative_cutoff_hz" else 0.0)


def split_vertical(vector: np.ndarray, up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(horizontal, vertical) parts of ``vector`` for the unit vector ``up``."""
    vertical = float(np.dot(vector, up)) * up
    return vector - vertical, vertical


class PX4HoverController:
    """Holds a plane-frame position with PX4's position and velocity loops, through ``rates`` actions.

    Args:
        mass_kg: vehicle mass (for the collective command).
        max_thrust_n: one rotor's maximum forward thrust, N.
        target: plane-frame position to hold, m.
        dt_s: the control period the controller is called at, s (the env's ``dt``).
        gains: the position-loop gains (PX4's defaults unless given).
        inner_gains: the env's inner-loop gains (for the rates action's scaling).

    The velocity integral and the filtered acceleration are state: :meth:`reset`
    clears them, and :meth:`predict` does so on ``episode_start``.

    """

    def __init__(
        self,
        mass_kg: float,
        max_thrust_n: float,
        target: np.ndarray,
        dt_s: float,
        gains: PX4PositionGains | None = None,
        inner_gains: ControllerGains | None = None,
    ) -> None:
        self.dt_s = check_number("dt_s", dt_s, 1e-9)
        self.target = np.asarray(target, dtype=np.float64)
        self.gains = gains or PX4PositionGains()
        hover_fraction = mass_kg * GRAVITY / (4.0 * max_thrust_n)
        self.cascade = CascadeController(hover_fraction, "rates", inner_gains)
        # First-order low-pass of the differentiated velocity, as PX4 filters it.
        tau = 1.0 / (2.0 * math.pi * self.gains.derivative_cutoff_hz)
        self._alpha = self.dt_s / (self.dt_s + tau)
        self.reset()

    def reset(self) -> None:
        """Clear the velocity integral and the derivative filter."""
        self.integral = np.zeros(3)
        self.accel = np.zeros(3)
        self._last_velocity: np.ndarray | None = None

    def wanted_accel(self, position: np.ndarray, velocity: np.ndarray, up: np.ndarray) -> np.ndarray:
        """The velocity loop's acceleration (plane frame, m/s^2, gravity not included); advances the state."""
        g = self.gains
        pos_h, pos_v = split_vertical(self.target - position, up)
        velocity_error = g.xy_p * pos_h + g.z_p * pos_v - velocity
        self.integral += velocity_error * self.dt_s
        if self._last_velocity is not None:
            raw = (velocity - self._last_velocity) / self.dt_s
            self.accel += self._alpha * (raw - self.accel)
        self._last_velocity = np.array(velocity, dtype=np.float64)
        err_h, err_v = split_vertical(velocity_error, up)
        int_h, int_v = split_vertical(self.integral, up)
        acc_h, acc_v = split_vertical(self.accel, up)
        return (
            g.xy_vel_p * err_h
            + g.xy_vel_i * int_h
            - g.xy_vel_d * acc_h
            + g.z_vel_p * err_v
            + g.z_vel_i * int_v
            - g.z_vel_d * acc_v
        )

    def action(
        self, position: np.ndarray, velocity: np.ndarray, rotation: np.ndarray, up: np.ndarray
    ) -> np.ndarray:
        """Rates action [collective, p, q, r] in [-1, 1] (vectors in the plane frame; advances the state)."""
        accel = self.wanted_accel(np.asarray(position, float), np.asarray(velocity, float), up)
        return self.cascade.force_action(accel + GRAVITY * up, rotation)

    def predict(
        self,
        observation: np.ndarray,
        state: object = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, object]:
        """SB3's ``predict`` for one env's observation ``(32,)``; ``episode_start`` resets the loops."""
        obs = np.asarray(observation)
        if obs.shape[-1:] != (OBS_SIZE,) or obs.size != OBS_SIZE:
            raise ValueError(f"observation must have shape ({OBS_SIZE},) or (1, {OBS_SIZE}), got {obs.shape}")
        if episode_start is not None and bool(np.asarray(episode_start).reshape(-1)[0]):
            self.reset()
        action = self.action(*plane_vectors(obs.reshape(OBS_SIZE).astype(np.float64)))
        return action.astype(np.float32).reshape(obs.shape[:-1] + (4,)), state
