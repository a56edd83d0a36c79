"""Guard-pad contact: what the vehicle touches, pad normal forces, the adhesive shear limit.

The scene's contact sensors (``scene.xml``: ``padN_board``, ``padN_any``,
``vehicle_any``, ``ductN_board``, in that order) count the contacts of each
pad with the board, of each pad with anything, of any vehicle geom with
anything, and of each duct with the board; the classification follows by
difference, inside the compiled physics loop.

The ducts carry the guards: their rims lie 4.9 mm below the pads' contact
surface (``quadrotor.xml``), so a touch on two pads a few degrees tilted, or
the pads' give under a 1 m/s impact (about 4 mm with the pads' soft contact),
brings a rim onto the board. That is the guard structure touching the plane
it is built to touch, so a duct on the board is a guard contact: no crash,
and the first touch of a duct counts for the impact-speed rule like a pad's.
A duct on anything else, and every other vehicle geom on anything, is a body
contact (a crash). Perching still needs all four pads on the board. The
``padN_force`` sensors give each pad's net force on the board, from which the
adhesive friction of each pad is set at the end of every control step.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from perch_gym.util.jit import jit

CONTACT_SENSORS = (
    tuple(f"pad{i}_board" for i in range(4))
    + tuple(f"pad{i}_any" for i in range(4))
    + ("vehicle_any",)
    + tuple(f"duct{i}_board" for i in range(4))
)
# Net force (3, world frame) of each pad on the board, in this order after CONTACT_SENSORS.
FORCE_SENSORS = tuple(f"pad{i}_force" for i in range(4))


@dataclasses.dataclass
class ContactState:
    """What the vehicle touched during the last control step.

    Read at every physics step inside the compiled loop, so nothing that
    happens between two control steps is missed.

    Attributes:
        pads_on_board: per guard pad, touching the target board at the end of
            the control step.
        pad_elsewhere: a pad touched something other than the board at any
            physics step of the control step.
        body_contact: a vehicle geom other than a pad touched anything (a duct:
            anything but the board) at any physics step of the control step.
        impact_speed_m_s: largest normal speed (toward the board, m/s) just
            before the guards (pads or duct rims) first touched the board in
            this control step; 0 if they did not newly touch it.

    """

    pads_on_board: np.ndarray
    pad_elsewhere: bool
    body_contact: bool
    impact_speed_m_s: float = 0.0


@jit
def classify_contacts(
    sensordata: np.ndarray, contact_adr: int, pads_out: np.ndarray
) -> tuple[bool, bool, bool]:
    """Pads on the board (1/0 into ``pads_out``); return (pad elsewhere, body contact, duct on the board)."""
    on_any = 0.0
    elsewhere = False
    for i in range(4):
        board = sensordata[contact_adr + i]
        anything = sensordata[contact_adr + 4 + i]
        pads_out[i] = 1.0 if board > 0.0 else 0.0
        if anything > board:
            elsewhere = True
        on_any += anything
    ducts = 0.0
    for i in range(4):
        ducts += sensordata[contact_adr + 9 + i]
    body = sensordata[contact_adr + 8] > on_any + ducts
    return elsewhere, body, ducts > 0.0


@jit
def pad_normal_forces(
    sensordata: np.ndarray, force_adr: int, plane_normal: np.ndarray, out: np.ndarray
) -> None:
    """Normal force (N) of each pad on the board into ``out`` (4,), from the force sensors."""
    for i in range(4):
        f = 0.0
        for k in range(3):
            f += sensordata[force_adr + 3 * i + k] * plane_normal[k]
        out[i] = f


@jit
def set_adhesive_friction(
    sensordata: np.ndarray,
    force_adr: int,
    plane_normal: np.ndarray,
    pad_geoms: np.ndarray,
    geom_friction: np.ndarray,
    mu: float,
    adhesion: float,
    cap: float,
) -> None:
    """Adhesive shear as each pad's friction coefficient: ``min(mu + A / (4 N), cap)`` (ContactParams)."""
    normals = np.empty(4)
    pad_normal_forces(sensordata, force_adr, plane_normal, normals)
    share = adhesion / 4.0
    for i in range(4):
        geom_friction[pad_geoms[i], 0] = min(mu + share / max(normals[i], 1e-6), cap)
