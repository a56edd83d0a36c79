"""Vehicle parameters that the MJCF cannot hold, each with unit and source.

Geometry, masses and inertia live in ``envs_assets/quadrotor.xml`` and are read
back from the compiled model (see :func:`nominal_mass_kg`). Everything else —
rotor and ESC constants, proximity-effect coefficients, the power model, drag
and pad friction — lives here, once. "Paper" is Zou et al., "Perch a quadrotor
on planes by the ceiling effect" (HKU). Values marked
*estimate* are ours, meant to be calibrated against measurements.

Field names are unique across the dataclasses so that ``vehicle={"name": v}``
overrides can be resolved by name alone (:func:`apply_overrides`).
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from perch_gym.util.validation import check_real

GRAVITY = 9.81  # m/s^2, world -z
AIR_DENSITY = 1.225  # kg/m^3, ISA sea level

_PACKAGE_DIR = Path(__file__).resolve().parent


def package_folder(*parts: str) -> Path:
    """A top-level folder of the checkout (``envs_assets``, ``train/policies``) wherever it is installed.

    A wheel puts it inside the package (``perch_gym/envs_assets``); a checkout,
    and so an editable install, keeps it beside the package.
    """
    inside = _PACKAGE_DIR.joinpath(*parts)
    return inside if inside.is_dir() else _PACKAGE_DIR.parent.joinpath(*parts)


ASSETS_DIR = package_folder("envs_assets")
VEHICLE_BODY = "quadrotor"


@dataclass(frozen=True)
class RotorParams:
    """Bidirectional (3D-mode) rotor and ESC.

    Thrust ``T = k_f * w * |w| * gain`` along body +z for w > 0 and -z for w < 0;
    yaw reaction torque ``k_m * w * |w|``. A command u in [-1, 1] (the ESC
    "throttle", the paper's throttle) asks for the speed whose free-air thrust
    is ``((1 - k) |u| + k u^2) * max_thrust`` (PX4's THR_MDL_FAC = k); inside
    the 3D deadband the motor stops. ``control.allocate`` inverts the curve, so
    the ``rates``/``attitude`` collective stays a thrust fraction.
    """

    thrust_coeff: float = 6.9e-7  # N s^2; estimate: hover ~2,000 rad/s for 1.131 kg
    # m, k_m / k_f = C_P D / (2 pi C_T); estimate: static C_P / C_T ~ 0.5-0.6 for 5-in props gives
    # 0.010-0.013 m. (Was 0.016: with the motors' no-load loss that made the hover anchor need
    # a drivetrain efficiency ~1.0; see docs/physics.md, "Power".)
    torque_to_thrust: float = 0.0125
    max_speed_rad_s: float = 3170.0  # rad/s; estimate: gives the paper's T/W = 2.5
    motor_time_constant_s: float = 0.03  # s, first-order lag; estimate
    deadband: float = 0.06  # |u| below this stops the motor; BLHeli 3D minimum ~6%
    reversal_dead_time_s: float = 0.05  # s without reversed thrust; estimate (20-100 ms)
    reverse_thrust_ratio: float = 1.0  # reverse/forward max thrust; symmetric blades
    stopped_speed_ratio: float = 0.05  # |w|/w_max below which a reversal needs no dead time
    prop_radius_m: float = 0.0652  # m; paper: GEMFAN 513D, 5.13 in
    # ESC command -> thrust curve, PX4 THR_MDL_FAC (src/modules/sensors/motor_params.c:
    # "thrust = (1-factor)*PWM + factor*PWM^2", range [0, 1]). CALIBRATED (perch-gym calibrate
    # on the paper's targets, docs/calibration/calibration.md): free-air hover at the paper's throttle 0.5
    # with T/W = 2.5; plausible range [0, 1].
    thrust_curve: float = 0.3998

    @property
    def torque_coeff(self) -> float:
        """k_m in N m s^2."""
        return self.torque_to_thrust * self.thrust_coeff

    @property
    def max_thrust_n(self) -> float:
        """Forward free-air thrust of one rotor at full command, N."""
        return self.thrust_coeff * self.max_speed_rad_s**2


@dataclass(frozen=True)
class ProximityParams:
    """Ceiling and ground effect, per rotor, as gains on thrust at fixed speed.

    Ceiling: Hsiao & Chirarattananon, IEEE/ASME T-Mech 2019,
    ``g_c = 1/2 + 1/2 sqrt(1 + a0 (R/h)^2 / 8)``.
    Ground: Cheeseman & Bennett 1955, ``g_g = 1 / (1 - (R / 4h)^2)``.
    """

    # -; Hsiao & Chirarattananon: a0 = 1 in the model, their fits up to 1.6; 1.6 is the prior that
    # perch-gym calibrate holds while it fits the guard gap (only g(h_g) enters the static numbers).
    ceiling_a0: float = 1.6
    ceiling_min_h_ratio: float = 0.1  # h/R clamp below which the gain stops growing
    ground_min_h_ratio: float = 0.5  # h/R clamp: gain <= 4/3 (gym-pybullet-drones caps alike)
    max_h_ratio: float = 5.0  # h/R beyond which both gains are 1
    # h/R from which the gains' excess over 1 is blended out (smoothstep) to reach 1
    # with zero slope at max_h_ratio; our choice (the formulas are exact below it).
    taper_start_h_ratio: float = 3.0


@dataclass(frozen=True)
class PowerParams:
    """Electrical power: avionics + shaft power / drivetrain efficiency."""

    avionics_power_w: float = 20.0  # W; estimate: Pixhawk 4 mini + Jasper Lake N5105
    hover_power_target_w: float = 517.0  # W; paper, free-air hover (calibration anchor)
    # Drivetrain efficiency; None = calibrated so the *nominal* vehicle draws
    # hover_power_target_w in free-air hover (see physics.power.calibrated_efficiency).
    efficiency: float | None = None
    # W, no-load loss of each motor the ESC drives (I0 x V plus ESC losses; T-MOTOR F60
    # class I0 ~ 1-1.5 A on 6S). CALIBRATED (perch-gym calibrate on the paper's targets,
    # docs/calibration/calibration.md): the paper's 340 W at 0 deg; plausible range [5, 40] W (near its top).
    no_load_power_w: float = 36.80


@dataclass(frozen=True)
class DragParams:
    """Quadratic body drag ``F = -1/2 rho CdA |v - w| (v - w)``."""

    drag_area_m2: float = 0.03  # m^2, Cd*A; estimate for a ducted 1.1 kg quadrotor
    air_density: float = AIR_DENSITY  # kg/m^3


@dataclass(frozen=True)
class ContactParams:
    """Guard-pad contact with the board (rubber tape on acrylic).

    Tangential limit per pad ``mu N + A / 4``: Coulomb friction plus an optional
    load-independent adhesive shear ``A`` (total over the four pads; docs/physics.md,
    "Contact"). MuJoCo has only Coulomb friction, so with ``A > 0`` each pad's
    friction coefficient is set every control step from its last normal force,
    ``mu_eff = min(mu + A / (4 N), pad_friction_cap)``.
    """

    # Coulomb mu0 and adhesive shear A (N, total over the four pads). CALIBRATED (perch-gym
    # calibrate on the paper's targets, docs/calibration/calibration.md): the paper's 394 W at 45 deg and
    # 348 W at 90 deg; plausible ranges mu0 [0.3, 2], A [0, 11.5] N (0-5 kPa over the pads).
    pad_friction: float = 0.5705
    pad_adhesion_n: float = 4.542
    pad_friction_cap: float = 4.0  # upper bound of mu_eff when A > 0 (light contact)
    # m, rotor disk to the pads' contact surface (h_g, the perched proximity gap); None =
    # as built in quadrotor.xml (10.9 mm, CALIBRATED: the paper's ceiling T_min 0.29 with
    # a0 = 1.6; plausible range [8, 25] mm). Other values move the pads in the compiled model.
    guard_gap_m: float | None = None


@dataclass(frozen=True)
class VehicleParams:
    """Everything about the vehicle that is not in the MJCF."""

    rotor: RotorParams = field(default_factory=RotorParams)
    proximity: ProximityParams = field(default_factory=ProximityParams)
    power: PowerParams = field(default_factory=PowerParams)
    drag: DragParams = field(default_factory=DragParams)
    contact: ContactParams = field(default_factory=ContactParams)


@dataclass(frozen=True)
class TurbulenceParams:
    """Dryden turbulence about the mean wind (``perch_gym.physics.dryden``), in wind axes.

    u along the mean wind, v horizontal across it, w vertical. The defaults
    are the low-altitude model of MIL-F-8785C (section 3.7, atmospheric
    disturbances; h < 1000 ft, h in ft) at h = 10 ft (3.05 m), the lowest
    height it covers (the vehicle flies at ~1 m): ``L_w = h``,
    ``L_u = L_v = h / (0.177 + 0.000823 h)^1.2``, ``sigma_w = 0.1 W20``,
    ``sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4``,
    W20 the mean wind at 20 ft (taken as the wind at the vehicle).
    ``tests/test_wind.py`` checks these numbers against those formulas.
    """

    intensity: float = 0.196  # sigma_u / mean wind speed; 8785C at 10 ft: 0.1 / 0.1852^0.4
    length_m: float = 23.05  # m, L_u; 8785C at 10 ft: 75.6 ft
    lateral_sigma_ratio: float = 1.0  # sigma_v / sigma_u; 8785C low altitude
    vertical_sigma_ratio: float = 0.509  # sigma_w / sigma_u; 8785C at 10 ft: 0.1852^0.4
    lateral_length_ratio: float = 1.0  # L_v / L_u; 8785C low altitude
    vertical_length_ratio: float = 0.132  # L_w / L_u; 8785C at 10 ft: 0.1852^1.2


@dataclass(frozen=True)
class RandomizationRanges:
    """Domain-randomisation ranges used by ``randomize=True`` (uniform draws).

    Multiplicative ranges scale the nominal value; all are our choices, wide
    enough to cover the estimates' uncertainty above.
    """

    mass_scale: tuple[float, float] = (0.9, 1.1)
    inertia_scale: tuple[float, float] = (0.85, 1.15)
    thrust_coeff_scale: tuple[float, float] = (0.95, 1.05)
    motor_time_constant_scale: tuple[float, float] = (0.7, 1.3)
    # Recentred on the calibrated values (docs/calibration/calibration.md): mu0 0.57 +- 25% (the adhesive
    # shear A is scaled with the mu0 drawn), a0 1.6 +- 0.3 (inside Hsiao & Chirarattananon's [1, 2]).
    pad_friction: tuple[float, float] = (0.43, 0.71)
    ceiling_a0: tuple[float, float] = (1.3, 1.9)
    plane_yaw_deg: tuple[float, float] = (-180.0, 180.0)
    plane_offset_m: float = 0.3  # +- per world axis (z only upward for the ground)
    start_position_m: float = 0.1  # +- per axis, on top of reset noise
    start_velocity_m_s: float = 0.1


# Plausible ranges of the estimated constants that ``perch-gym calibrate`` fits
# (its bounds): (low, high, source). perch_gym.tools.calibration reports which bound a
# fit pressed against.
PLAUSIBLE_RANGES: dict[str, tuple[float, float, str]] = {
    "thrust_curve": (0.0, 1.0, "PX4 THR_MDL_FAC: 0 thrust-linear .. 1 quadratic (motor_params.c)"),
    "guard_gap_m": (
        0.008,
        0.025,
        "buildable h_g: >= 8 mm keeps a flexing 5-in prop off the plane; paper: guards just above the props",
    ),
    "ceiling_a0": (1.0, 2.0, "Hsiao & Chirarattananon 2019 (T-Mech): a0 = 1 model, fits up to 1.6"),
    "no_load_power_w": (
        5.0,
        40.0,
        "per motor: I0 1-1.5 A (F60-class datasheet) x 11 V back-EMF at hover .. x 25 V 6S battery",
    ),
    "pad_friction": (0.3, 2.0, "rubber tape on acrylic, Coulomb mu0 (docs/physics.md, Contact)"),
    "pad_adhesion_n": (0.0, 11.5, "0-5 kPa adhesive shear over four 24 x 24 mm pads (soft rubber; estimate)"),
}

_GROUPS = ("rotor", "proximity", "power", "drag", "contact")

# Range checks for overrides: (low, high) inclusive, per field name.
_LIMITS: dict[str, tuple[float, float]] = {
    "thrust_coeff": (1e-9, 1e-4),
    # Not 0: a rotor that makes thrust absorbs shaft power and gives a yaw torque
    # (k_m / k_f ~ 0.01 m for 5-in props); at 0 the power model and the mixer divide by zero.
    "torque_to_thrust": (0.001, 0.1),
    "max_speed_rad_s": (100.0, 20000.0),
    "motor_time_constant_s": (1e-4, 1.0),
    "deadband": (0.0, 0.5),
    "reversal_dead_time_s": (0.0, 1.0),
    # Not 0: the env is a 3D-mode vehicle whose reversed collective needs some reverse thrust
    # (asymmetric blades give ~0.3-0.5); at 0 the allocation and the cascade divide by zero.
    "reverse_thrust_ratio": (0.1, 1.0),
    "stopped_speed_ratio": (0.0, 0.5),
    "prop_radius_m": (0.01, 0.5),
    "ceiling_a0": (0.0, 5.0),
    "ceiling_min_h_ratio": (0.01, 1.0),
    "ground_min_h_ratio": (0.26, 2.0),
    "max_h_ratio": (1.0, 20.0),
    "avionics_power_w": (0.0, 1000.0),
    "hover_power_target_w": (1.0, 10000.0),
    "efficiency": (0.05, 1.0),
    "drag_area_m2": (0.0, 1.0),
    "air_density": (0.0, 2.0),
    "pad_friction": (0.0, 5.0),
    "pad_adhesion_n": (0.0, 50.0),
    "pad_friction_cap": (0.1, 10.0),
    "guard_gap_m": (0.005, 0.05),
    "thrust_curve": (0.0, 1.0),
    "taper_start_h_ratio": (0.5, 20.0),
    "no_load_power_w": (0.0, 200.0),
    "mass_kg": (0.2, 5.0),
}


def field_owner(name: str) -> str:
    """Return the VehicleParams group ("rotor", ...) that holds field ``name``."""
    for group in _GROUPS:
        cls = type(getattr(VehicleParams(), group))
        if name in {f.name for f in dataclasses.fields(cls)}:
            return group
    raise KeyError(name)


def override_names() -> list[str]:
    """All names accepted by ``vehicle=``: every params field plus ``mass_kg``."""
    names = []
    for group in _GROUPS:
        names += [f.name for f in dataclasses.fields(type(getattr(VehicleParams(), group)))]
    return sorted(names + ["mass_kg"])


def check_override(name: str, value: Any) -> float:
    """Validate one ``vehicle=`` entry and return it as a float.

    Raises:
        ValueError: naming the parameter and its allowed range.

    """
    if name not in _LIMITS:
        raise ValueError(f"vehicle: unknown parameter {name!r}; allowed: {', '.join(override_names())}")
    return check_real(f"vehicle[{name!r}]", value, *_LIMITS[name])


def apply_overrides(params: VehicleParams, overrides: dict[str, Any]) -> VehicleParams:
    """Return ``params`` with ``overrides`` (field name -> value) replaced.

    ``mass_kg`` is accepted and ignored here: it scales the compiled model
    (see ``QuadSim``), not a dataclass.
    """
    groups: dict[str, dict[str, float]] = {}
    for name, value in overrides.items():
        value = check_override(name, value)
        if name == "mass_kg":
            continue
        groups.setdefault(field_owner(name), {})[name] = value
    replaced = {g: dataclasses.replace(getattr(params, g), **kw) for g, kw in groups.items()}
    return dataclasses.replace(params, **replaced)


@functools.lru_cache(maxsize=1)
def nominal_mass_kg() -> float:
    """Total mass of the vehicle as compiled from ``quadrotor.xml`` (paper: 1.131 kg)."""
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(ASSETS_DIR / "quadrotor.xml"))
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, VEHICLE_BODY)
    return float(model.body_subtreemass[body])
