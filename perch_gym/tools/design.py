"""``perch-gym design``: how the guard gap sets the power a perch saves, and what a smaller gap costs.

The paper ends on a design question: the distance between the propellers and
the perching plane "is possible to adjust to achieve higher efficiency". The
guard gap ``h_g`` (rotor disk to the pads' contact surface,
``VehicleParams.contact.guard_gap_m``) sets the rotors' distance ratio
``h/R`` when perched, hence the ceiling effect's thrust gain and the throttle
that holds. For each gap and incline this module flies the calibrated
vehicle, with the gap moved in the compiled model, through the same
measurements as ``perch-gym calibrate`` (:mod:`perch_gym.tools.calibration`):

- the free-air hover throttle and power;
- the stepped throttle search on the plane, ``T_min``, and the power held at
  ``T_perch = T_min + 0.1 x hover`` (rotors off where nothing down to the ESC
  deadband slips): the saving is ``1 - perch power / hover power``;
- the cost side: the rotor disks' least distance to the plane when the
  vehicle touches the board at ``touch_speed`` m/s (the pads' soft contact
  gives under the impact), read from the rotor-axis rangefinders at every
  control step. The clearance the propellers keep is that distance; a flexing
  5-inch propeller needs about 8 mm (the lower bound of the calibration's
  plausible gap range, :data:`perch_gym.params.PLAUSIBLE_RANGES`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from perch_gym.params import PLAUSIBLE_RANGES, VehicleParams, apply_overrides
from perch_gym.sim.frames import plane_quaternion
from perch_gym.tools import calibration
from perch_gym.util.atomic_files import (
    markdown_table,
    save_figure_atomic,
    write_json_atomic,
    write_text_atomic,
)

GAP_RANGE_MM = (5.0, 50.0)  # the vehicle's guard_gap_m override range, mm
TOUCH_SPEED_RANGE = (0.1, 3.0)  # m/s
DEFAULT_GAPS_MM = (6.0, 8.0, 10.9, 14.0, 18.0, 25.0)  # 10.9 mm: the calibrated vehicle
DEFAULT_INCLINES = (0.0, 45.0, 90.0, 135.0, 180.0)
DEFAULT_TOUCH_SPEED = 1.5  # m/s: the env's crash limit, the hardest touch an episode accepts
TOUCH_START_MM = 5.0  # the touch test starts with the pads this far from the board
TOUCH_SECONDS = 0.3
PROP_CLEARANCE_MM = 1000.0 * PLAUSIBLE_RANGES["guard_gap_m"][0]  # what a flexing 5-in prop needs


@dataclass(frozen=True)
class DesignPoint:
    """One gap at one incline: the perch's power and saving, and the clearance left at a touch."""

    guard_gap_mm: float
    incline_deg: float
    hover_power_w: float
    t_min: float | None  # None: holds down to the deadband, rotors off
    t_perch: float | None
    perch_power_w: float
    saving: float  # 1 - perch_power_w / hover_power_w
    held: bool
    touch_clearance_mm: float  # least rotor-disk distance to the plane during the touch


def vehicle_with_gap(gap_mm: float, base: VehicleParams | None = None) -> VehicleParams:
    """The vehicle (default: the calibrated one) with its guard gap set to ``gap_mm``."""
    return apply_overrides(base or VehicleParams(), {"guard_gap_m": gap_mm / 1000.0})


def touch_clearance_mm(params: VehicleParams, incline_deg: float, touch_speed: float, hover: float) -> float:
    """Least rotor-disk distance to the board (mm) when the vehicle touches it at ``touch_speed``.

    The vehicle starts in the perched attitude with its pads ``TOUCH_START_MM``
    from the board, moving toward it at ``touch_speed``, rotors at the hover
    command, and is flown at that command for ``TOUCH_SECONDS``.
    """
    sim = calibration.make_sim(params)
    sim.set_plane(incline_deg)
    normal = sim.plane_rot[:, 2]  # plane +z, into the board
    position = sim.plane_centre - normal * (sim.pad_height_m + TOUCH_START_MM / 1000.0)
    speed = calibration.rotor_speed_for(sim, hover)
    sim.reset(position, plane_quaternion(sim.plane_rot), velocity=touch_speed * normal, rotor_speed=speed)
    least = np.inf
    for _ in range(round(TOUCH_SECONDS / sim.control_dt)):
        calibration.run_command(sim, hover, sim.control_dt)
        up, _ = sim.rotor_ranges()
        seen = up[up >= 0.0]
        if seen.size:
            least = min(least, float(seen.min()))
    return 1000.0 * least


def design_point(gap_mm: float, incline_deg: float, touch_speed: float) -> DesignPoint:
    """Fly the throttle search and the touch for one gap and incline."""
    params = vehicle_with_gap(gap_mm)
    sim = calibration.make_sim(params)
    hover, hover_power = calibration.hover_throttle(sim)
    search = calibration.stepped_throttle_search(sim, incline_deg, hover)
    return DesignPoint(
        guard_gap_mm=float(gap_mm),
        incline_deg=float(incline_deg),
        hover_power_w=float(hover_power),
        t_min=search.t_min,
        t_perch=search.t_perch,
        perch_power_w=float(search.perch_power_w),
        saving=1.0 - search.perch_power_w / hover_power,
        held=bool(search.held),
        touch_clearance_mm=touch_clearance_mm(params, incline_deg, touch_speed, hover),
    )


def study(gaps_mm, inclines, touch_speed: float = DEFAULT_TOUCH_SPEED, progress=None) -> list[DesignPoint]:
    """Every gap at every incline (one :class:`DesignPoint` each, gaps outer)."""
    points = []
    for gap in gaps_mm:
        for incline in inclines:
            points.append(design_point(gap, incline, touch_speed))
            if progress is not None:
                progress.update()
    return points


def best_gaps(points: list[DesignPoint]) -> dict[float, float]:
    """The gap that saves most at each incline, among the gaps that held."""
    best: dict[float, DesignPoint] = {}
    for p in points:
        if p.held and (p.incline_deg not in best or p.saving > best[p.incline_deg].saving):
            best[p.incline_deg] = p
    return {incline: p.guard_gap_mm for incline, p in best.items()}


def table(points: list[DesignPoint]) -> str:
    """The records as a Markdown table."""
    headers = [
        "gap (mm)",
        "incline (deg)",
        "T_min",
        "perch power (W)",
        "hover power (W)",
        "saving",
        "held",
        f"clearance at a touch (mm; a prop needs {PROP_CLEARANCE_MM:g})",
    ]
    rows = [
        [
            f"{p.guard_gap_mm:g}",
            f"{p.incline_deg:g}",
            "rotors off" if p.t_min is None else f"{p.t_min:.3f}",
            f"{p.perch_power_w:.0f}",
            f"{p.hover_power_w:.0f}",
            f"{100.0 * p.saving:.1f}%",
            "yes" if p.held else "no",
            f"{p.touch_clearance_mm:.1f}",
        ]
        for p in points
    ]
    return markdown_table(headers, rows)


def plot(points: list[DesignPoint], path: Path) -> Path:
    """Saving against gap, one line per incline, and the touch clearance against gap."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_saving, ax_clear) = plt.subplots(1, 2, figsize=(10, 4))
    for incline in sorted({p.incline_deg for p in points}):
        rows = sorted((p for p in points if p.incline_deg == incline), key=lambda p: p.guard_gap_mm)
        gaps = [p.guard_gap_mm for p in rows]
        ax_saving.plot(gaps, [100.0 * p.saving for p in rows], marker="o", label=f"{incline:g} deg")
        ax_clear.plot(gaps, [p.touch_clearance_mm for p in rows], marker="o", label=f"{incline:g} deg")
    ax_saving.set(xlabel="guard gap (mm)", ylabel="power saved against hover (%)", title="Saving")
    ax_clear.axhline(PROP_CLEARANCE_MM, color="k", ls="--", lw=1, label="a flexing prop needs")
    ax_clear.set(xlabel="guard gap (mm)", ylabel="least rotor-to-plane distance (mm)", title="At a touch")
    ax_saving.legend(fontsize=8)
    ax_clear.legend(fontsize=8)
    fig.tight_layout()
    return save_figure_atomic(fig, path)


def write_outputs(points: list[DesignPoint], out: Path, touch_speed: float) -> list[Path]:
    """``design.json`` (the records), ``design.md`` (the table) and ``design.png`` under ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    record: dict[str, Any] = {
        "touch_speed_m_s": touch_speed,
        "prop_clearance_needed_mm": PROP_CLEARANCE_MM,
        "best_gap_mm_by_incline": {f"{k:g}": v for k, v in best_gaps(points).items()},
        "records": [dataclasses.asdict(p) for p in points],
    }
    text = (
        "# Guard-gap design study\n\n"
        f"Touch at {touch_speed:g} m/s; a flexing 5-inch propeller needs {PROP_CLEARANCE_MM:g} mm.\n\n"
        + table(points)
        + "\n"
    )
    return [
        write_json_atomic(out / "design.json", record),
        write_text_atomic(out / "design.md", text),
        plot(points, out / "design.png"),
    ]
