"""Bidirectional (3D-mode) rotor with its ESC.

State per rotor: signed speed ``omega`` (rad/s; > 0 pushes along body +z) and
the time left in a reversal (s). A command asks for a speed through a
thrust-linear map with a deadband; the speed follows a first-order lag. A
change of rotation direction first brakes the rotor to a stop over the
reversal dead time (no reversed thrust meanwhile), then spins it up the other
way — why the paper keeps all four thrusts in one direction at a time.
"""

from __future__ import annotations

import math

from perch_gym._jit import jit


@jit
def target_speed(command: float, max_speed: float, deadband: float) -> float:
    """Speed (rad/s, signed) that the ESC aims for at ``command`` in [-1, 1].

    Thrust-linear: free-air thrust at the target is ``command * max thrust``
    (forward; times the reverse ratio backward). Inside the deadband the motor
    stops; commands beyond +-1 are clipped.
    """
    magnitude = min(abs(command), 1.0)
    if magnitude < deadband:
        return 0.0
    return math.copysign(max_speed * math.sqrt(magnitude), command)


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
