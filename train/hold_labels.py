"""Perched labels without timers: hold where the pipeline's throttle search ends on this vehicle.

The pipeline's throttle search (:mod:`perch_gym.baselines.scripted.throttle_ramp`)
runs on timers the observation does not show: push until still for 0.2 s,
then a ramp down from hover until the pads slip. A network fitted to those
labels sees one perched observation (four pads, still) labelled with every
throttle of the ramp, and learns to keep the throttle it has: the imitated
wall networks hold at 865-889 W, above hover, where the search settles at
369 W.

With ``hindsight`` labels every state on four pads and slower than the
search's still speed is labelled with the throttle the pipeline holds at in
the end on that episode's vehicle (the same seed flown by the pipeline
alone: :func:`perch_gym.train.imitation.held_fraction`), with zero rates;
below the ESC deadband, the rotors off. The label is then a function of the
state and the vehicle, without timers. The vehicle's friction, mass and
thrust are not in the observation, so the network learns the mean hold over
vehicles at each incline; vehicles that need more than that slip, and the
labels there are the pipeline's push.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from perch_gym.envs.observation import OBS_SLICES
from perch_gym.physics.rotor import thrust_fraction
from perch_gym.train.action_loss import on_four_pads

HOLD_LABELS = ("pipeline", "hindsight")
HELD_PHASES = ("hold", "rotors_off")
# With a slide gain, four-pad states slower than this get the rising hold, m/s
# (at 3 per m/s the hold then meets the pipeline's push near this speed).
SLIDE_SPEED_M_S = 0.3


def fraction_held(expert: Any, perched: bool) -> float | None:
    """The thrust fraction of the pipeline's hold at the end of the episode it just flew, or None."""
    last = expert.diagnostics[-1] if expert.diagnostics else {}
    if not perched or last.get("throttle_phase") not in HELD_PHASES:
        return None
    throttle = float(last["throttle"])
    return float(thrust_fraction(throttle, expert.curve)) if throttle > 0.0 else 0.0


def still_on_four_pads(observations: np.ndarray, still_speed_m_s: float) -> np.ndarray:
    """Which states have all four pads on the plane and a speed below ``still_speed_m_s``."""
    speed = np.linalg.norm(observations[:, OBS_SLICES["velocity"]], axis=1)
    return on_four_pads(observations) & (speed < still_speed_m_s)


def relabel_still(
    observations: np.ndarray,
    labels: np.ndarray,
    fraction: float | None,
    still_speed_m_s: float,
    slide_gain: float = 0.0,
) -> np.ndarray:
    """``labels`` with every still four-pad state labelled ``[fraction, 0, 0, 0]`` (unchanged if None).

    With ``slide_gain`` > 0 the hold rises with the speed instead: every
    four-pad state slower than :data:`SLIDE_SPEED_M_S` is labelled
    ``fraction + slide_gain * speed`` (at most 1). A network cannot fit the
    sharp step from the hold to the pipeline's push at ``still_speed_m_s``,
    which a pressed vehicle's speed jitters across.
    """
    if fraction is None:
        return labels
    out = np.array(labels, dtype=np.float32, copy=True)
    if slide_gain <= 0.0:
        out[still_on_four_pads(observations, still_speed_m_s)] = np.array([fraction, 0.0, 0.0, 0.0])
        return out
    sliding = still_on_four_pads(observations, SLIDE_SPEED_M_S)
    speed = np.linalg.norm(observations[sliding][:, OBS_SLICES["velocity"]], axis=1)
    out[sliding] = 0.0
    out[sliding, 0] = np.minimum(fraction + slide_gain * speed, 1.0)
    return out
