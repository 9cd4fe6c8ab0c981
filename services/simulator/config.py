"""Configuration of the simulator: world, clock, robot, lidar, cameras, odometry and scenario.

Pure data (pydantic models, validated at the edge). The defaults are the paper's robot: a TurtleBot3
Waffle (0.22 m disc, 0.26 m/s, 1.82 rad/s), a 360-beam 0.12-12 m lidar with 0.01 m noise and three
2.0 rad cameras at 0.25 m (yaw 0 and +-120 degrees): the ``tb3`` rig.

The lidar and cameras come from the robot's rig (``body.rig``, ``schemas.rig``): ``lidar`` and
``camera`` start as the rig's, and keys given here explicitly (``--set lidar.noise_std_m=0``) win.
"""

from __future__ import annotations

import math
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from schemas.rig import SensorRig
from schemas.robot import RobotBody


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class RobotConfig(_Model):
    """The robot's velocity and acceleration limits (its size is ``SimulatorConfig.body``)."""

    max_v_mps: float = Field(default=0.26, gt=0)
    max_w_radps: float = Field(default=1.82, gt=0)
    max_accel_mps2: float = Field(default=1.0, gt=0, description="Linear acceleration limit.")
    max_alpha_radps2: float = Field(default=6.0, gt=0, description="Angular acceleration limit.")


class LidarConfig(_Model):
    """The 2-D lidar: its field of view, beams, range limits, noise and dropout.

    Beams turn counter-clockwise (``schemas.rig``): a 360-degree lidar starts at the robot's x axis,
    a narrower one spans ``-fov/2 .. fov/2`` with both edges included.
    """

    fov_rad: float = Field(default=2.0 * math.pi, gt=0.1, le=2.0 * math.pi + 1e-9)
    beam_count: int = Field(default=360, gt=1, le=100_000)
    range_min_m: float = Field(default=0.12, ge=0)
    range_max_m: float = Field(default=12.0, gt=0)
    noise_std_m: float = Field(default=0.01, ge=0)
    dropout_fraction: float = Field(default=0.0, ge=0, le=1, description="Share of beams reading 0.0.")

    @model_validator(mode="after")
    def _check(self) -> LidarConfig:
        if self.range_min_m >= self.range_max_m:
            raise ValueError(f"range_min_m {self.range_min_m} must be below range_max_m {self.range_max_m}")
        return self


class CameraConfig(_Model):
    """One camera of the rig: pose in the robot frame (m, rad) and horizontal field of view (rad)."""

    name: str = Field(min_length=1, max_length=64)
    yaw_rad: float = 0.0
    hfov_rad: float = Field(default=2.0, gt=0.05, lt=3.1)
    x_m: float = 0.0
    y_m: float = 0.0
    z_m: float = Field(default=0.25, gt=0)


def _default_cameras() -> list[CameraConfig]:
    return [
        CameraConfig(name="front", yaw_rad=0.0),
        CameraConfig(name="left", yaw_rad=2.0 * math.pi / 3.0),
        CameraConfig(name="right", yaw_rad=-2.0 * math.pi / 3.0),
    ]


class CameraRigConfig(_Model):
    """The camera rig and the renderer's look (image size, lighting, wall height)."""

    cameras: list[CameraConfig] = Field(default_factory=_default_cameras, min_length=0, max_length=16)
    width_px: int = Field(default=96, gt=1, le=2048)
    height_px: int = Field(default=64, gt=1, le=2048)
    gain: float = Field(default=1.0, gt=0, description="Lighting: pixel = gain * colour + offset.")
    offset: float = Field(default=0.0, ge=-255, le=255)
    wall_height_m: float = Field(default=2.0, gt=0)
    max_range_m: float = Field(default=40.0, gt=0)
    noise_std: float = Field(default=0.0, ge=0, description="Pixel noise (grey levels).")


class OdometryConfig(_Model):
    """Wheel odometry noise and drift.

    The measured speeds are ``v * (1 + scale_error + n_v)`` and
    ``w * (1 + n_w) + yaw_bias_radps + yaw_bias_rad_per_m * |v|`` with ``n_v``, ``n_w`` zero-mean
    Gaussian of standard deviation ``v_noise_frac`` and ``w_noise_frac`` drawn every tick.
    """

    scale_error: float = Field(default=0.0, gt=-0.5, lt=0.5, description="Distance scale error (0.05 = +5 %).")
    yaw_bias_radps: float = 0.0
    yaw_bias_rad_per_m: float = 0.0
    v_noise_frac: float = Field(default=0.01, ge=0)
    w_noise_frac: float = Field(default=0.01, ge=0)


class InterventionConfig(_Model):
    """The person watching the run (the paper's interventions), as a rule of the world.

    When the robot has not moved ``progress_m`` for ``no_progress_s`` of simulated time, it is carried
    back to the last place a move reached (``MoveResult`` REACHED; else its start), wheels still, and
    ``TruthState.interventions`` counts it. Decided on simulated time inside the simulator, so an
    intervention happens at the same tick however loaded the machine is (the harness used to send a
    teleport that landed whenever it arrived).
    """

    enabled: bool = False
    no_progress_s: float = Field(default=60.0, gt=0)
    progress_m: float = Field(default=0.5, gt=0)


class FleetRobotConfig(_Model):
    """One robot of a fleet the simulator hosts: its id, where it starts, its body and rig.

    ``start`` ``[x_m, y_m, yaw_rad]`` overrides ``start_index`` (into the world's starts); ``body`` None:
    the simulator's own.
    """

    robot_id: str = Field(pattern=r"^[a-z0-9][a-z0-9_\-]*$", max_length=64)
    start: tuple[float, float, float] | None = None
    start_index: int = Field(default=0, ge=0)
    body: RobotBody | None = None


class SimulatorConfig(_Model):
    """Configuration of the simulator service (``--set lidar.noise_std_m=0`` etc.).

    ``world`` names a shipped world (``worlds.maps.WORLD_NAMES``: the warehouses, ``bookstore``,
    ``depot``) or is a path to a map_server yaml or to a folder holding one (``cogmap world generate``);
    a scenario that names its world overrides it, and ``map_path`` overrides both.
    ``start`` ``[x_m, y_m, yaw_rad]`` overrides ``start_index`` into the world's ``starts.toml`` entry.
    """

    world: str = "warehouse_small"
    map_path: str | None = None
    seed: int = Field(default=0, ge=0)
    start: tuple[float, float, float] | None = None
    start_index: int = Field(default=0, ge=0)
    clock: Literal["lockstep", "realtime"] = "lockstep"
    speed_factor: float = Field(default=1.0, gt=0, le=100)
    tick_s: float = Field(default=0.1, gt=0, le=1.0)
    substeps: int = Field(default=10, ge=1, le=1000)
    republish_period_s: float = Field(default=1.0, gt=0)
    command_timeout_s: float = Field(default=1.0, gt=0, description="Realtime: stop after this silence.")
    coverage_enabled: bool = True
    ceiling_enabled: bool = Field(default=True, description="Compute the coverage ceiling (what scans from every "
                                  "reachable point would see) in the background at start, or load it from "
                                  "the checkpoint or ceiling_cache_dir.")
    ceiling_spacing_m: float = Field(default=0.5, gt=0, le=5, description="Lattice of the ceiling's scan points "
                                     "(0.5 m equals 0.125 m on the measured worlds, ARCHITECTURE.md).")
    ceiling_cache_dir: str | None = Field(default=None, description="Folder of computed ceilings shared by runs "
                                          "(one file per world and reachable area).")
    ceiling_budget_ms: float = Field(default=40.0, gt=0, description="Wall time spent on the ceiling per idle "
                                     "period while it is computed.")
    scenario: str | None = Field(default=None, description="Path of a scenario TOML file.")
    state_dir: str | None = Field(default=None, description="Checkpoint folder: a restarted simulator goes on "
                                  "from the saved tick, poses and coverage (None: start afresh).")
    checkpoint_every_ticks: int = Field(default=5, ge=1, description="Pose checkpoint period; coverage is "
                                        "saved ten times less often, and both on teleports and on stop.")
    body: RobotBody = Field(default_factory=RobotBody, description="The robot's size (schemas.robot).")
    robot: RobotConfig = RobotConfig()
    lidar: LidarConfig = LidarConfig()
    camera: CameraRigConfig = CameraRigConfig()
    odometry: OdometryConfig = OdometryConfig()
    interventions: InterventionConfig = InterventionConfig()
    fleet: list[FleetRobotConfig] = Field(default_factory=list, max_length=16, description="Several robots in "
                                          "this one world (services.simulator.fleet), each under its own robot "
                                          "id; empty: one robot, under the service's own id.")

    @model_validator(mode="before")
    @classmethod
    def _from_rig(cls, data: Any) -> Any:
        """``lidar`` and ``camera`` start as ``body.rig``'s; their keys given explicitly win."""
        if not isinstance(data, dict):
            return data
        body = data.get("body")
        rig = (body if isinstance(body, RobotBody) else RobotBody.model_validate(body or {})).rig
        out = dict(data)
        out["lidar"] = {**rig_lidar(rig), **_given(data.get("lidar"))}
        out["camera"] = {**rig_cameras(rig), **_given(data.get("camera"))}
        return out


def member_config(config: SimulatorConfig, robot: FleetRobotConfig) -> SimulatorConfig:
    """The configuration of one fleet robot: the simulator's, with the robot's body (its rig's sensors).

    A robot of another rig than the simulator's gets that rig's lidar and cameras (the simulator's
    explicit ``lidar``/``camera`` keys then do not apply to it).
    """
    data = config.model_dump()
    data["fleet"] = []
    if robot.body is not None and robot.body != config.body:
        data["body"] = robot.body.model_dump()
        if robot.body.rig != config.body.rig:
            data.pop("lidar")
            data.pop("camera")
    return SimulatorConfig.model_validate(data)


def rig_lidar(rig: SensorRig) -> dict[str, Any]:
    """The ``LidarConfig`` fields a rig sets."""
    return rig.lidar.model_dump()


def rig_cameras(rig: SensorRig) -> dict[str, Any]:
    """The ``CameraRigConfig`` fields a rig sets (its cameras and image size)."""
    return {"cameras": [c.model_dump() for c in rig.camera_list], "width_px": rig.width_px,
            "height_px": rig.height_px}


def _given(section: Any) -> dict[str, Any]:
    """The keys of a sub-configuration that were given explicitly (a model's set fields, a table's keys)."""
    if isinstance(section, BaseModel):
        return section.model_dump(exclude_unset=True)
    return dict(section) if isinstance(section, dict) else {}


CONFIG_MODEL = SimulatorConfig
"""The model of this service's whole configuration (``runtime.compose.service_config_model`` finds it)."""
