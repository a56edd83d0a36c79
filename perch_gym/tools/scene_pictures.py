"""Pictures of the scenes: the vehicle perched on the ceiling, the wall and the ground."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

from perch_gym.sim.frames import plane_quaternion
from perch_gym.util.atomic_files import save_figure_atomic

_SCENES = {"ceiling": 0.0, "wall": 90.0, "ground": 180.0}


def perched_frame(incline_deg: float, width: int, height: int) -> np.ndarray:
    """RGB image of the vehicle set perched (pads on the board) at ``incline_deg``."""
    env = gym.make(
        "perch_gym/Perch-v0", incline_deg=incline_deg, render_mode="rgb_array", width=width, height=height
    )
    env.reset(seed=0)
    sim = env.unwrapped.sim
    sim.reset(sim.plane_centre - sim.plane_rot[:, 2] * sim.pad_height_m, plane_quaternion(sim.plane_rot))
    frame = env.render()
    env.close()
    return frame


def write_scene_pictures(out_dir: Path, width: int = 640, height: int = 480) -> list[Path]:
    """One PNG with the three scenes side by side, plus one per scene."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    frames = {name: perched_frame(angle, width, height) for name, angle in _SCENES.items()}
    paths = []
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.4))
    for ax, (name, frame) in zip(axes, frames.items()):
        ax.imshow(frame)
        ax.set_title(f"{name} ({_SCENES[name]:.0f} deg)")
        ax.axis("off")
        single, single_ax = plt.subplots(figsize=(width / 100, height / 100))
        single_ax.imshow(frame)
        single_ax.axis("off")
        single.tight_layout(pad=0)
        paths.append(save_figure_atomic(single, Path(out_dir) / f"scene_{name}.png"))
        plt.close(single)
    fig.tight_layout()
    paths.insert(0, save_figure_atomic(fig, Path(out_dir) / "scenes.png"))
    plt.close(fig)
    return paths
