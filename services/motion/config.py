"""Configuration of the motion service: controller gains and limits, and the adapter's clock.

Pure data (pydantic models validated at the edge). The defaults are the paper's robot, a TurtleBot3
Waffle: a 0.22 m disc, 0.26 m/s and 1.82 rad/s, controlled at 10 Hz of simulated time.
"""

from __future__ import annotations

import math
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from schemas.robot import RobotBody, share_body


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class ControllerConfig(_Model):
    """The potential-field controller (``services.motion.controller``).

    Distances are metres from the robot centre unless called *travel* (how far the robot centre can
    move along a heading before its safety disc touches a lidar point).
    """

    control_period_s: float = Field(default=0.1, gt=0, le=1.0, description="Simulated time per tick.")
    max_v_mps: float = Field(default=0.26, gt=0, le=2.0)
    max_w_radps: float = Field(default=1.82, gt=0, le=10.0)
    max_accel_mps2: float = Field(default=0.8, gt=0, description="Linear acceleration (and braking) limit.")
    max_alpha_radps2: float = Field(default=5.0, gt=0, description="Angular acceleration limit.")
    body: RobotBody = Field(default_factory=RobotBody, description="The robot's radius (schemas.robot).")
    safety_margin_m: float = Field(
        default=0.05, gt=0, le=1.0,
        description="Safety distance = robot radius + this: no motion toward a lidar point nearer than it.")
    contact_margin_m: float = Field(
        default=0.02, ge=0, description="Clearance kept when sliding past a point already inside the safety distance.")
    approach_veto_rad: float = Field(
        default=math.radians(50), gt=0, le=math.pi / 2,
        description="A point inside the safety distance vetoes headings within this angle of it.")
    stop_distance_m: float = Field(
        default=0.2, gt=0, description="Free travel a heading needs to count as open; none open = blocked.")
    slowdown_travel_m: float = Field(
        default=0.5, gt=0, description="Forward speed scales down linearly below this free travel ahead.")
    lookahead_m: float = Field(
        default=0.5, gt=0, description="Free travel the potential-field heading needs (or the waypoint distance).")
    attraction_gain: float = Field(default=1.0, gt=0, description="Magnitude of the (unit) pull to the waypoint.")
    repulsion_gain: float = Field(default=0.03, ge=0, description="Gain of the lidar repulsion, per radian of scan.")
    influence_m: float = Field(default=0.45, gt=0, description="Clearance beyond which a lidar point does not repel.")
    repulsion_half_fov_rad: float = Field(
        default=math.radians(100), gt=0, le=math.pi,
        description="Only points within this angle of the robot's heading (robot frame) repel.")
    heading_gain: float = Field(default=2.5, gt=0, description="Turn rate per radian of heading error, 1/s.")
    turn_in_place_rad: float = Field(default=0.6, gt=0, le=math.pi, description="Larger heading errors turn in place.")
    goal_slowdown_m: float = Field(
        default=0.35, gt=0, description="Speed scales with distance below this near the goal.")
    min_v_mps: float = Field(default=0.04, ge=0, description="Crawl speed near the goal.")
    intermediate_tolerance_m: float = Field(
        default=0.3, gt=0, description="Tolerance of intermediate waypoints (at least the goal's tolerance).")
    heading_step_rad: float = Field(
        default=math.radians(5), gt=0, le=0.5, description="Resolution of the escape headings.")
    escape_cone_rad: float = Field(
        default=math.radians(90), gt=0, le=math.pi,
        description="Escape headings are at most this far from the goal bearing.")
    escape_after_s: float = Field(
        default=3.0, gt=0, description="Switch to the escape behaviour after this long without progress.")
    blocked_time_s: float = Field(default=2.0, gt=0, description="How long no heading may be open before 'blocked'.")
    stall_time_s: float = Field(default=20.0, gt=0, description="How long without progress before 'stalled'.")
    progress_epsilon_m: float = Field(default=0.05, gt=0, description="Smallest gain in remaining path that counts.")

    @property
    def safety_distance_m(self) -> float:
        """Robot radius plus safety margin, m."""
        return self.body.radius_m + self.safety_margin_m

    @model_validator(mode="after")
    def _check(self) -> ControllerConfig:
        if self.contact_margin_m >= self.safety_margin_m:
            raise ValueError(f"contact_margin_m {self.contact_margin_m} must be below safety_margin_m "
                             f"{self.safety_margin_m}")
        return self


class MotionConfig(_Model):
    """The motion service.

    Attributes:
        clock: ``lockstep`` (answer each tick once; send nothing while idle) or ``realtime`` (the
            simulator steps on the wall clock; send a Twist, zero when idle, on every new tick).
        resend_period_s: Wall-clock silence after which the last Twist is sent again, s.
        planner_service: Liveliness name whose loss cancels the active goal.
        planner_lost_grace_s: Wall-clock time the planner's token may stay away before the goal is
            cancelled, s. Meanwhile the robot holds (lockstep: no tick answered; realtime: zero
            commands); a token that comes back sooner (motion's own session dropped during a stall,
            a router restart) lets the goal go on where it was.
        body: The robot's size and action model (``schemas.robot``); copied into ``controller``.
        controller: The controller's gains and limits.
    """

    body: RobotBody = Field(default_factory=RobotBody)
    clock: Literal["lockstep", "realtime"] = "lockstep"
    resend_period_s: float = Field(default=0.5, gt=0)
    planner_service: str = Field(default="planner", min_length=1)
    planner_lost_grace_s: float = Field(default=2.0, ge=0)
    controller: ControllerConfig = Field(default_factory=ControllerConfig)

    @model_validator(mode="before")
    @classmethod
    def _share_body(cls, data: Any) -> Any:
        return share_body(data, "controller")


CONFIG_MODEL = MotionConfig
"""The model of this service's whole configuration (``runtime.compose.service_config_model`` finds it)."""
