"""The robot's sensor rig: its lidar and its cameras, and the rigs cogmap ships by name.

A rig is part of the robot (``RobotBody.rig``), so a compose file's ``[robot]`` table sets it for
every service: ``rig = "forward"`` names a shipped rig, and a ``[robot.rig]`` table names one
(``name``) and overrides its fields (``[robot.rig.lidar]`` keys, or a whole ``cameras`` list).
The simulator renders exactly the rig; the other services read what the sensors send (the scan's
angles, the cameras in ``CameraFrames``), so a real robot's bridge needs no rig at all.

Lidar convention: a 360-degree lidar's beam ``i`` points at ``i * 2*pi / beam_count`` (beam 0 along
the robot's x axis); a narrower one is centred on the x axis, from ``-fov/2`` to ``+fov/2`` with both
edges included (``angle_min_rad``, ``angle_increment_rad``). Pure data (pydantic), no behaviour.
"""

from __future__ import annotations

import math
from typing import Any

from pydantic import Field, model_validator

from schemas.base import Frozen

TWO_PI = 2.0 * math.pi


class LidarSpec(Frozen):
    """The 2-D lidar: field of view, beams, range limits and range noise.

    Attributes:
        fov_rad: Field of view, radians (``2*pi``: all around).
        beam_count: Beams over the field of view.
        range_min_m: Shorter readings are invalid (read 0.0).
        range_max_m: No return within it reads ``range_max_m``.
        noise_std_m: Gaussian range noise, metres.
    """

    fov_rad: float = Field(default=TWO_PI, gt=0.1, le=TWO_PI + 1e-9)
    beam_count: int = Field(default=360, ge=2, le=100_000)
    range_min_m: float = Field(default=0.12, ge=0)
    range_max_m: float = Field(default=12.0, gt=0, le=100.0)
    noise_std_m: float = Field(default=0.01, ge=0, le=1.0)

    @model_validator(mode="after")
    def _check(self) -> LidarSpec:
        if self.range_min_m >= self.range_max_m:
            raise ValueError(f"range_min_m {self.range_min_m} must be below range_max_m {self.range_max_m}")
        return self

    @property
    def full_circle(self) -> bool:
        """Whether the lidar sees all around."""
        return self.fov_rad >= TWO_PI - 1e-9

    @property
    def angle_min_rad(self) -> float:
        """Angle of beam 0 in the robot frame."""
        return 0.0 if self.full_circle else -self.fov_rad / 2.0

    @property
    def angle_increment_rad(self) -> float:
        """Angle between consecutive beams."""
        return TWO_PI / self.beam_count if self.full_circle else self.fov_rad / (self.beam_count - 1)

    @property
    def full_circle_beams(self) -> int:
        """Beams a 360-degree lidar of the same angular spacing would have (what turning in place sees)."""
        return max(3, round(TWO_PI / self.angle_increment_rad))


class CameraSpec(Frozen):
    """One camera of the rig: mount pose in the robot frame (metres, radians) and horizontal field of view."""

    name: str = Field(min_length=1, max_length=64)
    yaw_rad: float = Field(default=0.0, ge=-10.0, le=10.0)
    hfov_rad: float = Field(default=2.0, gt=0.05, lt=3.1)
    x_m: float = Field(default=0.0, ge=-2.0, le=2.0)
    y_m: float = Field(default=0.0, ge=-2.0, le=2.0)
    z_m: float = Field(default=0.25, gt=0, le=5.0)


PANORAMIC_SECTIONS = 4
"""A 360-degree camera is rendered as this many pinhole sections of one ring (each 100 degrees wide)."""


class SensorRig(Frozen):
    """The robot's sensors: one lidar and zero or more cameras of one image size.

    ``panoramic = true`` adds a 360-degree camera: ``PANORAMIC_SECTIONS`` pinhole sections of 100
    degrees at evenly spaced yaws (overlapping, as the images of a real omnidirectional camera are
    unwrapped), named ``pano0``...; a camera list and a 360-degree camera together are refused.

    Attributes:
        name: The rig's name (a shipped one, or the one it was derived from).
        lidar: The lidar.
        cameras: The cameras (none: a lidar-only robot).
        panoramic: A 360-degree camera instead of a camera list.
        width_px: Image width of every camera, pixels.
        height_px: Image height of every camera, pixels.
    """

    name: str = Field(default="tb3", min_length=1, max_length=64)
    lidar: LidarSpec = LidarSpec()
    cameras: tuple[CameraSpec, ...] = Field(default=(), max_length=16)
    panoramic: bool = False
    width_px: int = Field(default=96, gt=1, le=2048)
    height_px: int = Field(default=64, gt=1, le=2048)

    @model_validator(mode="after")
    def _check(self) -> SensorRig:
        if self.panoramic and self.cameras:
            raise ValueError("a rig has either a camera list or a 360-degree camera (panoramic = true), not both")
        names = [c.name for c in self.cameras]
        if len(set(names)) != len(names):
            raise ValueError(f"camera names must differ, got {names}")
        return self

    @property
    def camera_list(self) -> tuple[CameraSpec, ...]:
        """Every camera the simulator renders (a 360-degree camera's sections included)."""
        if not self.panoramic:
            return self.cameras
        width = math.radians(100.0)
        return tuple(CameraSpec(name=f"pano{k}", yaw_rad=TWO_PI * k / PANORAMIC_SECTIONS, hfov_rad=width)
                     for k in range(PANORAMIC_SECTIONS))


RIGS: dict[str, SensorRig] = {
    "tb3": SensorRig(name="tb3", cameras=(
        CameraSpec(name="front", yaw_rad=0.0),
        CameraSpec(name="left", yaw_rad=2.0 * math.pi / 3.0),
        CameraSpec(name="right", yaw_rad=-2.0 * math.pi / 3.0),
    )),
    "forward": SensorRig(name="forward", lidar=LidarSpec(fov_rad=math.radians(270.0), beam_count=271),
                         cameras=(CameraSpec(name="front", yaw_rad=0.0, hfov_rad=math.pi / 2.0),)),
    "lidar_only": SensorRig(name="lidar_only"),
}
"""The shipped rigs: ``tb3`` (the paper's TurtleBot3: 360-degree lidar, three 2.0 rad cameras at 0 and
+-120 degrees), ``forward`` (a 270-degree lidar, one 90-degree front camera) and ``lidar_only``."""

DEFAULT_RIG = "tb3"


def rig_named(name: str) -> SensorRig:
    """The shipped rig called ``name``.

    Raises:
        ValueError: no such rig (the message lists the shipped ones).
    """
    rig = RIGS.get(name)
    if rig is None:
        raise ValueError(f"no rig {name!r} (one of: {', '.join(sorted(RIGS))})")
    return rig


def _merged(base: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merged(out[key], value)
        else:
            out[key] = value
    return out


def resolve_rig(data: Any) -> Any:
    """The raw input of a ``SensorRig`` with a shipped rig's name expanded (for a ``mode="before"`` validator).

    ``"forward"`` becomes that rig; ``{"name": "forward", "lidar": {"fov_rad": 3.0}}`` that rig with
    the given fields replaced (tables merged key by key, lists replaced whole); a table without a
    name overrides ``tb3``. A table with a name of its own is taken as it is (a rig of its own).
    Anything else is returned unchanged.

    Raises:
        ValueError: a string that names no shipped rig.
    """
    if isinstance(data, str):
        return rig_named(data)
    if isinstance(data, dict):
        name = data.get("name", DEFAULT_RIG)
        if isinstance(name, str) and name in RIGS:
            return _merged(RIGS[name].model_dump(), {**data, "name": name})
    return data
