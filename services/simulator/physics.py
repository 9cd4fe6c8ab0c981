"""Rigid-body physics of the robot in a pymunk space: static walls, scenario obstacles, a driven disc.

The robot is a kinematic disc moved like a game character controller: every substep it moves by
the (acceleration-limited) differential-drive command, then every overlap pymunk's shape query
reports is pushed out along its contact normal (a few passes). A substep moves at most a few
millimetres, far below the wall thickness (one map cell) and the radius, so the robot can never
pass through geometry. A wall therefore stops the body while the wheels keep turning (wheel slip),
and the body slides along walls it meets at an angle.

Shape categories: ``CAT_LIDAR`` (walls, visible obstacles: lidar and robot meet them),
``CAT_INVISIBLE`` (lidar-invisible obstacles: only the robot meets them), ``CAT_ROBOT``.

Several robots share one space (``Physics(..., shared=first, group=k)``, ``services.simulator.fleet``):
each robot of a fleet is in its own shape group ``k >= 1`` (pymunk never matches a shape against a
query of its own group, so a robot's lidar and push-out skip its own disc) and in ``CAT_LIDAR`` too,
so the other robots' lidars and bodies meet it as a disc of its radius. A robot pushed out of
another robot's disc has touched it (``StepResult.robot_contact``). One robot alone keeps group 0
and the categories above, exactly as before.
Pure: no files, no clock, no bus.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import pymunk

from schemas.geometry import wrap_angle
from schemas.robot import RobotBody
from services.simulator.config import RobotConfig
from worlds.maps import FloatArray, World, boundary_segments

CAT_LIDAR = 0b001
CAT_INVISIBLE = 0b010
CAT_ROBOT = 0b100
LIDAR_FILTER = pymunk.ShapeFilter(categories=CAT_ROBOT, mask=CAT_LIDAR)
_ROBOT_FILTER = pymunk.ShapeFilter(categories=CAT_ROBOT, mask=CAT_LIDAR | CAT_INVISIBLE)
_PUSH_PASSES = 4
_PUSH_MARGIN_M = 1e-7


@dataclass(frozen=True, slots=True)
class StepResult:
    """What one control tick did.

    Attributes:
        v_mps: Linear wheel speed at the end of the tick (after acceleration limits), m/s.
        w_radps: Turn rate at the end of the tick, rad/s.
        wheel_distance_m: Signed distance the wheels rolled during the tick, m.
        wheel_turn_rad: Heading change the wheels commanded during the tick, rad.
        contact: Whether the robot touched geometry during the tick.
        robot_contact: Whether it touched another robot's disc (a fleet in one space).
    """

    v_mps: float
    w_radps: float
    wheel_distance_m: float
    wheel_turn_rad: float
    contact: bool
    robot_contact: bool = False


def _approach(current: float, target: float, max_delta: float) -> float:
    return current + max(-max_delta, min(max_delta, target - current))


class Physics:
    """The pymunk space of the low band with the robot disc and the scenario obstacles.

    Args:
        world: The world whose low band becomes static segments (radius 0).
        robot: Velocity and acceleration limits.
        start: Initial true pose ``(x_m, y_m, yaw_rad)``.
        radius_m: Radius of the robot disc, metres.
        shared: Another robot's physics whose space (walls, obstacles) this robot joins; None: a new space.
        group: The robot's shape group in a shared space (>= 1 for every robot of a fleet; 0: alone).
    """

    def __init__(self, world: World, robot: RobotConfig, start: tuple[float, float, float], *,
                 radius_m: float = RobotBody().radius_m, shared: Physics | None = None, group: int = 0):
        self.robot_config = robot
        self.group = group
        if shared is not None:
            self.space = shared.space
            self.static_shape_count = shared.static_shape_count
        else:
            self.space = pymunk.Space()
            segments, _ = boundary_segments(world.solid, res=world.resolution_m,
                                            origin=(world.origin_x_m, world.origin_y_m))
            self.static_shape_count = len(segments)
            lidar_filter = pymunk.ShapeFilter(categories=CAT_LIDAR)
            statics = []
            for x0, y0, x1, y1 in segments.tolist():
                seg = pymunk.Segment(self.space.static_body, (x0, y0), (x1, y1), 0.0)
                seg.filter = lidar_filter
                seg.friction = 0.0
                statics.append(seg)
            self.space.add(*statics)
        self.body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        self.shape = pymunk.Circle(self.body, radius_m)
        if group:
            # pymunk's filter test is symmetric: the mask has CAT_ROBOT so that other robots' lidars meet it
            self.shape.filter = pymunk.ShapeFilter(group=group, categories=CAT_ROBOT | CAT_LIDAR,
                                                   mask=CAT_LIDAR | CAT_INVISIBLE | CAT_ROBOT)
            self.lidar_filter = pymunk.ShapeFilter(group=group, categories=CAT_ROBOT, mask=CAT_LIDAR)
        else:
            self.shape.filter = _ROBOT_FILTER
            self.lidar_filter = LIDAR_FILTER
        self.shape.friction = 0.0
        self.space.add(self.body, self.shape)
        self._obstacles: dict[str, list[pymunk.Shape]] = {}
        self.yaw_rad = 0.0
        self.v_mps = 0.0
        self.w_radps = 0.0
        self.set_pose(*start)

    @property
    def pose(self) -> tuple[float, float, float]:
        """True pose ``(x_m, y_m, yaw_rad)``, yaw wrapped to (-pi, pi]."""
        x, y = self.body.position
        return (float(x), float(y), wrap_angle(self.yaw_rad))

    def set_pose(self, x_m: float, y_m: float, yaw_rad: float) -> None:
        """Put the robot at a pose, at rest."""
        self.body.position = (x_m, y_m)
        self.yaw_rad = yaw_rad
        self.v_mps = 0.0
        self.w_radps = 0.0
        self.space.reindex_shapes_for_body(self.body)

    def set_obstacle(self, obstacle_id: str, polygon: Sequence[tuple[float, float]] | FloatArray, *,
                     lidar_visible: bool) -> None:
        """Add or replace a convex static obstacle (world-frame vertices, m; the convex hull is used)."""
        self.remove_obstacle(obstacle_id)
        poly = pymunk.Poly(self.space.static_body, [(float(p[0]), float(p[1])) for p in polygon], radius=0.0)
        poly.filter = pymunk.ShapeFilter(categories=CAT_LIDAR if lidar_visible else CAT_INVISIBLE)
        poly.friction = 0.0
        self.space.add(poly)
        self._obstacles[obstacle_id] = [poly]

    def remove_obstacle(self, obstacle_id: str) -> None:
        """Remove an obstacle if present."""
        for shape in self._obstacles.pop(obstacle_id, []):
            self.space.remove(shape)

    def step(self, v_mps: float, w_radps: float, *, dt_s: float, substeps: int) -> StepResult:
        """Drive for ``dt_s`` seconds toward the command, in ``substeps`` equal physics steps.

        Args:
            v_mps: Commanded linear speed, clamped to the robot's limit, m/s.
            w_radps: Commanded turn rate, clamped, rad/s.
            dt_s: Duration of the control tick, s.
            substeps: Physics steps inside the tick (keeps every step far below the robot radius).
        """
        cfg = self.robot_config
        v_target = max(-cfg.max_v_mps, min(cfg.max_v_mps, v_mps))
        w_target = max(-cfg.max_w_radps, min(cfg.max_w_radps, w_radps))
        h = dt_s / substeps
        contact = robot_contact = False
        distance = 0.0
        turn = 0.0
        body = self.body
        for _ in range(substeps):
            self.v_mps = _approach(self.v_mps, v_target, cfg.max_accel_mps2 * h)
            self.w_radps = _approach(self.w_radps, w_target, cfg.max_alpha_radps2 * h)
            mid_yaw = self.yaw_rad + 0.5 * self.w_radps * h
            x, y = body.position
            step = self.v_mps * h
            body.position = (x + step * math.cos(mid_yaw), y + step * math.sin(mid_yaw))
            self.space.reindex_shapes_for_body(body)
            touched = self._push_out()
            if touched:
                contact = True
                robot_contact = robot_contact or touched == 2
            self.yaw_rad += self.w_radps * h
            distance += step
            turn += self.w_radps * h
        return StepResult(v_mps=self.v_mps, w_radps=self.w_radps, wheel_distance_m=distance,
                          wheel_turn_rad=turn, contact=contact, robot_contact=robot_contact)

    def _push_out(self) -> int:
        """Move the robot out of every overlap along the contact normals.

        Returns:
            0 without an overlap, 2 if one was another robot's disc, else 1.
        """
        touched = 0
        body = self.body
        for _ in range(_PUSH_PASSES):
            hits = self.space.shape_query(self.shape)
            if not hits:
                break
            touched = max(touched, 1)
            dx = dy = 0.0
            for info in hits:
                if self.group and info.shape is not None and info.shape.filter.categories & CAT_ROBOT:
                    touched = 2
                points = info.contact_point_set.points
                if not points:
                    continue
                depth = -min(p.distance for p in points)
                if depth <= 0:
                    continue
                normal = info.contact_point_set.normal
                dx -= normal.x * (depth + _PUSH_MARGIN_M)
                dy -= normal.y * (depth + _PUSH_MARGIN_M)
            if dx == 0.0 and dy == 0.0:
                break
            x, y = body.position
            body.position = (x + dx, y + dy)
            self.space.reindex_shapes_for_body(body)
        return touched
