"""A team of robots exploring one building: what the other robots said, and the novelty it leaves.

Each planner of a fleet publishes an ``Intent`` with every decision (its believed pose and the place
its exploration heads for, in the team's common frame) and hears the others' (``cogmap/*/planner/
intent``). Nothing else is shared: no map, no grid.

The rule (``ARCHITECTURE.md``, "Several robots"): novelty another robot has seen, or is about to
see, counts as already seen. A place within ``trail_radius_m`` of anywhere another robot has been
is *seen*: its information gain is multiplied by ``1 - novelty_discount``, for the choice of where
to go and for the stop rule (the team has seen it). A place within ``target_radius_m`` of another
robot's current target is *about to be seen*: discounted likewise for the choice only; when that
leaves nothing worth the way, the robot goes for the best of those (it helps rather than stops
while another is still on its way).

Frames: every belief keeps its own frame (the odometry frame of its first observation, which is the
robot's start); the planner is given its start pose in the team frame (``TeamConfig.origin``, the
known start), so ``team = origin ∘ believed``.

Determinism: an intent counts only once its simulated time (``Intent.stamp_ns``, the observation it
answered) is strictly before the observation being decided on. Robots of one fleet share one clock,
and an intent made at the same tick as this decision may or may not have arrived: it is never used.
Pure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from schemas.base import Point2D, Pose2D
from schemas.geometry import wrap_angle
from schemas.planner import Intent
from services.planner.graph import FloatArray, PlaceGraph

MAX_TRAIL = 4000
"""Poses kept per other robot (one a decision: hours of exploration)."""
_HISTORY = 8


def to_team(origin: tuple[float, float, float], x_m: float, y_m: float) -> tuple[float, float]:
    """A believed-frame point in the team frame (``origin`` is the robot's start pose there)."""
    ox, oy, oyaw = origin
    c, s = math.cos(oyaw), math.sin(oyaw)
    return ox + c * x_m - s * y_m, oy + s * x_m + c * y_m


def from_team(origin: tuple[float, float, float], x_m: float, y_m: float) -> tuple[float, float]:
    """A team-frame point in this robot's believed frame."""
    ox, oy, oyaw = origin
    c, s = math.cos(oyaw), math.sin(oyaw)
    dx, dy = x_m - ox, y_m - oy
    return c * dx + s * dy, -s * dx + c * dy


def make_intent(robot_id: str, origin: tuple[float, float, float], *, step: int, stamp_ns: int, pose: Pose2D,
                target: tuple[float, float] | None, done: bool) -> Intent:
    """This robot's ``Intent`` (believed-frame pose and target turned into the team frame)."""
    x, y = to_team(origin, pose.x_m, pose.y_m)
    yaw = wrap_angle(origin[2] + pose.yaw_rad)
    goal = None
    if target is not None:
        tx, ty = to_team(origin, *target)
        goal = Point2D(x_m=tx, y_m=ty)
    return Intent(stamp_ns=stamp_ns, robot_id=robot_id, step=step, pose=Pose2D(x_m=x, y_m=y, yaw_rad=yaw),
                  target=goal, done=done)


@dataclass
class TeamState:
    """What the other robots said: their recent intents and their trail (team frame)."""

    own_id: str
    intents: dict[str, list[Intent]] = field(default_factory=dict)
    trails: dict[str, list[tuple[int, float, float]]] = field(default_factory=dict)

    def observe(self, intent: Intent) -> None:
        """Keep another robot's intent (one's own, and a repeat of a step already kept, are ignored)."""
        if intent.robot_id == self.own_id:
            return
        history = self.intents.setdefault(intent.robot_id, [])
        if history and intent.step <= history[-1].step:
            return
        history.append(intent)
        del history[:-_HISTORY]
        trail = self.trails.setdefault(intent.robot_id, [])
        trail.append((intent.stamp_ns, intent.pose.x_m, intent.pose.y_m))
        del trail[:-MAX_TRAIL]

    def view(self, stamp_ns: int, origin: tuple[float, float, float]) -> TeamView:
        """The others as this decision may see them (intents from before ``stamp_ns``), believed frame."""
        targets: list[tuple[float, float]] = []
        trail: list[tuple[float, float]] = []
        for rid in sorted(self.intents):
            earlier = [i for i in self.intents[rid] if i.stamp_ns < stamp_ns]
            if earlier and earlier[-1].target is not None and not earlier[-1].done:
                targets.append(from_team(origin, earlier[-1].target.x_m, earlier[-1].target.y_m))
            trail.extend(from_team(origin, x, y) for t, x, y in self.trails.get(rid, []) if t < stamp_ns)
        return TeamView(np.asarray(targets, dtype=np.float64).reshape(-1, 2),
                        np.asarray(trail, dtype=np.float64).reshape(-1, 2))


@dataclass(frozen=True)
class TeamView:
    """The other robots' current targets and where they have been, in this robot's believed frame, m."""

    targets: FloatArray
    trail: FloatArray

    @property
    def empty(self) -> bool:
        """Whether no other robot has said anything usable yet."""
        return not len(self.targets) and not len(self.trail)


def claimed(graph: PlaceGraph, team: TeamView, *, target_radius_m: float, trail_radius_m: float
            ) -> tuple[np.ndarray, np.ndarray]:
    """Which places another robot is about to see (near its target) and has seen (near its trail).

    Returns:
        ``(about_to_see, seen)``: bool, one per place of ``graph`` each.
    """
    return (near(graph, team.targets, target_radius_m), near(graph, team.trail, trail_radius_m))


def near(graph: PlaceGraph, points: FloatArray, radius_m: float) -> np.ndarray:
    """Which places of ``graph`` lie within ``radius_m`` of one of ``points`` (shape (n, 2))."""
    out = np.zeros(graph.size, dtype=bool)
    if not graph.size or not len(points) or radius_m <= 0:
        return out
    xy = np.stack([np.asarray(graph.x_m[:graph.size]), np.asarray(graph.y_m[:graph.size])], axis=1)
    for start in range(0, len(points), 512):  # bounded memory: places x 512 distances at a time
        chunk = points[start:start + 512]
        d2 = ((xy[:, None, :] - chunk[None, :, :]) ** 2).sum(axis=2)
        out |= (d2 <= radius_m * radius_m).any(axis=1)
    return out


def discounted(gain: FloatArray, mask: np.ndarray, discount: float) -> FloatArray:
    """``gain`` with the claimed places' (finite, positive) gains multiplied by ``1 - discount``."""
    keep = mask & np.isfinite(gain) & (gain > 0)
    out = np.array(gain, dtype=np.float64, copy=True)
    out[keep] *= 1.0 - discount
    return out
