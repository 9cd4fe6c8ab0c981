"""Goal pictures from the simulator's camera rig: the front camera image, or the rig side by side.

Pure: numpy and OpenCV on the simulator's rendered images. ``cogmap sim camera`` saves them (with
their truth, ``evaluation.pictures``) and ``cogmap bench reach`` renders its goals with them. The
panorama is the rig's images side by side in order of decreasing mount yaw (left camera first),
the format perception's ``ViewQuery`` splits back into the rig's cameras.
"""

from __future__ import annotations

import cv2
import numpy as np

from schemas.geometry import wrap_angle
from services.simulator.core import Simulator
from services.simulator.errors import NoCameraError


def _images(sim: Simulator) -> list[np.ndarray]:
    images = sim.camera_images()
    if not images:
        raise NoCameraError("the robot's rig has no camera: there is no picture to take")
    return images


def rig_strip(sim: Simulator, width_px: int | None = None) -> np.ndarray:
    """The rig's images side by side, ordered by decreasing camera yaw, BGR uint8 (scaled to ``width_px``)."""
    images = _images(sim)
    order = sorted(range(len(images)), key=lambda i: -((sim.config.camera.cameras[i].yaw_rad + np.pi) % (2 * np.pi)))
    strip = np.hstack([images[i] for i in order])
    if width_px is None or width_px == strip.shape[1]:
        return strip
    height = max(1, int(round(strip.shape[0] * width_px / strip.shape[1])))
    return np.asarray(cv2.resize(strip, (width_px, height), interpolation=cv2.INTER_NEAREST), dtype=np.uint8)


def front_camera(sim: Simulator) -> np.ndarray:
    """The image of the rig camera looking most nearly ahead (mount yaw closest to 0), BGR uint8."""
    images = _images(sim)
    k = min(range(len(images)), key=lambda i: abs(wrap_angle(sim.config.camera.cameras[i].yaw_rad)))
    return images[k]


def goal_picture(sim: Simulator, *, view: str = "front") -> np.ndarray:
    """A goal picture at the robot's pose (BGR uint8): the front camera image, or the rig's ``panorama``."""
    if view == "front":
        return front_camera(sim)
    return rig_strip(sim)
