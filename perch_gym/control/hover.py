"""A scripted position-hold policy that drives the perching envs from their observations.

:class:`HoverController` turns a plane-frame position error into a ``rates``
action through the cascade's outer loops (:class:`perch_gym.control.cascade.CascadeController`,
shared with the scripted perching pipeline), and speaks SB3's
``predict`` so that anything that evaluates a trained model evaluates it too.
"""

from __future__ import annotations

import numpy as np

from perch_gym.control import ControllerGains
from perch_gym.control.cascade import CascadeController
from perch_gym.envs.observation import OBS_SIZE, OBS_SLICES
from perch_gym.params import GRAVITY
from perch_gym.sim.frames import up_in_plane_from


def plane_vectors(row: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(position, velocity, plane-from-body rotation (3, 3), world up) of one observation row, plane frame."""
    sin_a, cos_a = row[OBS_SLICES["incline"]]
    rotation = row[OBS_SLICES["rotation"]].reshape(3, 3).astype(np.float64)
    return row[OBS_SLICES["position"]], row[OBS_SLICES["velocity"]], rotation, up_in_plane_from(sin_a, cos_a)


class HoverController:
    """Holds a plane-frame position with the ``rates`` action, from the observation only.

    A simple PD position loop on top of the env's inner loops (used by the
    demo and the tests). :meth:`predict` speaks Stable-Baselines3's policy API
    on ``PerchEnv`` observations (layout ``perch_gym.envs.observation``), so
    SB3's ``evaluate_policy`` and anything else that drives a trained model
    can drive it; :meth:`action` takes the plane-frame vectors themselves.

    Args:
        mass_kg: vehicle mass (for the collective command).
        max_thrust_n: one rotor's maximum forward thrust.
        target: plane-frame position to hold, m.
        gains: inner-loop gains (for the attitude P gain and rate scaling).
        kp: position loop gain, 1/s^2.
        kd: velocity loop gain, 1/s.

    """

    def __init__(
        self,
        mass_kg: float,
        max_thrust_n: float,
        target: np.ndarray,
        gains: ControllerGains | None = None,
        kp: float = 4.0,
        kd: float = 3.0,
    ) -> None:
        self.mass_kg = mass_kg
        self.max_thrust_n = max_thrust_n
        self.target = np.asarray(target, dtype=np.float64)
        self.gains = gains or ControllerGains()
        self.kp, self.kd = kp, kd
        hover_fraction = mass_kg * GRAVITY / (4.0 * max_thrust_n)
        self.cascade = CascadeController(hover_fraction, "rates", self.gains, kp=kp, kd=kd)

    def action(
        self, position: np.ndarray, velocity: np.ndarray, plane_rot_body: np.ndarray, up_in_plane: np.ndarray
    ) -> np.ndarray:
        """Rates action [collective, p, q, r] in [-1, 1] (all vectors in the plane frame)."""
        return self.cascade.track(position, velocity, plane_rot_body, up_in_plane, self.target)

    def predict(
        self,
        observation: np.ndarray,
        state: object = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, object]:
        """SB3's ``predict``: rates actions for one observation ``(32,)`` or a batch ``(n, 32)``.

        Every row is held at the one ``target``. The controller keeps no
        memory, so ``state`` is handed back as given and ``episode_start`` and
        ``deterministic`` (it always is) change nothing.

        Returns:
            ``(action, state)``: float32 actions of shape ``(4,)`` or ``(n, 4)``.

        """
        obs = np.asarray(observation)
        if obs.ndim == 0 or obs.shape[-1] != OBS_SIZE:
            raise ValueError(f"observation must have shape ({OBS_SIZE},) or (n, {OBS_SIZE}), got {obs.shape}")
        rows = obs.reshape(-1, OBS_SIZE)
        actions = np.empty((len(rows), 4), dtype=np.float32)
        for k, row in enumerate(rows):
            actions[k] = self.action(*plane_vectors(row))
        return actions.reshape(obs.shape[:-1] + (4,)), state
