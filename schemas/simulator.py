"""Messages the simulator publishes or serves: scan, odometry, camera frames, ground truth.

A real robot replaces the simulator with a bridge that publishes the same scan, odometry and
camera messages. ``TruthState`` is for evaluation only: no agent service may subscribe to it.
"""

from __future__ import annotations

import array
from typing import Literal

from pydantic import Field, model_validator

from schemas.base import Frozen, Image, Message
from schemas.limits import (
    MAX_AREA_M2,
    MAX_DISTANCE_M,
    MAX_DURATION_S,
    MAX_RANGE_M,
    MAX_SPEED_MPS,
    MAX_TURN_RATE_RADPS,
    Count,
    Metres,
    Radians,
)


class LaserScan(Message):
    """One 2-D lidar sweep in the robot frame: beam ``i`` at ``angle_min_rad + i * angle_increment_rad``.

    A 360-degree lidar, or a narrower fan (a 270-degree lidar sends ``angle_min_rad`` = -3*pi/4): what
    lies outside ``[angle_min, angle_min + (beam_count - 1) * increment]`` was not looked at.
    ``ranges_m`` holds ``beam_count`` little-endian float32 values. A beam with no return reads
    ``range_max_m``; a dropped-out (invalid) beam reads 0.0, below ``range_min_m``, or NaN. Values
    above ``range_max_m`` (and infinities) are refused.
    """

    SERVICE = "sim"
    TOPIC = "scan"

    tick: Count = Field(description="Control tick this sweep belongs to.")
    angle_min_rad: float = Field(ge=-10.0, le=10.0)
    angle_increment_rad: float = Field(gt=0, le=7.0)
    range_min_m: float = Field(ge=0, le=MAX_RANGE_M)
    range_max_m: float = Field(gt=0, le=MAX_RANGE_M)
    beam_count: int = Field(gt=0, le=100_000)
    ranges_m: bytes

    @model_validator(mode="after")
    def _check(self) -> LaserScan:
        if len(self.ranges_m) != 4 * self.beam_count:
            raise ValueError(f"ranges_m has {len(self.ranges_m)} bytes, expected {4 * self.beam_count}")
        if self.range_min_m >= self.range_max_m:
            raise ValueError(f"range_min_m {self.range_min_m} must be below range_max_m {self.range_max_m}")
        ranges = array.array("f")
        ranges.frombytes(self.ranges_m)
        top = self.range_max_m * 1.001
        if not all(0.0 <= r <= top or r != r for r in ranges):  # NaN: an invalid beam, as ROS lidars send
            raise ValueError(f"ranges_m must be NaN or within [0, range_max_m = {self.range_max_m:g}] m")
        return self


class Odometry(Message):
    """Wheel odometry in the odom frame (drifts: it is integrated from the wheels)."""

    SERVICE = "sim"
    TOPIC = "odom"

    tick: Count
    odom_x_m: Metres
    odom_y_m: Metres
    odom_yaw_rad: Radians
    v_mps: float = Field(ge=-MAX_SPEED_MPS, le=MAX_SPEED_MPS)
    w_radps: float = Field(ge=-MAX_TURN_RATE_RADPS, le=MAX_TURN_RATE_RADPS)


class CameraRequest(Message):
    """Ask the simulator (queryable ``sim/camera``) for the current frames of its camera rig."""

    SERVICE = "sim"
    TOPIC = "camera"


class CameraIntrinsics(Frozen):
    """Pinhole intrinsics of one camera, pixels."""

    fx_px: float = Field(gt=0, le=1e6)
    fy_px: float = Field(gt=0, le=1e6)
    cx_px: float = Field(ge=-1e6, le=1e6)
    cy_px: float = Field(ge=-1e6, le=1e6)


class CameraExtrinsics(Frozen):
    """Pose of one camera in the robot base frame: metres and radians (yaw about z, pitch about y)."""

    x_m: float = Field(default=0.0, ge=-100, le=100)
    y_m: float = Field(default=0.0, ge=-100, le=100)
    z_m: float = Field(default=0.25, ge=-100, le=100)
    yaw_rad: Radians = 0.0
    pitch_rad: Radians = 0.0


class CameraImage(Frozen):
    """One camera's image with its calibration, as a camera driver would describe it."""

    camera_name: str = Field(min_length=1, max_length=64)
    image: Image
    intrinsics: CameraIntrinsics
    extrinsics: CameraExtrinsics
    hfov_rad: float = Field(gt=0, lt=3.2)


class CameraFrames(Message):
    """The reply to ``CameraRequest``: one image per camera of the rig, taken at ``tick``.

    A rig may have any number of cameras, none included (a lidar-only robot replies with none).

    Change log:
        v1 (rev 1): ``cameras`` may be empty (before: at least one). The fields are unchanged, so
        every rev-0 payload still decodes; a rev-0 reader refuses an empty list.
    """

    SERVICE = "sim"
    TOPIC = "camera_frames"

    tick: Count
    cameras: list[CameraImage] = Field(min_length=0, max_length=16)
    blackout: bool = False


class TruthState(Message):
    """Ground truth for evaluation: true pose, distance driven and lidar coverage.

    ``start_*`` is the robot's true pose at the start of the run, where the odom frame (and so the
    belief's frame) began: a viewer that joins mid-run places believed poses in the world frame by
    ``start ∘ believed``.

    Coverage is measured over the area reachable from the start (``reachable_area_m2``: where a disc
    of the robot's radius can go, plus the free cells within its radius): ``covered_m2`` is the part
    of it the lidar has seen, ``coverage_fraction`` their ratio. ``coverage_ceiling`` is the share of
    that area scans from every reachable point would see (None until computed); coverage never
    exceeds it.

    Change log:
        v1 (rev 1): ``start_x_m``, ``start_y_m``, ``start_yaw_rad`` (optional, default 0; a rev-0
        payload still decodes).
        v1 (rev 2): ``reachable_area_m2`` (optional, default 0), ``coverage_ceiling`` (optional,
        default None) and ``interventions`` (optional, default 0); ``covered_m2`` and
        ``coverage_fraction`` count the reachable area only (before: every free cell of the map).
        v1 (rev 3): a fleet's fields (all optional; one robot alone leaves them at their defaults):
        ``robot_collisions``, ``robot_contacts``, ``team_covered_m2``, ``team_coverage_fraction``,
        ``overlap_m2``.

    In a fleet (several robots in one world) each robot's truth carries the team's coverage too: the
    union of what every robot's lidar saw over the reachable area, and the part seen by two or more.
    """

    SERVICE = "sim"
    TOPIC = "truth"

    tick: Count
    sim_time_s: float = Field(ge=0, le=MAX_DURATION_S)
    true_x_m: Metres
    true_y_m: Metres
    true_yaw_rad: Radians
    distance_m: float = Field(ge=0, le=MAX_DISTANCE_M)
    covered_m2: float = Field(ge=0, le=MAX_AREA_M2)
    coverage_fraction: float = Field(ge=0, le=1)
    free_area_m2: float = Field(ge=0, le=MAX_AREA_M2)
    contacts: Count = Field(description="Ticks in which the robot touched geometry.")
    start_x_m: Metres = Field(default=0.0, description="True start pose (origin of the odom frame), world x.")
    start_y_m: Metres = 0.0
    start_yaw_rad: Radians = 0.0
    interventions: Count = Field(default=0, description="Times the robot was carried back for making no "
                                 "progress (the simulator's intervention rule).")
    reachable_area_m2: float = Field(default=0.0, ge=0, description="Area reachable from the start, m² "
                                     "(0: a rev-1 sender, coverage over all free cells).")
    coverage_ceiling: float | None = Field(default=None, ge=0, le=1, description="Share of the reachable area "
                                           "scans from every reachable point would see (None: not computed yet).")
    robot_collisions: Count = Field(default=0, description="Times this robot began touching another robot.")
    robot_contacts: Count = Field(default=0, description="Ticks in which it touched another robot.")
    team_covered_m2: float | None = Field(default=None, ge=0, le=MAX_AREA_M2, description="A fleet: reachable "
                                          "area some robot's lidar has seen, m² (None: one robot alone).")
    team_coverage_fraction: float | None = Field(default=None, ge=0, le=1, description="A fleet: "
                                                 "team_covered_m2 over the reachable area.")
    overlap_m2: float | None = Field(default=None, ge=0, le=MAX_AREA_M2, description="A fleet: reachable "
                                     "area seen by two robots or more, m².")


class SimCommand(Message):
    """A harness command to the simulator: teleport the robot (interventions, kidnapping)."""

    SERVICE = "harness"
    TOPIC = "sim_command"

    command_id: Count
    kind: Literal["teleport"]
    true_x_m: Metres
    true_y_m: Metres
    true_yaw_rad: Radians
    move_odometry: bool = Field(
        default=False, description="Also move wheel odometry (a person carrying the robot does not)."
    )
