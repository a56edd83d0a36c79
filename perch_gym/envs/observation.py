"""The observation of the perching envs: its layout (name, size, bound) and its assembly.

One table, :data:`OBS_FIELDS`, defines the flat float32 observation; the
slices, the size and the space's bounds derive from it. All vectors are in the
plane frame unless stated. The first four fields are the plane-frame state of
:mod:`perch_gym.sim.kernel`, copied as they are.
"""

from __future__ import annotations

import math

import numpy as np

from perch_gym.sim import kernel
from perch_gym.util.jit import jit

# (name, size, bound): the observation is clipped to [-bound, bound] per element.
OBS_FIELDS: tuple[tuple[str, int, float], ...] = (
    ("position", 3, 5.0),  # m, vehicle centre of mass from the plane centre
    ("velocity", 3, 30.0),  # m/s
    ("rotation", 9, 1.0),  # plane-from-body rotation matrix, row-major
    ("body_rates", 3, 50.0),  # rad/s, body frame
    ("rotor_speed", 4, 1.0),  # signed speed / max speed
    ("guard_contacts", 4, 1.0),  # 1 if that guard pad touches the board
    ("incline", 2, 1.0),  # sin, cos of the incline
    ("previous_action", 4, 1.0),
)
OBS_SLICES: dict[str, slice] = kernel.layout(tuple((name, size) for name, size, _ in OBS_FIELDS))
OBS_SIZE = sum(size for _, size, _ in OBS_FIELDS)
OBS_LIMITS = np.concatenate([np.full(size, bound) for _, size, bound in OBS_FIELDS]).astype(np.float32)

if [(n, s) for n, s, _ in OBS_FIELDS[:4]] != list(kernel.STATE_FIELDS):
    raise RuntimeError("the observation must start with the kernel's plane-frame state")

# Start indices as plain ints: compiled code reads them as constants.
_STATE_END = kernel.STATE_SIZE
_ROTOR = OBS_SLICES["rotor_speed"].start
_PADS = OBS_SLICES["guard_contacts"].start
_INCLINE = OBS_SLICES["incline"].start
_PREVIOUS = OBS_SLICES["previous_action"].start


@jit
def fill_observation(state, rotor_speed, max_speed, pads, incline_rad, previous_action, limits, out):
    """Assemble the observation (layout :data:`OBS_FIELDS`) into ``out``: NaN -> 0, clipped to the bounds."""
    values = np.empty(OBS_SIZE)
    values[0:_STATE_END] = state
    values[_ROTOR : _ROTOR + 4] = rotor_speed / max_speed
    for i in range(4):
        values[_PADS + i] = 1.0 if pads[i] else 0.0
    values[_INCLINE] = math.sin(incline_rad)
    values[_INCLINE + 1] = math.cos(incline_rad)
    values[_PREVIOUS : _PREVIOUS + 4] = previous_action
    for i in range(OBS_SIZE):
        v = 0.0 if np.isnan(values[i]) else values[i]  # never hand NaN to a learner
        out[i] = min(max(v, -limits[i]), limits[i])
