"""The compiled control-step kernel: one control period of vehicle physics inside MuJoCo's step.

For each physics step of a control period: ``mj_step1`` (kinematics, contacts,
rotor-axis rangefinders), contact classification, the inner control loop, ESC
and rotor lag, proximity gains, thrust and yaw torque into the actuators, drag
into ``xfrc_applied``, electrical power, then ``mj_step2``. The vehicle's
constants arrive as one structured record (:data:`KERNEL_CONFIG`), the results
as one flat array laid out by :data:`OUT_SLICES`. Plain functions of arrays,
so that a batched env can call them per vehicle; :class:`perch_gym.sim.QuadSim`
owns the arrays for one vehicle.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from perch_gym import control
from perch_gym.params import VehicleParams
from perch_gym.physics import power as power_model
from perch_gym.physics.contact import classify_contacts, set_adhesive_friction
from perch_gym.physics.proximity import rotor_gain
from perch_gym.physics.rotor import reaction_torque, step_speed, target_speed, thrust
from perch_gym.physics.wind import drag_force
from perch_gym.util.jit import jit, mj_step1, mj_step2, records

# The vehicle constants the kernel reads, one record per vehicle.
KERNEL_CONFIG = np.dtype(
    [
        ("thrust_coeff", "f8"),  # k_f, N s^2
        ("torque_coeff", "f8"),  # k_m, N m s^2
        ("max_speed", "f8"),  # rad/s
        ("lag_decay", "f8"),  # exp(-physics_dt / motor time constant)
        ("deadband", "f8"),  # |command| below this stops the motor
        ("dead_time", "f8"),  # s, reversal dead time
        ("reverse_ratio", "f8"),  # reverse / forward max thrust
        ("stopped_speed", "f8"),  # rad/s, below this a reversal needs no dead time
        ("prop_radius", "f8"),  # m
        ("ceiling_a0", "f8"),
        ("ceiling_min_ratio", "f8"),
        ("ground_min_ratio", "f8"),
        ("max_ratio", "f8"),
        ("taper_ratio", "f8"),  # h/R where the proximity gains start to taper to 1 at max_ratio
        ("ceiling_on", "?"),
        ("ground_on", "?"),
        ("half_rho_cda", "f8"),  # 1/2 rho Cd A, kg/m
        ("wind", "f8", (3,)),  # m/s, world frame
        ("efficiency", "f8"),  # drivetrain
        ("avionics_w", "f8"),
        ("no_load_w", "f8"),  # W, each driven motor's no-load loss
        ("thrust_curve", "f8"),  # ESC curve THR_MDL_FAC: thrust = (1 - k) u + k u^2
        ("max_thrust", "f8"),  # N, one rotor, forward
        ("physics_dt", "f8"),  # s
        ("pad_friction", "f8"),  # Coulomb mu of the pads
        ("pad_adhesion", "f8"),  # N, adhesive shear over four pads (0: plain Coulomb)
        ("pad_friction_cap", "f8"),  # upper bound of the effective mu
    ]
)


def layout(fields: tuple[tuple[str, int], ...]) -> dict[str, slice]:
    """Consecutive slices of a flat array for ``(name, size)`` fields."""
    slices, start = {}, 0
    for name, size in fields:
        slices[name] = slice(start, start + size)
        start += size
    return slices


# What one control step reports, per vehicle (all float64).
OUT_FIELDS: tuple[tuple[str, int], ...] = (
    ("thrust", 4),  # N, signed, last physics step
    ("gain", 4),  # proximity gains, last physics step
    ("command", 4),  # motor commands in [-1, 1], last physics step
    ("power", 1),  # W, electrical, last physics step
    ("energy", 1),  # J over the control step
    ("error", 1),  # 1 if the state diverged
    ("pads", 4),  # 1 per pad on the board at the last physics step
    ("pad_elsewhere", 1),  # 1 if a pad touched anything but the board at any physics step
    ("body_contact", 1),  # 1 if another vehicle geom touched anything at any physics step
    ("impact", 1),  # m/s, largest normal speed just before the guards first touched the board
)
OUT_SLICES = layout(OUT_FIELDS)
OUT_SIZE = sum(size for _, size in OUT_FIELDS)
# Start indices as plain ints: compiled code reads them as constants.
OUT_THRUST = OUT_SLICES["thrust"].start
OUT_GAIN = OUT_SLICES["gain"].start
OUT_COMMAND = OUT_SLICES["command"].start
OUT_POWER = OUT_SLICES["power"].start
OUT_ENERGY = OUT_SLICES["energy"].start
OUT_ERROR = OUT_SLICES["error"].start
OUT_PADS = OUT_SLICES["pads"].start
OUT_PAD_ELSEWHERE = OUT_SLICES["pad_elsewhere"].start
OUT_BODY_CONTACT = OUT_SLICES["body_contact"].start
OUT_IMPACT = OUT_SLICES["impact"].start

# What the kernel carries from one control step to the next, per vehicle.
STATUS_TOUCHING = 0  # 1 if a guard (pad or duct rim) touched the board at the last physics step
STATUS_WARNINGS = 1  # MuJoCo instability warnings counted so far (BADQACC, BADQVEL, BADQPOS)
STATUS_SIZE = 2
# MuJoCo warnings that mean the state can no longer be trusted.
INSTABILITY_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQPOS,
)
_BADQACC, _BADQVEL, _BADQPOS = (int(w) for w in INSTABILITY_WARNINGS)

# The plane-frame state (:func:`plane_state`).
STATE_FIELDS: tuple[tuple[str, int], ...] = (
    ("position", 3),  # m, centre of mass from the plane centre
    ("velocity", 3),  # m/s
    ("rotation", 9),  # plane-from-body rotation, row-major
    ("body_rates", 3),  # rad/s, body frame
)
STATE_SLICES = layout(STATE_FIELDS)
STATE_SIZE = sum(size for _, size in STATE_FIELDS)
STATE_POSITION = STATE_SLICES["position"].start
STATE_VELOCITY = STATE_SLICES["velocity"].start
STATE_ROTATION = STATE_SLICES["rotation"].start
STATE_RATES = STATE_SLICES["body_rates"].start
# rotation[2, 2]: cosine of the angle between body +z and plane +z.
STATE_COS_TILT = STATE_ROTATION + 8


def make_config(
    params: VehicleParams,
    *,
    physics_dt: float,
    efficiency: float,
    ceiling_effect: bool,
    ground_effect: bool,
    wind: np.ndarray,
) -> np.ndarray:
    """The (1,)-shaped :data:`KERNEL_CONFIG` record array of one vehicle (see ``_jit.records``)."""
    r, p, d = params.rotor, params.proximity, params.drag
    cfg = records(1, KERNEL_CONFIG)
    c = cfg[0]
    c["thrust_coeff"], c["torque_coeff"], c["max_speed"] = r.thrust_coeff, r.torque_coeff, r.max_speed_rad_s
    c["lag_decay"] = math.exp(-physics_dt / r.motor_time_constant_s)
    c["deadband"], c["dead_time"], c["reverse_ratio"] = (
        r.deadband,
        r.reversal_dead_time_s,
        r.reverse_thrust_ratio,
    )
    c["stopped_speed"] = r.stopped_speed_ratio * r.max_speed_rad_s
    c["prop_radius"], c["ceiling_a0"] = r.prop_radius_m, p.ceiling_a0
    c["ceiling_min_ratio"], c["ground_min_ratio"], c["max_ratio"] = (
        p.ceiling_min_h_ratio,
        p.ground_min_h_ratio,
        p.max_h_ratio,
    )
    c["taper_ratio"] = p.taper_start_h_ratio
    c["ceiling_on"], c["ground_on"] = bool(ceiling_effect), bool(ground_effect)
    c["half_rho_cda"] = 0.5 * d.air_density * d.drag_area_m2
    c["wind"] = wind
    c["efficiency"], c["avionics_w"] = efficiency, params.power.avionics_power_w
    c["no_load_w"], c["thrust_curve"] = params.power.no_load_power_w, r.thrust_curve
    c["max_thrust"], c["physics_dt"] = r.max_thrust_n, physics_dt
    k = params.contact
    c["pad_friction"], c["pad_adhesion"], c["pad_friction_cap"] = (
        k.pad_friction,
        k.pad_adhesion_n,
        k.pad_friction_cap,
    )
    return cfg


# control_step's arguments, grouped by role into plain tuples. Each builder
# below is the one place its order is written (control_step unpacks in the
# same order). Plain tuples because numba dispatches them at about the cost of
# separate arguments, where named tuples cost some 15 us more per call
# (measured, 2026-12-16) -- a fifth of a control step.


def model_layout(n_substeps, body_id, range_up, range_down, contact_adr, force_adr, pad_geoms) -> tuple:
    """Where the kernel finds things in the model: the same for every vehicle of one scene."""
    return (n_substeps, body_id, range_up, range_down, contact_adr, force_adr, pad_geoms)


def data_buffers(model: mujoco.MjModel, data: mujoco.MjData) -> tuple:
    """Views into one vehicle's MjData (and the model's geom friction, which adhesion sets)."""
    return (
        data.xmat,
        data.qpos,
        data.qvel,
        data.sensordata,
        data.ctrl,
        data.xfrc_applied,
        model.geom_friction,
        data.warning.number,
    )


def vehicle_constants(config, gains, inertia, mixer_inv) -> tuple:
    """The vehicle's constants: its :data:`KERNEL_CONFIG` record (shape (1,)), gains, inertia, mixer."""
    return (config, gains, inertia, mixer_inv)


def vehicle_state(rotor_state, status) -> tuple:
    """What carries over between control steps: rotor speeds and reversal time left (2, 4), and ``status``."""
    return (rotor_state, status)


@jit
def buffers_row(stacked, i):
    """Vehicle ``i``'s :func:`data_buffers` from a tuple of per-vehicle lists (the batched env)."""
    xmat, qpos, qvel, sensordata, ctrl, xfrc_applied, geom_friction, warning_number = stacked
    views = (xmat[i], qpos[i], qvel[i], sensordata[i])
    return views + (ctrl[i], xfrc_applied[i], geom_friction[i], warning_number[i])


@jit
def constants_row(stacked, i):
    """Vehicle ``i``'s :func:`vehicle_constants` from stacked arrays (the batched env)."""
    config, gains, inertia, mixer_inv = stacked
    return (config[i : i + 1], gains[i], inertia[i], mixer_inv[i])


@jit
def state_row(stacked, i):
    """Vehicle ``i``'s :func:`vehicle_state` from stacked arrays (the batched env)."""
    rotor_state, status = stacked
    return (rotor_state[i], status[i])


@jit
def drive_rotors(cfg, commands, sensordata, range_up, range_down, rotor_state, ctrl, out):
    """One physics step of the four rotors: ESC and lag, proximity gains, thrust and torque into ``ctrl``.

    Returns the electrical power drawn, W (avionics included).
    """
    electrical = cfg.avionics_w
    for i in range(4):
        target = target_speed(commands[i], cfg.max_speed, cfg.deadband, cfg.thrust_curve)
        omega, left = step_speed(
            rotor_state[0, i],
            rotor_state[1, i],
            target,
            cfg.physics_dt,
            cfg.lag_decay,
            cfg.dead_time,
            cfg.stopped_speed,
        )
        rotor_state[0, i] = omega
        rotor_state[1, i] = left
        gain = rotor_gain(
            omega,
            sensordata[range_up + i],
            sensordata[range_down + i],
            cfg.prop_radius,
            cfg.ceiling_a0,
            cfg.ceiling_min_ratio,
            cfg.ground_min_ratio,
            cfg.max_ratio,
            cfg.taper_ratio,
            cfg.ceiling_on,
            cfg.ground_on,
        )
        ctrl[i] = thrust(omega, cfg.thrust_coeff, cfg.reverse_ratio, gain)
        ctrl[4 + i] = reaction_torque(omega, cfg.torque_coeff)
        out[OUT_THRUST + i] = ctrl[i]
        out[OUT_GAIN + i] = gain
        out[OUT_COMMAND + i] = commands[i]
        electrical += power_model.shaft_power(omega, cfg.torque_coeff) / cfg.efficiency
        if target != 0.0:  # the ESC drives this motor: its no-load loss
            electrical += cfg.no_load_w
    return electrical


@jit
def control_step(handles, layout, buffers, constants, state, action_type, action, plane_rot, out):
    """Advance one control period (``n_substeps`` physics steps) with the vehicle physics in the loop.

    ``handles`` are :func:`perch_gym.util.jit.mujoco_handles`; ``layout``,
    ``buffers``, ``constants`` and ``state`` the tuples built by
    :func:`model_layout`, :func:`data_buffers`, :func:`vehicle_constants` and
    :func:`vehicle_state`; ``action_type`` a ``control.ACTION_*`` index;
    ``out`` receives :data:`OUT_FIELDS`. ``state``'s ``status``
    (:data:`STATUS_SIZE`) carries contact and warning state from one call to
    the next. A step that diverges (non-finite or runaway state, or a new
    MuJoCo instability warning) sets the ``error`` output. With adhesion on,
    the pads' friction (``geom_friction`` rows ``pad_geoms``) is set from
    their last normal forces at the end.
    """
    m_ptr, d_ptr = handles
    n_substeps, body_id, range_up, range_down, contact_adr, force_adr, pad_geoms = layout
    xmat, qpos, qvel, sensordata, ctrl, xfrc_applied, geom_friction, warning_number = buffers
    config, gains, inertia, mixer_inv = constants
    rotor_state, status = state
    cfg = config[0]
    commands = np.empty(4)
    energy = 0.0
    electrical = cfg.avionics_w
    body_rot, body_force = xmat[body_id], xfrc_applied[body_id]
    pads = out[OUT_PADS : OUT_PADS + 4]
    out[OUT_ERROR] = 0.0
    out[OUT_PAD_ELSEWHERE] = 0.0
    out[OUT_BODY_CONTACT] = 0.0
    out[OUT_IMPACT] = 0.0
    for _ in range(n_substeps):
        mj_step1(m_ptr, d_ptr)
        # Contacts of this step's start state, and the normal speed before
        # this step's contact forces act on it.
        normal_speed = plane_rot[0, 2] * qvel[0] + plane_rot[1, 2] * qvel[1] + plane_rot[2, 2] * qvel[2]
        elsewhere, body, duct_on_board = classify_contacts(sensordata, contact_adr, pads)
        if elsewhere:
            out[OUT_PAD_ELSEWHERE] = 1.0
        if body:
            out[OUT_BODY_CONTACT] = 1.0
        now_touching = duct_on_board or pads[0] + pads[1] + pads[2] + pads[3] > 0.0
        if now_touching and status[STATUS_TOUCHING] == 0.0:
            out[OUT_IMPACT] = max(out[OUT_IMPACT], normal_speed)
        status[STATUS_TOUCHING] = 1.0 if now_touching else 0.0
        control.inner_loop(
            action_type,
            action,
            body_rot,
            qvel[3:6],
            plane_rot,
            gains,
            inertia,
            mixer_inv,
            cfg.max_thrust,
            cfg.reverse_ratio,
            cfg.deadband,
            cfg.thrust_curve,
            commands,
        )
        electrical = drive_rotors(cfg, commands, sensordata, range_up, range_down, rotor_state, ctrl, out)
        drag_force(qvel[0:3], cfg.wind, cfg.half_rho_cda, body_force)
        mj_step2(m_ptr, d_ptr)
        energy += electrical * cfg.physics_dt
        if not (np.all(np.isfinite(qpos)) and np.all(np.abs(qvel) < 1e4)):
            out[OUT_ERROR] = 1.0
            break
    out[OUT_POWER] = electrical
    out[OUT_ENERGY] = energy
    warnings = float(warning_number[_BADQACC] + warning_number[_BADQVEL] + warning_number[_BADQPOS])
    if warnings != status[STATUS_WARNINGS]:
        out[OUT_ERROR] = 1.0
    status[STATUS_WARNINGS] = warnings
    if cfg.pad_adhesion > 0.0:
        set_adhesive_friction(
            sensordata,
            force_adr,
            plane_rot[:, 2],
            pad_geoms,
            geom_friction,
            cfg.pad_friction,
            cfg.pad_adhesion,
            cfg.pad_friction_cap,
        )


@jit
def plane_state(qpos, qvel, body_rot, plane_rot, centre, out):
    """Write the plane-frame state (layout :data:`STATE_SLICES`) into ``out``."""
    for i in range(3):
        p = 0.0
        v = 0.0
        for k in range(3):
            p += plane_rot[k, i] * (qpos[k] - centre[k])
            v += plane_rot[k, i] * qvel[k]
        out[STATE_POSITION + i] = p
        out[STATE_VELOCITY + i] = v
        for j in range(3):
            r = 0.0
            for k in range(3):
                r += plane_rot[k, i] * body_rot[3 * k + j]
            out[STATE_ROTATION + 3 * i + j] = r
        out[STATE_RATES + i] = qvel[3 + i]
