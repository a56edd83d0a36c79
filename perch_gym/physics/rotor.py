"""Bidirectional (3D-mode) rotor with its ESC.

State per rotor: signed speed ``omega`` (rad/s; > 0 pushes along body +z) and
the time left in a reversal (s). A command (the ESC "throttle") asks for a
speed through the ESC curve, a blend of linear and quadratic in the command
(PX4's ``THR_MDL_FAC``), with a deadband; the speed follows a first-order lag. A
change of rotation direction first brakes the rotor to a stop over the
reversal dead time (no reversed thrust meanwhile), then spins it up the other
way — why the paper keeps all four thrusts in one direction at a time.
"""

from __future__ import annotations

import math

from perch_gym.util.jit import jit


@jit
def thrust_fraction(command: float, curve: float) -> float:
    """Free-air thrust, as a fraction of the maximum, at ESC command magnitude ``command`` in [0, 1].

    PX4's thrust model (``THR_MDL_FAC``, src/modules/sensors/motor_params.c):
    ``thrust = (1 - k) u + k u^2`` with ``k = curve`` in [0, 1]; 0 is
    thrust-linear, 1 quadratic (speed linear in the command).
    """
    return (1.0 - curve) * command + curve * command * command


@jit
def command_for_fraction(fraction: float, curve: float) -> float:
    """Inverse of :func:`thrust_fraction`: the command magnitude giving thrust ``fraction`` in [0, 1].

    ``u = 2 f / ((1 - k) + sqrt((1 - k)^2 + 4 k f))``, the root of
    ``k u^2 + (1 - k) u - f = 0`` written so that ``k = 0`` needs no special case
    (PX4's mixer inverts the curve the same way).
    """
    if fraction <= 0.0:
        return 0.0
    linear = 1.0 - curve
    return 2.0 * fraction / (linear + math.sqrt(linear * linear + 4.0 * curve * fraction))


@jit
def target_speed(command: float, max_speed: float, deadband: float, curve: float) -> float:
    """Speed (rad/s, signed) that the ESC aims for at ``command`` in [-1, 1].

    Free-air thrust at the target is ``thrust_fraction(|command|) * max thrust``
    (forward; times the reverse ratio backward). Inside the deadband the motor
    stops; commands beyond +-1 are clipped.
    """
    magnitude = min(abs(command), 1.0)
    if magnitude < deadband:
        return 0.0
    return math.copysign(max_speed * math.sqrt(thrust_fraction(magnitude, curve)), command)


@jit
def step_speed(
    omega: float,
    reversal_left: float,
    target: float,
    dt: float,
    lag_decay: float,
    dead_time: float,
    stopped_speed: float,
) -> tuple[float, float]:
    """Advance one rotor by ``dt``; return (new speed, reversal time left).

    Args:
        omega: signed speed now, rad/s.
        reversal_left: time left braking through zero, s (0 when not reversing).
        target: signed speed asked for, rad/s.
        dt: time step, s.
        lag_decay: ``exp(-dt / tau)`` of the first-order lag.
        dead_time: reversal dead time, s.
        stopped_speed: below this |omega| (rad/s) a rotor counts as stopped and
            may start either way without a dead time.

    """
    if reversal_left <= 0.0 and target * omega < 0.0 and abs(omega) > stopped_speed:
        reversal_left = dead_time  # a new reversal starts braking now
    if reversal_left > 0.0:
        # Braking linearly to zero over what is left of the dead time.
        if reversal_left <= dt * (1.0 + 1e-9):
            return 0.0, 0.0
        return omega * (1.0 - dt / reversal_left), reversal_left - dt
    return target + (omega - target) * lag_decay, 0.0


@jit
def thrust(omega: float, thrust_coeff: float, reverse_ratio: float, gain: float) -> float:
    """Signed thrust (N) along body +z: ``k_f w|w| * gain``, scaled backward."""
    force = thrust_coeff * omega * abs(omega) * gain
    return force * reverse_ratio if omega < 0.0 else force


@jit
def reaction_torque(omega: float, torque_coeff: float) -> float:
    """Aerodynamic drag torque magnitude with sign of spin, ``k_m w|w|`` (N m)."""
    return torque_coeff * omega * abs(omega)
