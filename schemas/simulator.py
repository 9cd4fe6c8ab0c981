"""Messages the simulator publishes or serves: scan, odometry, camera frames, ground truth.

A real robot replaces the simulator with a bridge that publishes the same scan, odometry and
camera messages. ``TruthState`` is for evaluation only: no agent service may subscribe to it.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from schemas.base import Frozen, Image, Message


class LaserScan(Message):
    """One 360-degree 2-D lidar sweep in the robot frame.

    ``ranges_m`` holds ``beam_count`` little-endian float32 values. A beam with no return reads
    ``range_max_m``; a dropped-out (invalid) beam reads 0.0, below ``range_min_m``.
    """

    SERVICE = "sim"
    TOPIC = "scan"

    tick: int = Field(ge=0, description="Control tick this sweep belongs to.")
    angle_min_rad: float
    angle_increment_rad: float = Field(gt=0)
    range_min_m: float = Field(ge=0)
    range_max_m: float = Field(gt=0)
    beam_count: int = Field(gt=0, le=100_000)
    ranges_m: bytes

    @model_validator(mode="after")
    def _check(self) -> LaserScan:
        if len(self.ranges_m) != 4 * self.beam_count:
            raise ValueError(f"ranges_m has {len(self.ranges_m)} bytes, expected {4 * self.beam_count}")
        if self.range_min_m >= self.range_max_m:
            raise ValueError(f"range_min_m {self.range_min_m} must be below range_max_m {self.range_max_m}")
        return self


class Odometry(Message):
    """Wheel odometry in the odom frame (drifts: it is integrated from the wheels)."""

    SERVICE = "sim"
    TOPIC = "odom"

    tick: int = Field(ge=0)
    odom_x_m: float
    odom_y_m: float
    odom_yaw_rad: float
    v_mps: float
    w_radps: float


class CameraRequest(Message):
    """Ask the simulator (queryable ``sim/camera``) for the current frames of its camera rig."""

    SERVICE = "sim"
    TOPIC = "camera"


class CameraIntrinsics(Frozen):
    """Pinhole intrinsics of one camera, pixels."""

    fx_px: float = Field(gt=0)
    fy_px: float = Field(gt=0)
    cx_px: float
    cy_px: float


class CameraExtrinsics(Frozen):
    """Pose of one camera in the robot base frame: metres and radians (yaw about z, pitch about y)."""

    x_m: float = 0.0
    y_m: float = 0.0
    z_m: float = 0.25
    yaw_rad: float = 0.0
    pitch_rad: float = 0.0


class CameraImage(Frozen):
    """One camera's image with its calibration, as a camera driver would describe it."""

    camera_name: str = Field(min_length=1, max_length=64)
    image: Image
    intrinsics: CameraIntrinsics
    extrinsics: CameraExtrinsics
    hfov_rad: float = Field(gt=0, lt=3.2)


class CameraFrames(Message):
    """The reply to ``CameraRequest``: one image per camera of the rig, taken at ``tick``."""

    SERVICE = "sim"
    TOPIC = "camera_frames"

    tick: int = Field(ge=0)
    cameras: list[CameraImage] = Field(min_length=1, max_length=16)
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
        v1 (rev 2): ``reachable_area_m2`` (optional, default 0) and ``coverage_ceiling`` (optional,
        default None); ``covered_m2`` and ``coverage_fraction`` count the reachable area only (before:
        every free cell of the map).
    """

    SERVICE = "sim"
    TOPIC = "truth"

    tick: int = Field(ge=0)
    sim_time_s: float = Field(ge=0)
    true_x_m: float
    true_y_m: float
    true_yaw_rad: float
    distance_m: float = Field(ge=0)
    covered_m2: float = Field(ge=0)
    coverage_fraction: float = Field(ge=0, le=1)
    free_area_m2: float = Field(ge=0)
    contacts: int = Field(ge=0, description="Ticks in which the robot touched geometry.")
    start_x_m: float = Field(default=0.0, description="True start pose (origin of the odom frame), world x.")
    start_y_m: float = 0.0
    start_yaw_rad: float = 0.0
    reachable_area_m2: float = Field(default=0.0, ge=0, description="Area reachable from the start, m² "
                                     "(0: a rev-1 sender, coverage over all free cells).")
    coverage_ceiling: float | None = Field(default=None, ge=0, le=1, description="Share of the reachable area "
                                           "scans from every reachable point would see (None: not computed yet).")


class SimCommand(Message):
    """A harness command to the simulator: teleport the robot (interventions, kidnapping)."""

    SERVICE = "harness"
    TOPIC = "sim_command"

    command_id: int = Field(ge=0)
    kind: Literal["teleport"]
    true_x_m: float
    true_y_m: float
    true_yaw_rad: float
    move_odometry: bool = Field(
        default=False, description="Also move wheel odometry (a person carrying the robot does not)."
    )
