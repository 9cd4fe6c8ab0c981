"""Messages a user or the CLI sends: the mission (explore, reach a goal, stop)."""

from __future__ import annotations

from enum import StrEnum

from pydantic import Field

from schemas.base import Image, Message, Point2D
from schemas.limits import MAX_COUNT, Count


class MissionKind(StrEnum):
    """What the robot is asked to do."""

    EXPLORE = "explore"
    REACH = "reach"
    STOP = "stop"


class Mission(Message):
    """The current mission. A newer ``mission_id`` replaces the previous one.

    A reach goal is given by a view id, a picture (perception says which view it is) or a pose in
    the believed frame. ``exploration_weight`` and ``preference_weight`` override the planner's
    defaults when set.
    """

    SERVICE = "mission"
    TOPIC = "command"

    mission_id: Count
    kind: MissionKind
    goal_view_id: int = Field(default=-1, ge=-1, le=MAX_COUNT)
    goal_image: Image | None = None
    goal_believed: Point2D | None = None
    exploration_weight: float | None = Field(default=None, ge=0, le=1e6)
    preference_weight: float | None = Field(default=None, ge=0, le=1e6)
