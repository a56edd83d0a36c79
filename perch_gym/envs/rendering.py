"""Pictures of a perching episode: offscreen RGB/depth frames and the interactive viewer.

The camera frames the vehicle and the board from the free side, nearly
side-on to the approach, so the board's face and the gap are visible.
"""

from __future__ import annotations

import math
import os
import sys

import gymnasium as gym
import mujoco
import numpy as np

from perch_gym.sim import QuadSim

RENDER_MODES = ("human", "rgb_array", "depth_array")


class RenderingUnavailable(RuntimeError):
    """No OpenGL context for offscreen rendering; the message says which ``MUJOCO_GL`` to set."""


def _offscreen_renderer(model: mujoco.MjModel, height: int, width: int) -> mujoco.Renderer:
    """MuJoCo's offscreen renderer, or RenderingUnavailable naming the GL backend that failed."""
    try:
        return mujoco.Renderer(model, height, width)
    except Exception as error:  # mujoco.FatalError, PyOpenGL's errors, a missing library
        backend = os.environ.get("MUJOCO_GL", "(not set)")
        raise RenderingUnavailable(
            f"cannot render offscreen with MUJOCO_GL={backend} ({type(error).__name__}: {error}); "
            "set MUJOCO_GL=egl (EGL, with a GPU driver or Mesa) or MUJOCO_GL=osmesa (software, "
            "needs libOSMesa) before starting Python"
        ) from None


class EpisodeRenderer:
    """Renders one :class:`QuadSim` in one of :data:`RENDER_MODES`.

    Args:
        sim: the simulation to show.
        mode: "human", "rgb_array" or "depth_array".
        width, height: image size, px (the offscreen framebuffer grows to fit).

    """

    def __init__(self, sim: QuadSim, mode: str, width: int, height: int) -> None:
        self.sim, self.mode, self.width, self.height = sim, mode, width, height
        # Draft frames: no shadows, reflections or multisampling. On a CPU renderer
        # (llvmpipe) a 320x240 frame takes about 9 ms instead of 60: the benchmark's MP4s.
        # Set it before the first frame (the multisampling is fixed when the context is made).
        self.draft = False
        self._renderer: mujoco.Renderer | None = None
        self._viewer = None
        self._warned_no_display = False

    def render(self) -> np.ndarray | None:
        """A frame (rgb_array/depth_array) or an update of the viewer (human, returns None)."""
        if self.mode == "human":
            return self._render_human()
        if self._renderer is None:
            # The offscreen framebuffer must hold the requested image.
            visual = self.sim.model.vis.global_
            visual.offwidth, visual.offheight = (
                max(visual.offwidth, self.width),
                max(visual.offheight, self.height),
            )
            if self.draft:
                self.sim.model.vis.quality.offsamples = 0
            self._renderer = _offscreen_renderer(self.sim.model, self.height, self.width)
            self._scene_option = mujoco.MjvOption()
            self._scene_option.flags[mujoco.mjtVisFlag.mjVIS_RANGEFINDER] = False  # hide the proximity rays
        if self.mode == "depth_array":
            self._renderer.enable_depth_rendering()
        else:
            self._renderer.disable_depth_rendering()
        self._renderer.update_scene(self.sim.data, camera=self.camera(), scene_option=self._scene_option)
        if self.draft:
            flags = self._renderer.scene.flags
            flags[mujoco.mjtRndFlag.mjRND_SHADOW] = flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        return self._renderer.render().copy()

    def camera(self) -> mujoco.MjvCamera:
        """A free camera looking at the midpoint of vehicle and board."""
        sim = self.sim
        camera = mujoco.MjvCamera()
        vehicle = sim.data.qpos[:3]
        camera.lookat[:] = 0.5 * (vehicle + sim.plane_centre)
        separation = float(np.linalg.norm(vehicle - sim.plane_centre))
        camera.distance = 1.0 + 1.3 * separation
        # From the free side, 35 deg off the plane's horizontal x axis: the
        # approach is seen nearly side-on and the board's face is visible.
        plane_x = sim.plane_rot[:, 0]
        camera.azimuth = math.degrees(math.atan2(plane_x[1], plane_x[0])) + 35.0
        incline = math.radians(sim.incline_deg)
        camera.elevation = 15.0 * math.cos(incline) - 10.0 * math.sin(
            incline
        )  # below a ceiling, above a ground
        return camera

    def _render_human(self) -> None:
        if self._viewer is None:
            if sys.platform.startswith("linux") and not (
                os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
            ):
                # GLFW would abort the whole process without a display: warn once instead.
                if not self._warned_no_display:
                    gym.logger.warn(
                        "render_mode='human' needs a display; none found, so nothing is shown. "
                        "Use render_mode='rgb_array' headless (MUJOCO_GL=egl)."
                    )
                    self._warned_no_display = True
                return None
            import mujoco.viewer

            self._viewer = mujoco.viewer.launch_passive(self.sim.model, self.sim.data)
        self._viewer.sync()
        return None

    def close(self) -> None:
        """Release the offscreen renderer and the viewer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
