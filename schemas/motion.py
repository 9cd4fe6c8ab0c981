"""Messages the motion service publishes: velocity commands and move results."""

from __future__ import annotations

from enum import StrEnum

from pydantic import Field

from schemas.base import Message, Pose2D
from schemas.limits import MAX_DISTANCE_M, MAX_DURATION_S, Count, Metres, OptionalId, Radians


class Twist(Message):
    """Velocity command for control tick ``tick`` (lockstep: the simulator steps once per Twist)."""

    SERVICE = "motion"
    TOPIC = "cmd_vel"

    tick: Count
    v_mps: float = Field(ge=-2.0, le=2.0)
    w_radps: float = Field(ge=-10.0, le=10.0)


class MoveStatus(StrEnum):
    """How a move ended."""

    REACHED = "reached"
    BLOCKED = "blocked"
    STALLED = "stalled"
    TIMEOUT = "timeout"
    CANCELLED = "cancelled"


class MoveResult(Message):
    """The honest outcome of one ``MoveTo``.

    ``start_odom`` and ``final_odom`` are wheel-odometry poses (odom frame); ``displacement``
    fields are the motion measured since the move began, rotated into the believed frame the
    goal was given in.
    """

    SERVICE = "motion"
    TOPIC = "result"

    goal_id: Count
    status: MoveStatus
    action: int = Field(ge=-1, le=63, description="The belief action the planner chose, -1 if none.")
    target_place_id: OptionalId
    start_odom: Pose2D
    final_odom: Pose2D
    believed_dx_m: Metres
    believed_dy_m: Metres
    believed_dyaw_rad: Radians
    distance_m: float = Field(ge=0, le=MAX_DISTANCE_M)
    duration_s: float = Field(ge=0, le=MAX_DURATION_S)
    tick: Count
    failure_reason: str = Field(default="", max_length=200)
