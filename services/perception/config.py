"""Configuration of the perception service: panorama canvas, view memory, lidar sectors, flow.

Pure data (pydantic models, validated at the edge). The cores receive their own frozen sub-model
(``PanoramaConfig``, ``ViewMemoryConfig``, ``SectorConfig``); the adapter reads the rest.
Override on the command line with e.g. ``--set views.new_view_threshold=0.75``.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from schemas.robot import RobotBody, share_body


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class PanoramaConfig(_Model):
    """The panorama canvas and how it is made.

    ``method`` "calibrated" projects every camera onto a cylinder with its intrinsics and
    extrinsics (no feature matching); "stitcher" uses OpenCV's feature-based ``cv2.Stitcher`` for
    rigs without a usable calibration (slow, and it fails on tiny images).
    ``vertical_half_extent`` is the cylinder's half height at unit radius (``tan`` of the half
    vertical field of view); None derives the largest extent every camera covers edge to edge.
    ``below_horizon_fraction``: share of the rows below the horizon (the floor); the canvas spans
    cylinder heights ``extent`` (top) down to ``-extent * f / (1 - f)``.
    ``smoothing_sigma_px``: Gaussian low-pass of the finished panorama (0 disables); it removes
    texture aliasing and makes views less sensitive to a small change of position.
    """

    height_px: int = Field(default=48, ge=8, le=512)
    width_px: int = Field(default=256, ge=32, le=4096)
    method: Literal["calibrated", "stitcher"] = "calibrated"
    vertical_half_extent: float | None = Field(default=None, gt=0, le=10)
    smoothing_sigma_px: float = Field(default=1.0, ge=0, le=10)
    below_horizon_fraction: float = Field(default=0.5, ge=0.05, le=0.95)


class ViewMemoryConfig(_Model):
    """The view memory: matching threshold, heading tolerance and the coarse prefilter.

    ``new_view_threshold``: a panorama whose best SSIM is at or below it becomes a new view (the
    reference's rule, 0.7). ``max_heading_offset_rad``: largest residual rotation searched between a
    world-aligned panorama and a stored one (odometry yaw drift). ``descriptor_*``: size of the
    downsampled, zero-mean, unit-norm panorama used to rank candidates; ``top_k`` of them get the
    exact SSIM.

    The range check (``profiles``): a stored view that has a lidar range profile matches only if
    the query's profile agrees with it on at least ``range_agreement_threshold`` of the bins known
    in both (0 turns the check off), at the panorama's heading shift give or take
    ``range_shift_slack_px`` columns. Two ranges agree within ``range_tolerance_m +
    range_tolerance_fraction * range``. Fewer than ``range_min_overlap`` of the bins known in both
    profiles, or a profile missing on either side, leaves the decision to the panorama alone.

    A rig without cameras makes views of range profiles alone (``ViewMemory.observe_profile``): a
    stored profile within the heading window that agrees on at least ``profile_view_threshold`` of
    the bins known in both is the view, else the profile is a new one.
    """

    new_view_threshold: float = Field(default=0.7, ge=-1, le=1)
    max_heading_offset_rad: float = Field(default=0.35, ge=0, le=3.1416)
    descriptor_height_px: int = Field(default=6, ge=1, le=64)
    descriptor_width_px: int = Field(default=64, ge=8, le=512)
    top_k: int = Field(default=6, ge=1, le=100)
    range_agreement_threshold: float = Field(default=0.7, ge=0, le=1)
    range_tolerance_m: float = Field(default=0.15, ge=0, le=5)
    range_tolerance_fraction: float = Field(default=0.1, ge=0, le=1)
    range_min_overlap: float = Field(default=0.25, gt=0, le=1)
    range_shift_slack_px: int = Field(default=2, ge=0, le=64)
    profile_view_threshold: float = Field(default=0.7, gt=0, le=1)


class LookConfig(_Model):
    """The look log and goal pictures matched against it (``looks``).

    ``top_k``: best looks the gap is taken over. ``candidates``: places a ``ViewMatch`` reports at
    most. ``signature_rows`` x ``signature_cols``: cells of the coarse colour signature of a look;
    ``chroma_gain``: weight of a* and b* against L* in it; ``signature_scale``: RMS distance at
    which a score falls to 1/e. ``distinct_m``: looks farther apart are different places (the gap
    of a score is taken against them). ``front_calibration`` / ``panorama_calibration``: logistic
    ``(a, b, c)`` mapping a score and its gap to the probability that the look was taken within 1 m
    of the picture, measured by ``cogmap bench recognition --fit`` with the rival floors (lattice
    looks 0.8 m apart on warehouse_large, warehouse_small, bookstore and warehouse_mini, 240
    pictures per kind, half of them far from any look; reliability within 0.03 in every bin, AUC
    0.85 front, 0.93 panorama). ``front_rival_floor`` / ``panorama_rival_floor``: a gap is taken
    against at least this rival score, the median of the best rival's score (the best look
    farther than ``distinct_m`` from the picture) on whole-building logs (``--dump``, warehouse_mini
    and warehouse_small: 0.65 front, 0.32 panorama): a log covering a part of the building sees
    fewer rivals than the calibration did. ``max_looks``: no more looks are logged beyond it (a
    bound on memory: 49 KB a look).
    """

    top_k: int = Field(default=24, ge=1, le=200)
    candidates: int = Field(default=12, ge=1, le=32)
    signature_rows: int = Field(default=4, ge=1, le=64)
    signature_cols: int = Field(default=64, ge=8, le=512)
    chroma_gain: float = Field(default=3.0, ge=0, le=10)
    signature_scale: float = Field(default=40.0, gt=0)
    distinct_m: float = Field(default=2.0, gt=0, le=20)
    front_calibration: tuple[float, float, float] = (4.31, -6.1, 17.37)
    panorama_calibration: tuple[float, float, float] = (-0.71, -0.01, 17.82)
    front_rival_floor: float = Field(default=0.65, ge=0, le=1)
    panorama_rival_floor: float = Field(default=0.32, ge=0, le=1)
    max_looks: int = Field(default=20_000, ge=0)


class SectorConfig(_Model):
    """Free distance per action sector from the lidar.

    Sector ``k`` of ``body.sector_count`` covers yaw ``[k, k+1) * 2*pi/n`` in the odometry frame;
    its free distance is a low ``percentile`` of the distances, along the sector's centre line, of
    the lidar points inside a corridor as wide as the robot (``body.radius_m`` either side).
    """

    body: RobotBody = Field(default_factory=RobotBody)
    percentile: float = Field(default=5.0, ge=0, le=50)


class PerceptionConfig(_Model):
    """Configuration of the perception service (``python -m services.perception --set ...``).

    ``state_dir``: where the view memory is saved (atomically) after every new view and restored
    at start; None keeps it in memory only. ``camera_timeout_s``: how long to wait for the camera
    queryable. ``scan_wait_s``: how long an observation may wait for the lidar scan of the move's
    final tick before it goes out with the latest scan there is. ``query_camera_hfov_rad``: field
    of view assumed for a single-camera ``ViewQuery`` image whose size matches no rig camera.
    """

    body: RobotBody = Field(default_factory=RobotBody)
    panorama: PanoramaConfig = PanoramaConfig()
    views: ViewMemoryConfig = ViewMemoryConfig()
    looks: LookConfig = LookConfig()
    sectors: SectorConfig = SectorConfig()
    state_dir: str | None = None
    camera_timeout_s: float = Field(default=10.0, gt=0, le=60)
    scan_wait_s: float = Field(default=10.0, gt=0, le=60)
    query_camera_hfov_rad: float = Field(default=2.0, gt=0.05, lt=3.1)

    @model_validator(mode="before")
    @classmethod
    def _share_body(cls, data: Any) -> Any:
        return share_body(data, "sectors")

    @model_validator(mode="after")
    def _check(self) -> PerceptionConfig:
        if self.views.descriptor_width_px > self.panorama.width_px:
            raise ValueError(
                f"views.descriptor_width_px {self.views.descriptor_width_px} exceeds panorama.width_px "
                f"{self.panorama.width_px}"
            )
        if self.views.descriptor_height_px > self.panorama.height_px:
            raise ValueError(
                f"views.descriptor_height_px {self.views.descriptor_height_px} exceeds panorama.height_px "
                f"{self.panorama.height_px}"
            )
        return self


CONFIG_MODEL = PerceptionConfig
"""The model of this service's whole configuration (``runtime.compose.service_config_model`` finds it)."""
