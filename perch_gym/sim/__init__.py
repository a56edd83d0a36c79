"""QuadSim: the MuJoCo model and data of one vehicle and its board, with named accessors.

Owns MjModel/MjData, the rotor/ESC state and the target board (a mocap body
posed by :meth:`QuadSim.set_plane`, so nothing is recompiled at reset). One
call of :meth:`QuadSim.step` advances one control period through the compiled
kernel (:mod:`perch_gym.sim.kernel`); contact classification and pad forces are in
:mod:`perch_gym.physics.contact`. Knows nothing of rewards.
"""

from __future__ import annotations

import logging
import math

import mujoco
import numpy as np

from perch_gym import control
from perch_gym.params import ASSETS_DIR, VEHICLE_BODY, VehicleParams
from perch_gym.physics import contact
from perch_gym.physics import power as power_model
from perch_gym.physics.contact import ContactState
from perch_gym.sim import kernel
from perch_gym.sim.frames import plane_quaternion, plane_rotation
from perch_gym.util.jit import mujoco_handles

SCENE_PATH = ASSETS_DIR / "scene.xml"
BOARD = "board"  # body and geom name of the target board in scene.xml
START_HEIGHT_M = 1.0  # m, nominal start height above the floor (where the board allows)
MIN_START_HEIGHT_M = 0.3  # m, lowest allowed start (with its noise) above the floor
# m, least height of the board's lowest edge above the floor: guards on a ground board
# a few millimetres above the floor touch both, and a pad on the floor is a crash.
BOARD_FLOOR_CLEARANCE_M = 0.01


logger = logging.getLogger(__name__)


def _quiet_mujoco_log() -> None:
    """Stop MuJoCo writing MUJOCO_LOG.TXT into the user's folder and printing to the console.

    Its warnings reach this module's ``logging`` logger instead (QuadSim.step
    reads the data's warning counters).
    """
    config = mujoco.MjLogConfig.get()
    config.logto_file = False
    config.logto_console = False
    config.set()


_quiet_mujoco_log()


def log_divergence(data: mujoco.MjData) -> None:
    """Report a diverged simulation on this module's logger, with MuJoCo's warnings."""
    names = [
        mujoco.mjtWarning(int(w)).name for w in kernel.INSTABILITY_WARNINGS if data.warning.number[w] > 0
    ]
    logger.warning(
        "MuJoCo: simulation unstable at t = %.3f s (%s)", data.time, ", ".join(names) or "runaway state"
    )


def compute_n_substeps(control_dt: float, physics_dt: float) -> int:
    """Whole number of physics steps per control step; raise if not a multiple."""
    if not (physics_dt > 0 and math.isfinite(physics_dt) and physics_dt <= 0.01):
        raise ValueError(f"physics_dt must be in (0, 0.01] s, got {physics_dt!r}")
    if not (math.isfinite(control_dt) and physics_dt <= control_dt <= 0.1):
        raise ValueError(f"control_dt must be in [physics_dt, 0.1] s, got {control_dt!r}")
    n = round(control_dt / physics_dt)
    if abs(n * physics_dt - control_dt) > 1e-9 * control_dt:
        raise ValueError(f"control_dt ({control_dt}) must be a whole multiple of physics_dt ({physics_dt})")
    return n


class QuadSim:
    """The quadrotor and the target board in MuJoCo, with rotor/ESC, proximity, power, drag.

    Args:
        params: vehicle parameters (defaults: ``perch_gym.params``).
        physics_dt: physics step, s.
        control_dt: control period, s; a whole multiple of ``physics_dt``.
        ceiling_effect, ground_effect: switch the proximity effects.
        mass_kg: total vehicle mass; masses and inertias of the compiled model
            are scaled from the MJCF's nominal values (None = nominal).
        gains: inner-loop gains.

    """

    def __init__(
        self,
        params: VehicleParams | None = None,
        *,
        physics_dt: float = 0.002,
        control_dt: float = 0.01,
        ceiling_effect: bool = True,
        ground_effect: bool = True,
        mass_kg: float | None = None,
        gains: control.ControllerGains | None = None,
    ) -> None:
        self.n_substeps = compute_n_substeps(control_dt, physics_dt)
        self.physics_dt, self.control_dt = physics_dt, control_dt
        self.ceiling_effect, self.ground_effect = bool(ceiling_effect), bool(ground_effect)
        self.gains = gains or control.ControllerGains()
        self.model = mujoco.MjModel.from_xml_path(str(SCENE_PATH))
        self.model.opt.timestep = physics_dt
        self.data = mujoco.MjData(self.model)
        self._lookup_names()
        # The model indices the kernel reads (kernel.model_layout): fixed for the scene.
        sensors = (self._range_up, self._range_down, self._contact_adr, self._force_adr)
        self.kernel_layout = kernel.model_layout(self.n_substeps, self.body_id, *sensors, self.pad_geom_ids)
        self._nominal_mass = float(self.model.body_mass[self.body_id])  # as compiled from the MJCF
        self._nominal_inertia = self.model.body_inertia[self.body_id].copy()
        self.rotor_state = np.zeros((2, 4))  # [speed rad/s; reversal time left s]
        self._status = np.zeros(kernel.STATUS_SIZE)  # contact and warning state between steps
        self._out = np.zeros(kernel.OUT_SIZE)
        self._action = np.zeros(4)
        self._wind = np.zeros(3)
        self.plane_rot = np.eye(3)
        self.plane_centre = np.zeros(3)
        self.incline_deg = 0.0
        self.energy_j = 0.0
        self.set_params(params or VehicleParams(), mass_kg=mass_kg)

    # ----------------------------------------------------------------- set-up
    def _lookup_names(self) -> None:
        m = self.model

        def ids(kind: mujoco.mjtObj, names: list[str]) -> np.ndarray:
            found = [mujoco.mj_name2id(m, kind, n) for n in names]
            missing = [n for n, i in zip(names, found) if i < 0]
            if missing:
                raise RuntimeError(f"model lacks {kind.name} {missing}")
            return np.array(found)

        obj = mujoco.mjtObj
        self.body_id = int(ids(obj.mjOBJ_BODY, [VEHICLE_BODY])[0])
        self.board_body_id = int(ids(obj.mjOBJ_BODY, [BOARD])[0])
        self.board_mocap_id = int(m.body_mocapid[self.board_body_id])
        self.board_geom_id = int(ids(obj.mjOBJ_GEOM, [BOARD])[0])
        self.board_half_size_m = float(m.geom_size[self.board_geom_id, :2].max())  # 0.6: 1.2 m boards
        self.pad_geom_ids = ids(obj.mjOBJ_GEOM, [f"guard{i}" for i in range(4)])
        self.rotor_site_ids = ids(obj.mjOBJ_SITE, [f"rotor{i}" for i in range(4)])
        up = ids(obj.mjOBJ_SENSOR, [f"range{i}_up" for i in range(4)])
        down = ids(obj.mjOBJ_SENSOR, [f"range{i}_down" for i in range(4)])
        self._range_up, self._range_down = int(m.sensor_adr[up[0]]), int(m.sensor_adr[down[0]])
        if not (np.all(np.diff(m.sensor_adr[up]) == 1) and np.all(np.diff(m.sensor_adr[down]) == 1)):
            raise RuntimeError("rangefinders must be declared in rotor order")
        thrust_ids = ids(obj.mjOBJ_ACTUATOR, [f"thrust{i}" for i in range(4)])
        spin_ids = ids(obj.mjOBJ_ACTUATOR, [f"spin{i}" for i in range(4)])
        if not (np.array_equal(thrust_ids, np.arange(4)) and np.array_equal(spin_ids, np.arange(4, 8))):
            raise RuntimeError("actuators must be thrust0..3 then spin0..3")
        self.yaw_sign = m.actuator_gear[spin_ids, 5].copy()
        # Geoms that may touch nothing but the board (every other one crashes).
        self.vehicle_geom = m.geom_bodyid == self.body_id
        self.is_pad = np.zeros(m.ngeom, dtype=bool)
        self.is_pad[self.pad_geom_ids] = True
        self.pad_index = np.full(m.ngeom, -1)
        self.pad_index[self.pad_geom_ids] = np.arange(4)
        # Heights above the centre of mass along body +z, read from the MJCF.
        self._nominal_pad_z = m.geom_pos[self.pad_geom_ids, 2].copy()  # as built in the MJCF
        self.rotor_height_m = float(m.site_pos[self.rotor_site_ids, 2].mean() - m.body_ipos[self.body_id, 2])
        self._read_pad_height()
        # Radius of the ball around the centre of mass that holds every colliding vehicle geom.
        colliding = self.vehicle_geom & ((m.geom_contype | m.geom_conaffinity) > 0)
        offsets = m.geom_pos[colliding] - m.body_ipos[self.body_id]
        reach = np.linalg.norm(offsets, axis=1) + m.geom_rbound[colliding]
        self.vehicle_radius_m = float(reach.max())
        # Each colliding geom as (radial offset, offset along body +z, bounding radius), for reach_along.
        self._geom_extent = np.column_stack(
            (np.linalg.norm(offsets[:, :2], axis=1), offsets[:, 2], m.geom_rbound[colliding])
        )
        # Contact sensors (scene.xml): pad i on the board, pad i on anything, vehicle on anything.
        contact_ids = ids(obj.mjOBJ_SENSOR, list(contact.CONTACT_SENSORS))
        self._contact_adr = int(m.sensor_adr[contact_ids[0]])
        if not np.array_equal(
            m.sensor_adr[contact_ids], self._contact_adr + np.arange(len(contact.CONTACT_SENSORS))
        ):
            raise RuntimeError(
                "contact sensors must be declared in the order pad*_board, pad*_any, vehicle_any, duct*_board"
            )
        force_ids = ids(obj.mjOBJ_SENSOR, list(contact.FORCE_SENSORS))
        self._force_adr = int(m.sensor_adr[force_ids[0]])
        if not np.array_equal(m.sensor_adr[force_ids], self._force_adr + 3 * np.arange(4)):
            raise RuntimeError("pad force sensors must be declared in pad order, 3 values each")

    def _read_pad_height(self) -> None:
        """Guard contact surface above the centre of mass and the guard gap h_g, from the compiled model."""
        m = self.model
        pad_tops = m.geom_pos[self.pad_geom_ids, 2] + m.geom_size[self.pad_geom_ids, 2]
        self.pad_height_m = float(pad_tops.max() - m.body_ipos[self.body_id, 2])  # guard contact surface
        self.guard_gap_m = self.pad_height_m - self.rotor_height_m  # rotor disks to the pad surface

    def _place_pads(self, guard_gap_m: float | None) -> None:
        """Pads as built (None) or with their contact surface ``guard_gap_m`` above the rotor disks."""
        m = self.model
        if guard_gap_m is None:
            m.geom_pos[self.pad_geom_ids, 2] = self._nominal_pad_z
        else:
            top = m.body_ipos[self.body_id, 2] + self.rotor_height_m + guard_gap_m
            m.geom_pos[self.pad_geom_ids, 2] = top - m.geom_size[self.pad_geom_ids, 2]
        self._read_pad_height()

    def set_params(
        self, params: VehicleParams, *, mass_kg: float | None = None, inertia_scale: float = 1.0
    ) -> None:
        """Apply vehicle parameters (and a mass/inertia change, a guard gap) to the compiled model."""
        self.params = params
        m = self.model
        self._place_pads(params.contact.guard_gap_m)
        mass = self._nominal_mass if mass_kg is None else float(mass_kg)
        m.body_mass[self.body_id] = mass
        m.body_inertia[self.body_id] = self._nominal_inertia * (mass / self._nominal_mass) * inertia_scale
        m.geom_friction[self.pad_geom_ids, 0] = params.contact.pad_friction
        mujoco.mj_setConst(m, self.data)
        self.mass_kg = mass
        self.inertia = m.body_inertia[self.body_id].copy()
        rotor = params.rotor
        self.efficiency = params.power.efficiency or power_model.calibrated_efficiency(
            rotor, params.power, self._nominal_mass
        )
        self.hover_power_w = power_model.hover_power(rotor, params.power, mass, self.efficiency)
        site_xy = m.site_pos[self.rotor_site_ids, :2] - m.body_ipos[self.body_id, :2]
        self.mixer = control.mixer_matrix(site_xy, self.yaw_sign, rotor.torque_to_thrust)
        self._mixer_inv = np.linalg.inv(self.mixer)
        self._gains = self.gains.as_array()
        self._cfg = kernel.make_config(
            params,
            physics_dt=self.physics_dt,
            efficiency=self.efficiency,
            ceiling_effect=self.ceiling_effect,
            ground_effect=self.ground_effect,
            wind=self._wind,
        )

    def set_wind(self, wind_world: np.ndarray) -> None:
        """Wind velocity (m/s, world frame) for the drag model, held until set again."""
        self._wind = np.asarray(wind_world, dtype=np.float64).copy()
        self._cfg[0]["wind"] = self._wind

    def wind_m_s(self) -> np.ndarray:
        """The wind velocity the drag model uses now (m/s, world frame), a new (3,) array."""
        return self._wind.copy()

    def nominal_plane_centre(self, incline_deg: float, start_distance: float = 1.0) -> np.ndarray:
        """Board centre (world) for an incline: the start ``START_HEIGHT_M`` up where it can be.

        The start lies ``start_distance`` along the plane's -z from the centre;
        the centre is raised where needed so that the board's lowest edge
        clears the floor (then the start is higher than nominal).
        """
        a = math.radians(incline_deg)
        height = (
            max(START_HEIGHT_M + start_distance * math.cos(a), self.board_half_size_m * math.sin(a))
            + BOARD_FLOOR_CLEARANCE_M
        )
        return np.array([0.0, 0.0, height])

    def reach_along(self, angle_lo_rad: float, angle_hi_rad: float) -> float:
        """Farthest any colliding vehicle geom reaches from the centre of mass, m, along a direction.

        The direction makes an angle in [lo, hi] rad with body +z, at any
        azimuth. Each geom is bounded by its ball: radial offset r and offset
        along +z z reach ``r sin(a) + z cos(a) + rbound``, whose largest value
        over the interval is at an end or at ``a = atan2(r, z)``. Never more than
        :attr:`vehicle_radius_m`.
        """
        lo, hi = max(0.0, angle_lo_rad), min(math.pi, angle_hi_rad)
        radial, along_z, bound = self._geom_extent.T
        peak = np.arctan2(radial, along_z)
        angles = np.stack([np.full_like(peak, lo), np.full_like(peak, hi), np.clip(peak, lo, hi)])
        reach = radial * np.sin(angles) + along_z * np.cos(angles) + bound
        return float(min(reach.max(), self.vehicle_radius_m))

    def placement_clearances(
        self, incline_deg: float, start_distance: float, offset_z: float
    ) -> tuple[float, float]:
        """(start height, board's lowest edge height) above the floor, m, for a z offset of the board."""
        a = math.radians(incline_deg)
        centre_z = self.nominal_plane_centre(incline_deg, start_distance)[2] + offset_z
        return centre_z - start_distance * math.cos(a), centre_z - self.board_half_size_m * abs(math.sin(a))

    def set_plane(
        self,
        incline_deg: float,
        yaw_deg: float = 0.0,
        offset: np.ndarray | None = None,
        start_distance: float = 1.0,
    ) -> None:
        """Pose the target board: incline (0 ceiling .. 180 ground), yaw, world offset (m).

        ``start_distance`` is the start's distance from the board that the
        nominal placement (:meth:`nominal_plane_centre`) keeps above the floor.
        """
        self.incline_deg = float(incline_deg)
        self.plane_rot = plane_rotation(incline_deg, yaw_deg)
        self.plane_centre = self.nominal_plane_centre(incline_deg, start_distance) + (
            0.0 if offset is None else np.asarray(offset)
        )
        self.data.mocap_pos[self.board_mocap_id] = self.plane_centre
        self.data.mocap_quat[self.board_mocap_id] = plane_quaternion(self.plane_rot)

    def reset(
        self,
        position: np.ndarray,
        quat: np.ndarray,
        velocity: np.ndarray | None = None,
        body_rates: np.ndarray | None = None,
        rotor_speed: np.ndarray | float | None = None,
    ) -> None:
        """Place the vehicle (world frame; quaternion w, x, y, z) and its rotors.

        ``rotor_speed`` defaults to the free-air hover speed of this vehicle.
        """
        d = self.data
        mocap_pos, mocap_quat = d.mocap_pos.copy(), d.mocap_quat.copy()
        mujoco.mj_resetData(self.model, d)
        d.mocap_pos[:], d.mocap_quat[:] = mocap_pos, mocap_quat
        d.qpos[:3], d.qpos[3:7] = position, np.asarray(quat) / np.linalg.norm(quat)
        d.qvel[:3] = 0.0 if velocity is None else velocity
        d.qvel[3:6] = 0.0 if body_rates is None else body_rates
        if rotor_speed is None:
            rotor_speed = power_model.hover_speed(self.params.rotor, self.mass_kg)
        self.rotor_state[0] = rotor_speed
        self.rotor_state[1] = 0.0
        self.energy_j = 0.0
        self._status[kernel.STATUS_WARNINGS] = 0.0
        self.model.geom_friction[self.pad_geom_ids, 0] = self.params.contact.pad_friction
        self._out[:] = 0.0
        self._out[kernel.OUT_SLICES["gain"]] = 1.0
        self._out[kernel.OUT_POWER] = power_model.electrical_power(
            self.rotor_state[0],
            self.params.rotor.torque_coeff,
            self.efficiency,
            self.params.power.avionics_power_w,
            self.params.power.no_load_power_w,
        )
        mujoco.mj_forward(self.model, d)
        pads = self._out[kernel.OUT_SLICES["pads"]]
        elsewhere, body, duct_on_board = contact.classify_contacts(d.sensordata, self._contact_adr, pads)
        self._out[kernel.OUT_PAD_ELSEWHERE], self._out[kernel.OUT_BODY_CONTACT] = (
            float(elsewhere),
            float(body),
        )
        self._status[kernel.STATUS_TOUCHING] = float(pads.any() or duct_on_board)

    # ------------------------------------------------------------------- step
    def step(self, action: np.ndarray, action_type: int) -> bool:
        """Advance one control period under ``action`` (in [-1, 1]^4, already clipped).

        Args:
            action: rates/attitude/motors action (see ``control.inner_loop``).
            action_type: ``control.ACTION_RATES``, ``ACTION_ATTITUDE`` or ``ACTION_MOTORS``.

        Returns:
            True if the simulation diverged (non-finite or runaway state, or a
            MuJoCo instability warning); the state is then not to be trusted.

        """
        d = self.data
        self._action[:] = action
        # Handles and views are taken afresh each step: a copied or unpickled env has its own MjData.
        kernel.control_step(
            mujoco_handles(self.model, d),
            self.kernel_layout,
            kernel.data_buffers(self.model, d),
            self.kernel_constants(),
            self.kernel_state(),
            action_type,
            self._action,
            self.plane_rot,
            self._out,
        )
        self.energy_j += self._out[kernel.OUT_ENERGY]
        diverged = bool(self._out[kernel.OUT_ERROR])
        if diverged:
            log_divergence(d)
        return diverged

    # -------------------------------------------------------------- accessors
    @property
    def nominal_mass_kg(self) -> float:
        """Vehicle mass as compiled from the MJCF, kg (before any ``mass_kg`` override)."""
        return self._nominal_mass

    @property
    def time_s(self) -> float:
        """Simulated time since reset, s."""
        return float(self.data.time)

    def thrust_n(self) -> np.ndarray:
        """Signed rotor thrusts (N) applied in the last physics step."""
        return self._out[kernel.OUT_SLICES["thrust"]].copy()

    def proximity_gain(self) -> np.ndarray:
        """Thrust gains from ceiling/ground effect in the last physics step."""
        return self._out[kernel.OUT_SLICES["gain"]].copy()

    def motor_commands(self) -> np.ndarray:
        """Motor commands in [-1, 1] of the last physics step."""
        return self._out[kernel.OUT_SLICES["command"]].copy()

    def rotor_speed(self) -> np.ndarray:
        """Signed rotor speeds, rad/s."""
        return self.rotor_state[0].copy()

    def step_energy_j(self) -> float:
        """Electrical energy drawn during the last control step, J."""
        return float(self._out[kernel.OUT_ENERGY])

    def power_w(self) -> float:
        """Electrical power of the last physics step, W."""
        return float(self._out[kernel.OUT_POWER])

    def rotor_positions(self) -> np.ndarray:
        """World positions of the four rotor disk centres, (4, 3) m."""
        return self.data.site_xpos[self.rotor_site_ids].copy()

    def rotor_ranges(self) -> tuple[np.ndarray, np.ndarray]:
        """Distances (m) from each rotor disk to the nearest surface along body +z and -z (-1: none)."""
        s = self.data.sensordata
        return s[self._range_up : self._range_up + 4].copy(), s[
            self._range_down : self._range_down + 4
        ].copy()

    def body_rotation(self) -> np.ndarray:
        """World-from-body rotation matrix (3, 3)."""
        return self.data.xmat[self.body_id].reshape(3, 3).copy()

    def plane_frame_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(position, velocity, plane-from-body rotation, body rates) in the plane frame."""
        state, at = self.plane_state_vector(), kernel.STATE_SLICES
        return (
            state[at["position"]],
            state[at["velocity"]],
            state[at["rotation"]].reshape(3, 3),
            state[at["body_rates"]],
        )

    def kernel_constants(self) -> tuple:
        """The vehicle's constants for the kernel (:func:`~perch_gym.sim.kernel.vehicle_constants`)."""
        return kernel.vehicle_constants(self._cfg, self._gains, self.inertia, self._mixer_inv)

    def kernel_state(self) -> tuple:
        """What the kernel carries between control steps (:func:`~perch_gym.sim.kernel.vehicle_state`)."""
        return kernel.vehicle_state(self.rotor_state, self._status)

    def plane_state_vector(self) -> np.ndarray:
        """The plane-frame state as one new (18,) array: position, velocity, rotation (row-major), rates."""
        d = self.data
        state = np.empty(kernel.STATE_SIZE)
        kernel.plane_state(d.qpos, d.qvel, d.xmat[self.body_id], self.plane_rot, self.plane_centre, state)
        return state

    def contacts(self) -> ContactState:
        """What the vehicle touched during the last control step (see :class:`ContactState`)."""
        out = self._out
        return ContactState(
            pads_on_board=out[kernel.OUT_SLICES["pads"]] > 0.5,
            pad_elsewhere=bool(out[kernel.OUT_PAD_ELSEWHERE] > 0.5),
            body_contact=bool(out[kernel.OUT_BODY_CONTACT] > 0.5),
            impact_speed_m_s=float(out[kernel.OUT_IMPACT]),
        )

    def pad_normal_forces(self) -> np.ndarray:
        """Normal force (N) of each guard pad on the board, (4,)."""
        forces = np.empty(4)
        contact.pad_normal_forces(self.data.sensordata, self._force_adr, self.plane_rot[:, 2].copy(), forces)
        return forces

    def board_normal_force(self) -> float:
        """Total normal force (N) of the pads on the board."""
        return float(self.pad_normal_forces().sum())
