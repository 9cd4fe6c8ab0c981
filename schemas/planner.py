"""Messages the planner publishes: motion goals and explained decisions."""

from __future__ import annotations

from enum import StrEnum

from pydantic import Field

from schemas.base import Frozen, Message, Point2D, Pose2D
from schemas.limits import MAX_DISTANCE_M, Count, Nats, OptionalId


class MoveTo(Message):
    """Drive through ``waypoints`` (believed frame), starting from ``believed_start``.

    Motion drives by the displacement measured since the move began, rotated from the believed
    frame into odometry by the difference of yaws at the start, so it neither corrects nor hides
    drift. A newer ``goal_id`` cancels the current goal.
    """

    SERVICE = "planner"
    TOPIC = "goal"

    goal_id: Count
    waypoints: list[Point2D] = Field(min_length=1, max_length=10_000)
    believed_start: Pose2D
    tolerance_m: float = Field(default=0.15, gt=0, le=5)
    timeout_s: float = Field(default=60.0, gt=0, le=3600)
    action: int = Field(default=-1, ge=-1, le=63)
    target_place_id: OptionalId = -1


class PlannerMode(StrEnum):
    """What the planner was doing when it decided."""

    EXPLORE = "explore"
    GOAL = "goal"
    RELOCALISE = "relocalise"
    FRONTIER = "frontier"
    IDLE = "idle"


class DecisionStage(StrEnum):
    """Which rule of the strategy made a decision (``ARCHITECTURE.md``, planner)."""

    NOT_IN_MAP = "not_in_map"
    RELOCALISE = "relocalise"
    GOAL_REACHED = "goal_reached"
    GOAL_POSE = "goal_pose"
    GOAL_PROBE = "goal_probe"
    ISLAND_EXIT = "island_exit"
    KNOWN_PATH = "known_path"
    EXPLORE_PATH = "explore_path"
    EXPLORE_COMPLETE = "explore_complete"
    TREE_SEARCH = "tree_search"
    FRONTIER = "frontier"
    FRONTIER_WAITING = "frontier_waiting"
    FRONTIER_COMPLETE = "frontier_complete"


class DecisionDiagnostics(Frozen):
    """The numbers behind a decision, as data (``reason`` is the same for people).

    Terms are the chosen policy's, weighted, in nats (higher value is better; ``None`` where the
    stage has no such term). Paths are counted in steps of the map's step length.
    """

    stage: DecisionStage
    goal_place_id: OptionalId = Field(default=-1, description="Where the policy heads beyond its first step.")
    path_steps: float | None = Field(default=None, ge=0, le=MAX_DISTANCE_M)
    path_length_m: float | None = Field(default=None, ge=0, le=MAX_DISTANCE_M)
    info_gain_nats: Nats | None = None
    utility_nats: Nats | None = None
    collision_cost_nats: Nats | None = None
    step_cost_nats: Nats | None = None
    value_nats: Nats | None = None
    tree_depth: int | None = Field(default=None, ge=0)
    simulations: int | None = Field(default=None, ge=0)
    hypotheses: int | None = Field(default=None, ge=0, description="Re-localisation: places told apart.")


class CandidateTerms(Frozen):
    """The expected-free-energy terms of one root action (higher value is better)."""

    action: int = Field(ge=0, le=63)
    target_place_id: OptionalId
    info_gain: Nats
    utility: Nats
    collision_cost: Nats
    visits: Count
    value: Nats
    probability: float = Field(ge=0, le=1)


class Decision(Message):
    """One planning decision with its explanation; ``done`` ends an exploration.

    Change log:
        v1 (rev 1): ``diagnostics`` (optional; a rev-0 payload still decodes).
    """

    SERVICE = "planner"
    TOPIC = "decision"

    step: Count
    mode: PlannerMode
    action: int = Field(ge=-1, le=63)
    target_place_id: OptionalId
    goal_id: OptionalId = Field(description="The MoveTo sent for this decision, -1 if none.")
    candidates: list[CandidateTerms] = Field(default_factory=list, max_length=64)
    latency_ms: float = Field(ge=0, le=1e9)
    done: bool = False
    reason: str = Field(default="", max_length=200)
    believed_pose: Pose2D | None = None
    diagnostics: DecisionDiagnostics | None = None


class Intent(Message):
    """What one robot of a team is doing, for the other robots' planners (``cogmap/*/planner/intent``).

    Published with every decision of a fleet's planner. Poses are in the team's common frame (the world
    frame the robots' known start poses are given in; ``ARCHITECTURE.md``, "Several robots"): each
    planner turns its believed frame into it with its own start pose.
    ``stamp_ns`` is the simulated time of the observation the decision answered.
    """

    SERVICE = "planner"
    TOPIC = "intent"

    robot_id: str = Field(pattern=r"^[a-z0-9][a-z0-9_\-]*$", max_length=64)
    step: Count
    pose: Pose2D = Field(description="Believed pose, team frame.")
    target: Point2D | None = Field(default=None, description="Where its exploration heads (the goal place of "
                                   "its decision), team frame; None when it has none.")
    done: bool = False
