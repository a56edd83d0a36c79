"""``perch-gym calibrate``: fit the vehicle's estimated constants to perching measurements, in the simulator.

Every number comes from simulating the paper's experiments on :class:`QuadSim`
(Sec. II-B-3 "Throttle control in perching", Fig. 8 and Fig. 9), never from a
closed form:

- **hover throttle**: the motor command at which the vehicle holds height in
  free air (bisection on the simulated vertical acceleration);
- **throttle search** (:func:`stepped_throttle_search`): pressed on the plane at a high
  command, the command is stepped down by 1% of the hover command every 1.5 s
  until the position no longer holds; that command is ``T_min`` (refined by
  bisection inside the last step, with independent press-and-hold trials,
  so that the fit sees a continuous function). No ``T_min`` down to the ESC
  deadband means rotors off;
- **perch power**: pressed again, held at ``T_perch = T_min + 0.1 x hover
  command`` (the paper's +0.05 at its hover throttle 0.5); the mean electrical
  power over the last second of a 3 s hold.

The fit (:func:`calibrate`) runs in blocks, because the experiments separate
the parameters: the ESC curve (THR_MDL_FAC) sets the hover throttle; the
guard gap (or, with the gap fixed, the ceiling coefficient a0) sets the
ceiling's ``T_min``; the motors' no-load loss sets the ceiling's perch power;
the pads' Coulomb friction and adhesive shear set the other inclines' perch
powers (least squares). Each block solves in the simulator within its
documented plausible range (:data:`perch_gym.params.PLAUSIBLE_RANGES`).

Measurements: the paper's (:data:`PAPER_TARGETS`) or a CSV with columns
``incline_deg, perch_power_w`` and optionally ``t_min, t_perch,
hover_throttle, hover_power_w`` (``t_*`` and ``hover_throttle`` on one throttle
scale; an empty ``perch_power_w`` or ``t_min`` means rotors off there). Every
cell is checked against its column's range (:data:`CSV_COLUMNS`) before the
fit starts.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from perch_gym.control import ACTION_MOTORS
from perch_gym.params import PLAUSIBLE_RANGES, VehicleParams, apply_overrides
from perch_gym.physics import rotor as rotor_model
from perch_gym.sim import QuadSim
from perch_gym.sim.frames import plane_quaternion
from perch_gym.util.atomic_files import (
    markdown_table,
    save_figure_atomic,
    write_json_atomic,
    write_text_atomic,
)
from perch_gym.util.validation import UsageError

STEP_FRACTION = 0.01  # throttle search: step down by 1% of the hover command ...
DWELL_S = 1.5  # ... every 1.5 s
PRESS_FRACTION = 1.3  # press on at 1.3 x the hover command (paper: "high positive thrust")
PRESS_S = 0.5  # s of pressing before a search or a hold
SLIP_M = 2e-3  # m: more displacement than this within one dwell = "no longer holds"
PERCH_MARGIN = 0.1  # T_perch = T_min + 0.1 x hover command (the paper's +0.05 at hover 0.5)
HOLD_S = 3.0  # s held at T_perch; power averaged over the last second
REFINE_STEPS = 4  # bisections inside the last step of the search (1/16 of a step)
THROTTLE_WEIGHT_W = 1000.0  # W per unit of throttle residual in the least squares (~dP/du at perch)
PROGRESS_TICKS = 5  # progress.update() calls of calibrate(): four blocks and the evaluation


@dataclass(frozen=True)
class Measurement:
    """One perching measurement: incline, perch power and optional throttles (``None`` = not given)."""

    incline_deg: float
    perch_power_w: float | None  # None: rotors off there
    t_min: float | None = None
    t_perch: float | None = None


@dataclass(frozen=True)
class Targets:
    """What to fit: perching measurements plus the free-air hover figures."""

    measurements: tuple[Measurement, ...]
    hover_power_w: float = 517.0
    hover_throttle: float | None = 0.5
    source: str = "paper"


# Paper: hover 517 W at throttle 0.5 (Fig. 8 starts the search there); perch
# 340 / 394 / 348 W at 0 / 45 / 90 deg (Fig. 9); Fig. 8: T_min 0.29, held at
# 0.34; 135 and 180 deg perch with the rotors off ("close to zero" power).
PAPER_TARGETS = Targets(
    measurements=(
        Measurement(0.0, 340.0, t_min=0.29, t_perch=0.34),
        Measurement(45.0, 394.0),
        Measurement(90.0, 348.0),
        Measurement(135.0, None),
        Measurement(180.0, None),
    )
)


# What each CSV column may hold (inclusive): a throttle is a motor command in [0, 1], as
# the simulator's; the power bound is ten times the paper's 517 W hover, far above any perch.
CSV_COLUMNS: dict[str, tuple[float, float, str]] = {
    "incline_deg": (0.0, 180.0, "deg"),
    "perch_power_w": (0.0, 5000.0, "W"),
    "t_min": (0.0, 1.0, "(motor command)"),
    "t_perch": (0.0, 1.0, "(motor command)"),
    "hover_throttle": (0.01, 1.0, "(motor command)"),
    "hover_power_w": (1.0, 5000.0, "W"),
}
REQUIRED_COLUMNS = ("incline_deg", "perch_power_w")


def _cell(where: str, column: str, text: str | None, required: bool = False) -> float | None:
    """One CSV cell as a number in its column's range (None if empty and allowed); UsageError otherwise."""
    lo, hi, unit = CSV_COLUMNS[column]
    allowed = f"a number in [{lo:g}, {hi:g}] {unit}"
    text = (text or "").strip()
    if not text:
        if required:
            raise UsageError(f"{where}, column {column}: empty; it must be {allowed}")
        return None
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and lo <= value <= hi):
        raise UsageError(f"{where}, column {column}: {text!r} is not {allowed}")
    return value


def read_targets(path: Path | str) -> Targets:
    """Targets from a CSV (columns: module docstring), every cell checked before any work.

    Raises:
        UsageError: naming the file, and the missing or unknown column, or the line, column,
            value and allowed range of a bad cell.

    """
    try:
        with open(path, newline="") as handle:
            reader = csv.DictReader(handle)
            rows = list(reader)
            columns = [c.strip() for c in reader.fieldnames or []]
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise UsageError(f"--data {path}: cannot read it as CSV ({error})") from None
    missing = [c for c in REQUIRED_COLUMNS if c not in columns]
    unknown = [c for c in columns if c not in CSV_COLUMNS]
    if missing or unknown or not rows:
        problem = f"missing {missing}" if missing else f"unknown {unknown}" if unknown else "no rows"
        raise UsageError(
            f"--data {path}: {problem}; the columns are {list(CSV_COLUMNS)}, the first two required"
        )
    measurements, hover_throttle, hover_power = [], None, 517.0
    for number, raw in enumerate(rows, start=2):
        row = {(k or "").strip(): v for k, v in raw.items()}
        where = f"{path}, line {number}"
        cells = {c: _cell(where, c, row.get(c), required=c == "incline_deg") for c in columns}
        measurements.append(
            Measurement(
                cells["incline_deg"], cells["perch_power_w"], cells.get("t_min"), cells.get("t_perch")
            )
        )
        if cells.get("hover_throttle") is not None:
            hover_throttle = cells["hover_throttle"]
        if cells.get("hover_power_w") is not None:
            hover_power = cells["hover_power_w"]
    return Targets(tuple(measurements), hover_power, hover_throttle, str(path))


# ------------------------------------------------------------------ experiments
def make_sim(params: VehicleParams) -> QuadSim:
    """A simulator of ``params`` (its efficiency calibrated to their hover power target)."""
    return QuadSim(params)


def rotor_speed_for(sim: QuadSim, command: float) -> float:
    """The rotors' steady speed (rad/s) at motor ``command``."""
    r = sim.params.rotor
    return rotor_model.target_speed(command, r.max_speed_rad_s, r.deadband, r.thrust_curve)


def run_command(sim: QuadSim, command: float, seconds: float) -> tuple[np.ndarray, bool, float]:
    """Hold ``command`` on all four motors: (plane-frame positions, pads on all the time, mean power W)."""
    action = np.full(4, command)
    steps = max(1, round(seconds / sim.control_dt))
    positions = np.empty((steps, 3))
    on_board, energy = True, 0.0
    for k in range(steps):
        if sim.step(action, ACTION_MOTORS):
            raise RuntimeError(f"simulation diverged at {sim.time_s:.3f} s")
        positions[k] = sim.plane_frame_state()[0]
        on_board &= bool(sim.contacts().pads_on_board.all())
        energy += sim.step_energy_j()
    return positions, on_board, energy / (steps * sim.control_dt)


def hover_throttle(sim: QuadSim) -> tuple[float, float]:
    """Free-air hover command and its power (W): bisection on the simulated vertical acceleration.

    The board is put 50 m away and the vehicle 20 m above the floor, so no
    proximity effect acts; each trial starts at rest with the rotors at the
    trial command's speed and measures the climb over 0.2 s.
    """
    sim.set_plane(0.0, offset=np.array([0.0, 0.0, 50.0]))
    start = np.array([0.0, 0.0, 20.0])

    def climb(command: float) -> tuple[float, float]:
        sim.reset(start, np.array([1.0, 0.0, 0.0, 0.0]), rotor_speed=rotor_speed_for(sim, command))
        _, _, power = run_command(sim, command, 0.2)
        return float(sim.data.qvel[2]), power

    lo, hi = 0.1, 1.0
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if climb(mid)[0] < 0.0 else (lo, mid)
    command = 0.5 * (lo + hi)
    return command, climb(command)[1]


def press_on(sim: QuadSim, incline: float, command: float) -> None:
    """Pads on the board (0.2 mm short of touching), rotors at ``command``'s speed, then press."""
    sim.set_plane(incline)
    position = sim.plane_centre - sim.plane_rot[:, 2] * (sim.pad_height_m - 2e-4)
    sim.reset(position, plane_quaternion(sim.plane_rot), rotor_speed=rotor_speed_for(sim, command))
    run_command(sim, command, PRESS_S)


def holds(sim: QuadSim, command: float, seconds: float) -> tuple[bool, float]:
    """Whether ``command`` holds the position for ``seconds`` (pads on, < SLIP_M moved); the mean power."""
    start = sim.plane_frame_state()[0].copy()
    positions, on_board, power = run_command(sim, command, seconds)
    moved = float(np.linalg.norm(positions - start, axis=1).max())
    return on_board and moved < SLIP_M, power


@dataclass
class SearchResult:
    """One simulated throttle search and hold (throttles on the simulator's command scale)."""

    incline_deg: float
    hover_command: float
    t_min: float | None  # None: holds down to the deadband -> rotors off
    t_perch: float | None
    perch_power_w: float
    held: bool  # held at T_perch (or rotors off) for the whole hold
    creep_mm: float  # displacement over the hold, mm
    steps: int = 0  # search steps taken


def stepped_throttle_search(
    sim: QuadSim, incline: float, hover_command: float, *, refine: int = REFINE_STEPS
) -> SearchResult:
    """The paper's throttle search as a calibration measurement on ``incline`` deg; then the hold.

    Open loop on a bare ``QuadSim``: the command steps down in fixed steps
    with a dwell each (module docstring), refined by bisection between
    press-and-hold trials. The scripted policy's search in flight is another
    one: it ramps the throttle down from its observations
    (:mod:`perch_gym.baselines.scripted.throttle_ramp`).

    Rotors off (no ``T_min``): pressed again, then 10 s with every motor at 0;
    ``creep_mm`` is the displacement over those 10 s, the power that of the
    last second.
    """
    step = STEP_FRACTION * hover_command
    press = min(PRESS_FRACTION * hover_command, 1.0)
    deadband = sim.params.rotor.deadband
    press_on(sim, incline, press)
    command, t_min, steps = hover_command, None, 0
    while command >= deadband:
        steps += 1
        held, _ = holds(sim, command, DWELL_S)
        if not held:
            t_min = command
            break
        command -= step
    if t_min is None:
        press_on(sim, incline, press)
        start = sim.plane_frame_state()[0].copy()
        _, on_board, _ = run_command(sim, 0.0, 9.0)
        positions, on_board_end, power = run_command(sim, 0.0, 1.0)  # rotors spun down: the last second
        on_board &= on_board_end
        creep = float(np.linalg.norm(positions[-1] - start))
        return SearchResult(
            incline, hover_command, None, None, power, on_board and creep < 1e-3, 1e3 * creep, steps
        )
    fail, hold = t_min, t_min + step
    for _ in range(refine):
        mid = 0.5 * (fail + hold)
        press_on(sim, incline, press)
        fail, hold = (fail, mid) if holds(sim, mid, DWELL_S)[0] else (mid, hold)
    t_perch = fail + PERCH_MARGIN * hover_command
    press_on(sim, incline, press)
    start = sim.plane_frame_state()[0].copy()
    positions, on_board, _ = run_command(sim, t_perch, HOLD_S - 1.0)
    _, on_board_end, power = run_command(sim, t_perch, 1.0)
    creep = float(np.linalg.norm(sim.plane_frame_state()[0] - start))
    return SearchResult(
        incline, hover_command, fail, t_perch, power, on_board and on_board_end, 1e3 * creep, steps
    )


# ------------------------------------------------------------------------- fit
# The parameters the fit may move, as ``vehicle=`` override names.
FIT_NAMES = ("thrust_curve", "guard_gap_m", "ceiling_a0", "no_load_power_w", "pad_friction", "pad_adhesion_n")


@dataclass
class Fit:
    """Fitted values, which bound each pressed against, and the evaluation at the end."""

    values: dict[str, float]
    at_bound: dict[str, str] = field(default_factory=dict)
    hover_command: float = float("nan")
    hover_power_w: float = float("nan")
    searches: list[SearchResult] = field(default_factory=list)
    params: VehicleParams | None = None  # the fitted vehicle


def fitted_params(fit: Fit) -> VehicleParams:
    """The fitted vehicle (what ``calibrate`` evaluated)."""
    if fit.params is None:
        raise ValueError("this Fit holds no fitted vehicle")
    return fit.params


def _with(params: VehicleParams, **values: float) -> VehicleParams:
    return apply_overrides(params, values)


def _root(func: Callable[[float], float], name: str, fit: Fit, lo: float, hi: float, tol: float) -> float:
    """Root of a monotone ``func`` in [lo, hi] by bisection; the nearer bound (noted) if none there."""
    f_lo, f_hi = func(lo), func(hi)
    if f_lo * f_hi > 0.0:
        best = lo if abs(f_lo) < abs(f_hi) else hi
        fit.at_bound[name] = "lower" if best == lo else "upper"
        return best
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        f_mid = func(mid)
        if f_mid * f_lo > 0.0:
            lo, f_lo = mid, f_mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _search(params: VehicleParams, incline: float) -> tuple[SearchResult, float]:
    sim = make_sim(params)
    hover, _ = hover_throttle(sim)
    return stepped_throttle_search(sim, incline, hover), hover


def _fit_thrust_curve(params: VehicleParams, targets: Targets, fit: Fit) -> VehicleParams:
    if targets.hover_throttle is None:
        return params
    lo, hi = PLAUSIBLE_RANGES["thrust_curve"][:2]
    k = _root(
        lambda k: hover_throttle(make_sim(_with(params, thrust_curve=k)))[0] - targets.hover_throttle,
        "thrust_curve",
        fit,
        lo,
        hi,
        1e-4,
    )
    fit.values["thrust_curve"] = k
    return _with(params, thrust_curve=k)


def _ceiling(targets: Targets) -> Measurement | None:
    return next((m for m in targets.measurements if m.incline_deg == 0.0), None)


def _t_min_ratio(params: VehicleParams) -> float:
    result, hover = _search(params, 0.0)
    return (result.t_min if result.t_min is not None else 0.0) / hover


def _fit_ceiling_gain(
    params: VehicleParams, targets: Targets, fit: Fit, fixed_gap_m: float | None
) -> VehicleParams:
    """Guard gap (a0 at its prior), or a0 when the gap is fixed or the gap fit hits a bound."""
    ceiling = _ceiling(targets)
    if ceiling is None or ceiling.t_min is None or targets.hover_throttle is None:
        return params
    ratio = ceiling.t_min / targets.hover_throttle
    if fixed_gap_m is None:
        lo, hi = PLAUSIBLE_RANGES["guard_gap_m"][:2]
        # T_min rises with the gap (less ceiling effect): residual increasing.
        gap = _root(
            lambda g: _t_min_ratio(_with(params, guard_gap_m=g)) - ratio, "guard_gap_m", fit, lo, hi, 5e-5
        )
        params = _with(params, guard_gap_m=gap)
        fit.values["guard_gap_m"] = gap
        if "guard_gap_m" not in fit.at_bound:
            return params
    else:
        params = _with(params, guard_gap_m=fixed_gap_m)
    lo, hi = PLAUSIBLE_RANGES["ceiling_a0"][:2]
    # T_min falls as a0 grows: residual decreasing; _root only needs a sign change.
    a0 = _root(lambda a: _t_min_ratio(_with(params, ceiling_a0=a)) - ratio, "ceiling_a0", fit, lo, hi, 1e-3)
    fit.values["ceiling_a0"] = a0
    return _with(params, ceiling_a0=a0)


def hold_power(params: VehicleParams, incline: float, command: float, hover_command: float) -> float:
    """Mean power (W) over the last second of a :data:`HOLD_S` hold at ``command``, pressed on first."""
    sim = make_sim(params)
    press_on(sim, incline, min(PRESS_FRACTION * hover_command, 1.0))
    run_command(sim, command, HOLD_S - 1.0)
    return run_command(sim, command, 1.0)[2]


def _fit_no_load(params: VehicleParams, targets: Targets, fit: Fit) -> VehicleParams:
    """No-load loss from the ceiling's perch power: one throttle search, then holds at its T_perch.

    The loss changes the power only (never a force), so ``T_perch`` found once
    holds for every trial value.
    """
    ceiling = _ceiling(targets)
    if ceiling is None or ceiling.perch_power_w is None:
        return params
    result, hover = _search(params, 0.0)
    if result.t_perch is None:
        return params
    lo, hi = PLAUSIBLE_RANGES["no_load_power_w"][:2]
    p0 = _root(
        lambda p: (
            hold_power(_with(params, no_load_power_w=p), 0.0, result.t_perch, hover) - ceiling.perch_power_w
        ),
        "no_load_power_w",
        fit,
        lo,
        hi,
        0.05,
    )
    fit.values["no_load_power_w"] = p0
    return _with(params, no_load_power_w=p0)


def _friction_rows(targets: Targets) -> list[Measurement]:
    return [m for m in targets.measurements if 0.0 < m.incline_deg < 180.0 and m.perch_power_w is not None]


def _fit_friction(params: VehicleParams, targets: Targets, fit: Fit) -> VehicleParams:
    """Least squares of the other inclines' perch powers (and T_min if given) over mu0 and A."""
    from scipy.optimize import least_squares

    rows = _friction_rows(targets)
    if not rows:
        return params
    names = ("pad_friction", "pad_adhesion_n")
    lo, hi = np.array([PLAUSIBLE_RANGES[n][:2] for n in names]).T
    span = hi - lo
    start = np.array([getattr(params.contact, n) for n in names])
    # Solve in z = 1 + (x - lo) / span in [1, 2]: least_squares' relative
    # finite-difference step is then a few % of each range, even at x = lo.
    z0 = 1.0 + np.clip((start - lo) / span, 0.05, 0.95)
    throttle_scale = 1.0 / targets.hover_throttle if targets.hover_throttle else 0.0

    def values(z: np.ndarray) -> dict[str, float]:
        return {n: float(v) for n, v in zip(names, lo + (z - 1.0) * span)}

    def residuals(z: np.ndarray) -> np.ndarray:
        sim = make_sim(_with(params, **values(z)))
        hover, _ = hover_throttle(sim)
        out = []
        for m in rows:
            result = stepped_throttle_search(sim, m.incline_deg, hover)
            out.append(result.perch_power_w - m.perch_power_w)
            if m.t_min is not None and throttle_scale:
                ratio = (result.t_min or 0.0) / hover
                out.append(THROTTLE_WEIGHT_W * (ratio - m.t_min * throttle_scale))
        return np.asarray(out)

    solution = least_squares(residuals, z0, bounds=(1.0, 2.0), diff_step=0.02, max_nfev=40)
    fitted = values(solution.x)
    for (name, value), low, high, width in zip(fitted.items(), lo, hi, span):
        fit.values[name] = value
        if value - low < 1e-3 * width:
            fit.at_bound[name] = "lower"
        elif high - value < 1e-3 * width:
            fit.at_bound[name] = "upper"
    return _with(params, **fitted)


def evaluate(params: VehicleParams, inclines: tuple[float, ...] | list[float]) -> Fit:
    """Hover throttle and power, and the throttle search and hold at each incline, for ``params``."""
    sim = make_sim(params)
    hover, hover_power = hover_throttle(sim)
    fit = Fit(values={}, hover_command=hover, hover_power_w=hover_power)
    fit.searches = [stepped_throttle_search(sim, float(a), hover) for a in inclines]
    return fit


def calibrate(
    targets: Targets = PAPER_TARGETS,
    params: VehicleParams | None = None,
    *,
    fixed_gap_m: float | None = None,
    progress: Any = None,
) -> Fit:
    """Fit :data:`FIT_NAMES` to ``targets`` in the simulator (module docstring); evaluate the result.

    Args:
        targets: measurements to fit (default: the paper's).
        params: starting vehicle (default: the package defaults); its
            ``hover_power_target_w`` is replaced by ``targets.hover_power_w``.
        fixed_gap_m: a measured guard gap h_g (m): fit a0 instead of the gap.
        progress: optional tqdm-like bar, updated once per block.

    """
    params = _with(params or VehicleParams(), hover_power_target_w=targets.hover_power_w)
    fit = Fit(values={})
    blocks = (
        lambda p: _fit_thrust_curve(p, targets, fit),
        lambda p: _fit_ceiling_gain(p, targets, fit, fixed_gap_m),
        lambda p: _fit_no_load(p, targets, fit),
        lambda p: _fit_friction(p, targets, fit),
    )
    for block in blocks:
        params = block(params)
        if progress is not None:
            progress.update(1)
    final = evaluate(params, [m.incline_deg for m in targets.measurements])
    final.values, final.at_bound, final.params = dict(fit.values), dict(fit.at_bound), params
    final.values.setdefault("ceiling_a0", params.proximity.ceiling_a0)
    if params.contact.guard_gap_m is None:
        final.values.setdefault("guard_gap_m", make_sim(params).guard_gap_m)
    final.values.setdefault("guard_gap_m", params.contact.guard_gap_m)
    final.values["efficiency"] = make_sim(params).efficiency
    if progress is not None:
        progress.update(1)
    return final


# --------------------------------------------------------------------- reports
def residual_rows(fit: Fit, targets: Targets) -> list[dict[str, Any]]:
    """One row per target quantity: measured, simulated, residual (sim - measured)."""
    rows: list[dict[str, Any]] = [
        {"quantity": "hover power, W", "target": targets.hover_power_w, "sim": fit.hover_power_w},
    ]
    if targets.hover_throttle is not None:
        rows.append(
            {"quantity": "hover throttle", "target": targets.hover_throttle, "sim": fit.hover_command}
        )
    scale = (targets.hover_throttle or fit.hover_command) / fit.hover_command  # sim command -> target scale
    for m, s in zip(targets.measurements, fit.searches):
        a = f"{m.incline_deg:g} deg"
        if m.perch_power_w is None:
            rows.append({"quantity": f"{a}: rotors off (T_min)", "target": "none", "sim": s.t_min or "none"})
        else:
            saving = lambda p: 100.0 * (1.0 - p / targets.hover_power_w)  # noqa: E731
            rows.append(
                {"quantity": f"{a}: perch power, W", "target": m.perch_power_w, "sim": s.perch_power_w}
            )
            rows.append(
                {
                    "quantity": f"{a}: saving, %",
                    "target": saving(m.perch_power_w),
                    "sim": saving(s.perch_power_w),
                }
            )
        if m.t_min is not None:
            rows.append({"quantity": f"{a}: T_min", "target": m.t_min, "sim": (s.t_min or 0.0) * scale})
        if m.t_perch is not None:
            rows.append({"quantity": f"{a}: T_perch", "target": m.t_perch, "sim": (s.t_perch or 0.0) * scale})
        rows.append({"quantity": f"{a}: creep over the hold, mm", "target": "< 1", "sim": s.creep_mm})
    for row in rows:
        numeric = isinstance(row["target"], float) and isinstance(row["sim"], float)
        row["residual"] = row["sim"] - row["target"] if numeric else ""
    return rows


def parameter_rows(fit: Fit) -> list[dict[str, Any]]:
    """Fitted values with their plausible ranges and sources."""
    rows = []
    for name in (*FIT_NAMES, "efficiency"):
        if name not in fit.values:
            continue
        lo, hi, source = PLAUSIBLE_RANGES.get(name, (float("nan"), float("nan"), "derived: hover power"))
        rows.append(
            {
                "parameter": name,
                "value": fit.values[name],
                "low": lo,
                "high": hi,
                "at_bound": fit.at_bound.get(name, ""),
                "source": source,
            }
        )
    return rows


def curve(params: VehicleParams, inclines: np.ndarray | None = None) -> list[SearchResult]:
    """Perched power over inclines (default 0..180 deg in 15 deg steps), by the throttle search."""
    inclines = np.arange(0.0, 181.0, 15.0) if inclines is None else inclines
    return evaluate(params, [float(a) for a in inclines]).searches


def plot_curve(results: list[SearchResult], targets: Targets, hover_power_w: float, path: Path | str) -> Path:
    """Perched power against incline, the targets overlaid; saved atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.plot(
        [r.incline_deg for r in results], [r.perch_power_w for r in results], "o-", label="simulated perch"
    )
    measured = [(m.incline_deg, m.perch_power_w or 0.0) for m in targets.measurements]
    ax.plot(*zip(*measured), "s", ms=9, mfc="none", mew=2, label=f"measured ({targets.source})")
    ax.axhline(hover_power_w, ls="--", color="gray", label=f"free-air hover {hover_power_w:.0f} W")
    ax.set_xlabel("plane incline, deg (0 ceiling, 90 wall, 180 ground)")
    ax.set_ylabel("electrical power, W")
    ax.set_xticks(np.arange(0, 181, 15))
    ax.set_ylim(0, 1.1 * max(hover_power_w, max(r.perch_power_w for r in results)))
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left")
    fig.tight_layout()
    try:
        return save_figure_atomic(fig, path)
    finally:
        plt.close(fig)


def write_outputs(
    fit: Fit, targets: Targets, out: Path | str, curve_results: list[SearchResult]
) -> list[Path]:
    """``calibration.json``, ``calibration.md`` and ``calibration.png`` under ``out``, atomically."""
    out = Path(out)
    params, residuals = parameter_rows(fit), residual_rows(fit, targets)
    data = {
        "source": targets.source,
        "parameters": params,
        "residuals": residuals,
        "hover_command": fit.hover_command,
        "curve": [dataclasses.asdict(r) for r in curve_results],
    }
    md = "# perch-gym calibrate\n\n## Fitted parameters\n\n"
    md += markdown_table(
        ["parameter", "value", "low", "high", "at bound", "source"], [list(r.values()) for r in params]
    )
    md += "\n## Residuals (sim - target)\n\n"
    md += markdown_table(["quantity", "target", "sim", "residual"], [list(r.values()) for r in residuals])
    return [
        write_json_atomic(out / "calibration.json", data),
        write_text_atomic(out / "calibration.md", md),
        plot_curve(curve_results, targets, fit.hover_power_w, out / "calibration.png"),
    ]


def summary(fit: Fit, targets: Targets) -> str:
    """The fitted values with bounds and the residual table, as printed by the CLI."""
    lines = ["fitted parameters (plausible range; bound pressed):"]
    for r in parameter_rows(fit):
        flag = f"  AT {r['at_bound'].upper()} BOUND" if r["at_bound"] else ""
        lines.append(f"  {r['parameter']:<18} {r['value']:.5g}  [{r['low']:.4g}, {r['high']:.4g}]{flag}")
    lines.append("residuals (sim - target):")
    for r in residual_rows(fit, targets):
        cell = lambda v: f"{v:.4g}" if isinstance(v, float) else str(v)  # noqa: E731
        lines.append(
            f"  {r['quantity']:<34} target {cell(r['target']):>8}  sim {cell(r['sim']):>8}"
            f"  {cell(r['residual'])}"
        )
    return "\n".join(lines)
