"""The potential field and the free travel of headings: where the motion controller may steer (robot frame).

Pure: numpy only. Steps 2-4 of ``controller``: a unit pull towards the waypoint plus repulsion from
nearby lidar points (``field_direction``); how far the robot's safety disc can move along a heading
(``free_travel``); and the heading to follow, by the field or by the escape along open headings
(``choose_heading``).

``free_travel`` runs at every control tick, over every lidar point and the 74 headings the escape
weighs, on the lockstep loop's critical path. As (points, headings) arrays with a dozen temporaries
it took 1.3 ms, most of motion's tick. A point at least the safety distance away can only limit
headings within ``asin(safety / distance)`` of its own direction, so only those pairs are computed
now (a few per cent of them), with the same float operations: the same answers in 0.1 ms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from schemas.geometry import wrap_angle
from schemas.simulator import LaserScan
from services.motion.config import ControllerConfig

FloatArray = npt.NDArray[np.float64]

MODE_FIELD = "field"
MODE_ESCAPE = "escape"
MODE_BLOCKED = "blocked"
MAX_ESCAPE_FLIPS = 1
_TWO_PI = 2.0 * math.pi
_CONE_MARGIN_RAD = 1e-6
"""Added to a point's cone of headings before the exact test: rounding never leaves a pair out."""


@dataclass(frozen=True, slots=True)
class HeadingChoice:
    """The outcome of ``choose_heading``.

    Attributes:
        heading_rad: Heading to drive in (robot frame), None when nothing is open.
        mode: ``field``, ``escape`` or ``blocked``.
        escape_side: The side to keep to next tick (0 outside the escape).
        goal_open: Whether the goal bearing itself has the lookahead's free travel.
        flipped: Whether the escape changed sides this tick.
    """

    heading_rad: float | None
    mode: str
    escape_side: int
    goal_open: bool
    flipped: bool = False


def scan_points(scan: LaserScan) -> FloatArray:
    """Valid lidar returns as points in the robot frame.

    Dropped beams (below ``range_min_m``, e.g. 0.0), non-finite values and beams without a return
    (at ``range_max_m``) are left out.

    Args:
        scan: One sweep.

    Returns:
        Points, shape ``(n, 2)``, metres, x forward and y left.
    """
    ranges = np.frombuffer(scan.ranges_m, dtype="<f4").astype(np.float64)
    angles = scan.angle_min_rad + scan.angle_increment_rad * np.arange(scan.beam_count, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(ranges) & (ranges >= scan.range_min_m) & (ranges < scan.range_max_m * (1 - 1e-6))
    r = ranges[valid]
    a = angles[valid]
    return np.column_stack((r * np.cos(a), r * np.sin(a)))


def free_travel(points: FloatArray, headings_rad: FloatArray, *, config: ControllerConfig) -> FloatArray:
    """How far the robot centre can move along each heading before it comes too close to a point.

    A point at least the safety distance away limits the travel to where the safety disc (radius
    ``safety_distance_m``) touches it. A point already inside the safety distance blocks every heading
    within ``approach_veto_rad`` of its direction (travel 0) and otherwise limits the travel to where
    a disc of ``body.radius_m + contact_margin_m`` touches it, so the robot can slide away but never in.

    Args:
        points: Lidar points in the robot frame, shape ``(n, 2)``, m.
        headings_rad: Headings in the robot frame, shape ``(m,)``, rad.
        config: Radii and veto angle.

    Returns:
        Free travel per heading, shape ``(m,)``, m (inf when nothing is in the way).

    Examples:
        >>> cfg = ControllerConfig()
        >>> wall = np.array([[1.0, y] for y in np.linspace(-1, 1, 41)])
        >>> [round(float(t), 2) for t in free_travel(wall, np.array([0.0, math.pi]), config=cfg)]
        [0.73, inf]
    """
    headings = np.asarray(headings_rad, dtype=np.float64)
    out = np.full(headings.shape, math.inf)
    if points.size == 0 or headings.size == 0:
        return out
    travel = out.reshape(-1)
    flat = headings.reshape(-1)
    ux, uy = np.cos(flat), np.sin(flat)
    px, py = points[:, 0], points[:, 1]
    dist = np.hypot(px, py)
    outer = dist >= config.safety_distance_m
    if not outer.all():
        _inner_travel(px[~outer], py[~outer], dist[~outer], ux, uy, travel, config=config)
    if outer.any():
        _outer_travel(px[outer], py[outer], dist[outer], flat, ux, uy, travel, outer_r=config.safety_distance_m)
    np.maximum(travel, 0.0, out=travel)
    return out


def _inner_travel(px: FloatArray, py: FloatArray, dist: FloatArray, ux: FloatArray, uy: FloatArray,
                  travel: FloatArray, *, config: ControllerConfig) -> None:
    """Lower ``travel`` for points inside the safety distance: a veto near their direction, else the body's disc."""
    inner_r = config.body.radius_m + config.contact_margin_m
    qx, qy = px[:, None], py[:, None]
    proj = qx * ux + qy * uy
    perp = np.abs(qx * uy - qy * ux)
    with np.errstate(invalid="ignore"):
        t_inner = np.where((proj > 0.0) & (perp < inner_r),
                           np.maximum(proj - np.sqrt(np.maximum(inner_r * inner_r - perp * perp, 0.0)), 0.0),
                           math.inf)
    veto = proj > math.cos(config.approach_veto_rad) * dist[:, None]
    np.minimum(travel, np.where(veto, 0.0, t_inner).min(axis=0), out=travel)


def _outer_travel(px: FloatArray, py: FloatArray, dist: FloatArray, headings: FloatArray, ux: FloatArray,
                  uy: FloatArray, travel: FloatArray, *, outer_r: float) -> None:
    """Lower ``travel`` where the safety disc meets a point beyond the safety distance.

    Only the headings within the point's cone (``asin(outer_r / dist)`` of its direction, plus a
    margin) are tested: every other pair has no hit ahead. The sorted headings are laid out three
    times over (-2 pi to 4 pi) so that a cone across the branch cut is one slice.
    """
    theta = np.arctan2(py, px)
    half = np.arcsin(np.minimum(outer_r / dist, 1.0)) + _CONE_MARGIN_RAD
    wrapped = np.mod(headings, _TWO_PI)
    order = np.argsort(wrapped, kind="stable")
    ring = np.concatenate((wrapped[order] - _TWO_PI, wrapped[order], wrapped[order] + _TWO_PI))
    ring_index = np.concatenate((order, order, order))
    first = np.searchsorted(ring, theta - half, side="left")
    counts = np.searchsorted(ring, theta + half, side="right") - first
    total = int(counts.sum())
    if not total:
        return
    point = np.repeat(np.arange(px.shape[0]), counts)
    heading = ring_index[np.repeat(first - (np.cumsum(counts) - counts), counts) + np.arange(total)]
    qx, qy, vx, vy = px[point], py[point], ux[heading], uy[heading]
    proj = qx * vx + qy * vy
    perp = np.abs(qx * vy - qy * vx)
    hit = (proj > 0.0) & (perp < outer_r)
    np.minimum.at(travel, heading[hit],
                  proj[hit] - np.sqrt(np.maximum(outer_r * outer_r - perp[hit] * perp[hit], 0.0)))


def field_direction(points: FloatArray, goal_xy: tuple[float, float], *, beam_spacing_rad: float,
                    config: ControllerConfig) -> float:
    """Heading of the potential field (attraction plus repulsion) in the robot frame.

    Args:
        points: Lidar points in the robot frame, shape ``(n, 2)``, m.
        goal_xy: The waypoint in the robot frame, m.
        beam_spacing_rad: Angle between beams, the weight of one point, rad.
        config: Gains, influence radius and field of view.

    Returns:
        The heading of the total force, rad; the goal bearing when the force vanishes.
    """
    gx, gy = goal_xy
    dist_goal = math.hypot(gx, gy)
    bearing = math.atan2(gy, gx)
    if dist_goal < 1e-9:
        return 0.0
    fx = config.attraction_gain * gx / dist_goal
    fy = config.attraction_gain * gy / dist_goal
    if points.size and config.repulsion_gain > 0:
        dist = np.hypot(points[:, 0], points[:, 1])
        clearance = np.maximum(dist - config.body.radius_m, 0.02)
        angle = np.arctan2(points[:, 1], points[:, 0])
        near = (clearance < config.influence_m) & (np.abs(angle) <= config.repulsion_half_fov_rad) & (dist > 0)
        if np.any(near):
            c = clearance[near]
            mag = config.repulsion_gain * beam_spacing_rad * (1.0 / c - 1.0 / config.influence_m) / (c * c)
            fx -= float(np.sum(mag * points[near, 0] / dist[near]))
            fy -= float(np.sum(mag * points[near, 1] / dist[near]))
    if math.hypot(fx, fy) < 1e-9:
        return bearing
    return math.atan2(fy, fx)


def choose_heading(points: FloatArray, goal_xy: tuple[float, float], *, beam_spacing_rad: float,
                   escape_side: int, escape_heading_rad: float | None, may_flip: bool = True,
                   force_escape: bool, open_travel_m: float, config: ControllerConfig) -> HeadingChoice:
    """Pick the heading for this tick: the potential field's, else the escape's, else none.

    Args:
        points: Lidar points in the robot frame, shape ``(n, 2)``, m.
        goal_xy: The waypoint in the robot frame, m.
        beam_spacing_rad: Angle between beams, rad.
        escape_side: 0 outside the escape, else the side (+1 left, -1 right) being kept to.
        escape_heading_rad: The escape's first heading (on its current side), in today's robot
            frame, rad; headings within ``escape_cone_rad`` of it stay allowed, so the robot keeps
            sliding along a wall when the goal falls behind it, but never turns back.
        may_flip: Whether the escape may change sides when its side has no open heading.
        force_escape: Escape even if the field's heading is open (no progress for a while).
        open_travel_m: Free travel a heading needs to count as open at all, m.
        config: Controller configuration.

    Returns:
        The choice, with the side to keep to next tick.
    """
    gx, gy = goal_xy
    dist_goal = math.hypot(gx, gy)
    bearing = math.atan2(gy, gx)
    need = min(config.lookahead_m, dist_goal)
    field = field_direction(points, goal_xy, beam_spacing_rad=beam_spacing_rad, config=config)
    n_half = int(round(math.pi / config.heading_step_rad))
    offsets = (math.pi / n_half) * np.arange(-n_half, n_half + 1, dtype=np.float64)
    in_cone = np.abs(offsets) <= config.escape_cone_rad + 1e-9
    if escape_side != 0 and escape_heading_rad is not None:
        from_last = np.abs(np.arctan2(np.sin(bearing + offsets - escape_heading_rad),
                                      np.cos(bearing + offsets - escape_heading_rad)))
        in_cone |= from_last <= config.escape_cone_rad + 1e-9
    travel = free_travel(points, np.concatenate(([field], bearing + offsets)), config=config)
    field_travel, cand_travel = travel[0], travel[1:]
    goal_open = bool(cand_travel[n_half] >= need)
    if not np.any(in_cone & (cand_travel >= open_travel_m)):
        return HeadingChoice(None, MODE_BLOCKED, escape_side, goal_open)
    if escape_side == 0 and not force_escape and field_travel >= need:
        return HeadingChoice(field, MODE_FIELD, 0, goal_open)
    thresholds = (need, min(need, open_travel_m))
    if escape_side == 0:
        for threshold in thresholds:
            is_open = (cand_travel >= threshold) & in_cone
            if np.any(is_open):
                idx = nearest_open(offsets, is_open, side=0, bearing_rad=bearing)
                side = 1 if offsets[idx] >= 0 else -1
                return HeadingChoice(wrap_angle(bearing + float(offsets[idx])), MODE_ESCAPE, side, goal_open,
                                     flipped=False)
        return HeadingChoice(None, MODE_BLOCKED, 0, goal_open)
    for side in (escape_side, -escape_side) if may_flip else (escape_side,):
        for threshold in thresholds:
            is_open = (cand_travel >= threshold) & in_cone
            idx = nearest_open(offsets, is_open, side=side, bearing_rad=bearing)
            if idx >= 0:
                return HeadingChoice(wrap_angle(bearing + float(offsets[idx])), MODE_ESCAPE, side, goal_open,
                                     flipped=side != escape_side)
    return HeadingChoice(None, MODE_BLOCKED, escape_side, goal_open)


def nearest_open(offsets: FloatArray, is_open: npt.NDArray[np.bool_], *, side: int, bearing_rad: float) -> int:
    """Index of the open heading offset nearest the bearing on ``side`` (+1 left, -1 right, 0 either), or -1."""
    """Index of the open offset nearest to 0 on ``side`` (0: either; ties go to the smaller turn)."""
    allowed = is_open if side == 0 else is_open & (side * offsets >= -1e-9)
    if not np.any(allowed):
        return -1
    turn = np.abs(np.arctan2(np.sin(bearing_rad + offsets), np.cos(bearing_rad + offsets)))
    score = np.where(allowed, np.abs(offsets) + 1e-3 * turn, math.inf)
    return int(np.argmin(score))
