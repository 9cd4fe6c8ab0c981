"""The plan data a strategy returns, the strategy protocol, and small helpers every strategy uses.

Pure data: frozen dataclasses, no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Protocol

from schemas.base import Point2D, Pose2D
from schemas.belief import BeliefState
from schemas.planner import CandidateTerms, DecisionDiagnostics, PlannerMode
from services.planner.config import PlannerConfig
from services.planner.graph import PlaceGraph
from services.planner.picture import PictureGoal
from services.planner.team import TeamView


@dataclass(frozen=True, slots=True)
class Goal:
    """What the mission asks for, as the planner sees it.

    Attributes:
        kind: ``"explore"`` or ``"reach"``.
        view_id: Goal view id, -1 if none or not yet known (image goal not matched yet).
        believed_xy_m: Goal pose in the believed frame, or None.
        exploration_weight: Mission override of the exploration weight, or None.
        preference_weight: Mission override of the preference weight, or None.
        picture: A goal given as a picture: the belief over the places it may show (``picture``).
    """

    kind: Literal["explore", "reach"]
    view_id: int = -1
    believed_xy_m: tuple[float, float] | None = None
    exploration_weight: float | None = None
    preference_weight: float | None = None
    picture: PictureGoal | None = None

    @property
    def is_specified(self) -> bool:
        """Whether the goal can be scored on the map (a view id, a pose or a picture)."""
        return self.view_id >= 0 or self.believed_xy_m is not None or self.picture is not None


@dataclass(frozen=True, slots=True)
class Plan:
    """A decision before it goes on the wire.

    Attributes:
        mode: What the planner was doing.
        action: Chosen action, -1 if none.
        target_place_id: Belief place id the move aims at, -1 if none.
        candidates: Per-candidate terms (weighted, nats) and probabilities.
        waypoints: Where to drive (believed frame; odom frame for the frontier strategy), empty if
            no move is to be made.
        start: ``MoveTo.believed_start`` (None: ``BeliefState.believed``).
        done: Exploration complete (or goal reached): no move.
        reason: Why, for logs and people.
        timeout_s: ``MoveTo.timeout_s``, None for the configured one.
        goal_place_id: The place the move heads for beyond its first step (the best gain minus
            travel cost when exploring with lidar novelty), -1 if none; the next decision's
            ``PlanContext.previous_goal_place_id``.
        diagnostics: The stage that decided and its numbers (``Decision.diagnostics``).
    """

    mode: PlannerMode
    action: int
    target_place_id: int
    candidates: list[CandidateTerms] = field(default_factory=list)
    waypoints: list[Point2D] = field(default_factory=list)
    start: Pose2D | None = None
    done: bool = False
    reason: str = ""
    timeout_s: float | None = None
    goal_place_id: int = -1
    diagnostics: DecisionDiagnostics | None = None


@dataclass(frozen=True, slots=True)
class PlanContext:
    """Inputs of a strategy. ``frontier`` holds the baseline's own state (``frontier.FrontierState``).

    ``previous_goal_place_id`` is the ``Plan.goal_place_id`` of the previous decision (-1 if none):
    the planner stays committed to it (``efe.novelty_commit_nats``) while it still promises novelty.
    ``team`` is what the other robots of a fleet said (``services.planner.team``), None alone.
    """

    graph: PlaceGraph
    belief: BeliefState
    goal: Goal
    frontier: object | None = None
    previous_goal_place_id: int = -1
    team: TeamView | None = None


class PlanningStrategy(Protocol):
    """A planning strategy: one decision from its context."""

    def __call__(self, ctx: PlanContext, config: PlannerConfig) -> Plan:
        """Decide."""
        ...


def point(x_m: float, y_m: float) -> Point2D:
    """A ``Point2D`` of two floats (numpy scalars included)."""
    return Point2D(x_m=float(x_m), y_m=float(y_m))


def top_candidates(candidates: list[CandidateTerms], config: PlannerConfig) -> list[CandidateTerms]:
    """The ``config.max_candidates`` best candidates by value, in action order."""
    if len(candidates) <= config.max_candidates:
        return candidates
    keep = sorted(candidates, key=lambda c: -c.value)[: config.max_candidates]
    return sorted(keep, key=lambda c: c.action)
