"""Demo: hover in front of a board, fly toward it, and record what happens.

Until the scripted perching baseline exists this flies the plain
``HoverController`` (position hold through the ``rates`` action): hover at the
start, then move to ``approach_gap`` from the board. It shows the scene, the
inner loops and the proximity gain rising as the rotors near the surface.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from perch_gym.control.hover import HoverController
from perch_gym.envs.observation import OBS_SLICES
from perch_gym.envs.task import TaskConfig
from perch_gym.util.atomic_files import (
    markdown_table,
    save_figure_atomic,
    write_json_atomic,
    write_text_atomic,
)


def demo_steps(seconds: float, control_dt: float = TaskConfig.control_dt) -> int:
    """Control steps of a ``seconds`` long demo (the env's default control period unless given)."""
    return round(seconds / control_dt)


def run_demo(
    incline_deg: float,
    seconds: float = 6.0,
    approach_gap: float = 0.25,
    seed: int = 0,
    video: Path | None = None,
    width: int = 640,
    height: int = 480,
    progress: Any = None,
) -> dict[str, Any]:
    """Fly the demo; return a time series and, if ``video``, write an MP4."""
    render_mode = "rgb_array" if video else None
    env = gym.make(
        "perch_gym/Perch-v0", incline_deg=incline_deg, render_mode=render_mode, width=width, height=height
    )
    obs, info = env.reset(seed=seed)
    sim = env.unwrapped.sim
    start = obs[OBS_SLICES["position"]].astype(np.float64)
    goal = np.array([0.0, 0.0, -(approach_gap + sim.rotor_height_m)])  # rotor disks approach_gap away
    controller = HoverController(sim.mass_kg, sim.params.rotor.max_thrust_n, start)
    frames, series = [], {k: [] for k in ("time_s", "distance_m", "power_w", "gain", "tilt_deg")}
    n_steps = demo_steps(seconds, env.unwrapped.config.control_dt)
    frame_every = max(1, round(1.0 / (env.metadata["render_fps"] * env.unwrapped.config.control_dt)))
    for step in range(n_steps):
        blend = min(max((step * env.unwrapped.config.control_dt - 1.0) / 3.0, 0.0), 1.0)
        controller.target = (1 - blend) * start + blend * goal
        obs, _, terminated, truncated, info = env.step(controller.predict(obs)[0])
        series["time_s"].append(info["time_s"])
        series["distance_m"].append(float(-info["position"][2]))
        series["power_w"].append(info["power_w"])
        series["gain"].append(float(np.mean(info["proximity_gain"])))
        body_z_along_plane_z = obs[OBS_SLICES["rotation"]][8]  # row-major (2, 2)
        series["tilt_deg"].append(float(np.degrees(np.arccos(np.clip(body_z_along_plane_z, -1, 1)))))
        if video and step % frame_every == 0:
            frames.append(env.render())
        if progress:
            progress.update(1)
        if terminated or truncated:
            break
    env.close()
    if video:
        import imageio.v2 as imageio

        Path(video).parent.mkdir(parents=True, exist_ok=True)
        imageio.mimwrite(str(video), frames, fps=env.metadata["render_fps"], macro_block_size=8)
    return {
        "incline_deg": incline_deg,
        "seconds_flown": series["time_s"][-1],
        "crashed": info["crashed"],
        "final_distance_m": series["distance_m"][-1],
        "final_rotor_gap_m": series["distance_m"][-1] - sim.rotor_height_m,
        "final_gain": series["gain"][-1],
        "mean_power_w": float(np.mean(series["power_w"])),
        "hover_power_w": info["hover_power_w"],
        "video": str(video) if video else None,
        "series": series,
    }


def summary(result: dict[str, Any]) -> str:
    """One line on how the demo went."""
    return (
        f"incline {result['incline_deg']:.0f} deg: flew {result['seconds_flown']:.2f} s, "
        f"crashed={result['crashed']}, final rotor gap {result['final_rotor_gap_m']:.3f} m, "
        f"proximity gain {result['final_gain']:.3f}, "
        f"mean power {result['mean_power_w']:.1f} W (hover {result['hover_power_w']:.1f} W)"
    )


def write_demo_outputs(result: dict[str, Any], out_dir: Path) -> list[Path]:
    """JSON, Markdown table and a PNG plot of the demo under ``out_dir``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    summary = {k: v for k, v in result.items() if k != "series"}
    paths = [write_json_atomic(out_dir / "demo.json", result)]
    rows = [[k, v] for k, v in summary.items()]
    paths.append(write_text_atomic(out_dir / "demo.md", markdown_table(["quantity", "value"], rows)))
    s = result["series"]
    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    axes[0].plot(s["time_s"], s["distance_m"])
    axes[0].set_ylabel("CoM to board (m)")
    axes[1].plot(s["time_s"], s["gain"])
    axes[1].set_ylabel("mean proximity gain")
    axes[2].plot(s["time_s"], s["power_w"])
    axes[2].set_ylabel("power (W)")
    axes[2].set_xlabel("time (s)")
    fig.suptitle(f"demo, incline {result['incline_deg']:.0f} deg")
    fig.tight_layout()
    png = save_figure_atomic(fig, out_dir / "demo.png")
    plt.close(fig)
    return paths + [png]
