"""The motion core: a potential-field controller with a lidar-gap escape, one step per control tick.

Pure: no bus, no clock, no files, no logging. Time is counted in control ticks of simulated time
(``ControllerConfig.control_period_s``, 0.1 s), never read from a clock, so a run is reproducible.

One tick (``step``) takes the state, the ``LaserScan`` and the ``Odometry`` of tick ``k`` and returns
the ``Twist`` for tick ``k``, the new state and, when the goal ended, its ``MoveResult``:

1. **Frames.** A ``MoveTo`` is given in the believed frame. ``start_goal`` turns each waypoint into an
   odometry target: the displacement from ``believed_start`` rotated by
   ``odom_yaw_start - believed_start.yaw_rad`` and added to the odometry pose at the start. The robot
   then drives by odometry alone and reports the displacement it measured, rotated back into the
   believed frame. It neither corrects nor hides drift.
Steps 2-4 live in ``field`` (robot-frame geometry of the lidar points); this module is the state
machine around them.

2. **Potential field** (robot frame). A unit pull towards the current waypoint plus, for every lidar
   point within ``repulsion_half_fov_rad`` of the heading and closer than ``influence_m`` of
   clearance ``c``, a push ``gain * (1/c - 1/influence) / c**2`` away from it, weighted by the beam
   spacing so the field does not depend on the beam count.
3. **Free travel.** For a heading, how far the robot centre can move before its safety disc (robot
   radius + safety margin) touches a lidar point; a point already inside the safety distance vetoes
   every heading within ``approach_veto_rad`` of it and otherwise must keep ``contact_margin_m``.
4. **Escape.** If the field's heading has less free travel than the lookahead, or no progress was
   made for ``escape_after_s``, the robot follows the open heading nearest to the goal bearing,
   keeping to one side (it may change sides once), until it is closer to the goal than where the
   escape began and the goal bearing is open again (a bug-like boundary follower). Allowed headings
   are within ``escape_cone_rad`` of the goal bearing or of the escape's first heading on its side:
   the robot slides along a wall even when the goal falls behind it, but does not turn back, so a
   dead end is reported as ``blocked`` instead of being explored.
5. **Command.** Turn in place when the heading error is large, otherwise drive with the forward speed
   capped by the free travel ahead (braking distance and a linear slow-down) and near the final
   goal, then apply acceleration limits. Safety caps override the acceleration limits.
6. **Outcome.** ``reached`` within tolerance of the last waypoint (intermediate ones are passed within
   a larger tolerance), ``timeout`` after ``MoveTo.timeout_s``, ``blocked`` when no allowed heading
   has been open for ``blocked_time_s``, ``stalled`` when the remaining path has not shrunk
   for ``stall_time_s``, ``cancelled`` from ``cancel_goal`` (a newer goal, the planner gone).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from schemas.base import Pose2D
from schemas.geometry import wrap_angle
from schemas.motion import MoveResult, MoveStatus, Twist
from schemas.planner import MoveTo
from schemas.simulator import LaserScan, Odometry
from services.motion.config import ControllerConfig
from services.motion.field import (
    MAX_ESCAPE_FLIPS,
    MODE_BLOCKED,
    MODE_ESCAPE,
    choose_heading,
    free_travel,
    scan_points,
)

FloatArray = npt.NDArray[np.float64]

MODE_IDLE = "idle"
MODE_TURN = "turn"
MODE_DONE = "done"


@dataclass(frozen=True, slots=True)
class Goal:
    """An accepted ``MoveTo``, converted to the odometry frame.

    Attributes:
        goal_id: The ``MoveTo.goal_id``.
        action: Echoed from the ``MoveTo``.
        target_place_id: Echoed from the ``MoveTo``.
        waypoints: Targets in the odom frame, ``(x_m, y_m)`` each.
        tail_m: Path length from waypoint ``i`` to the last one along the list, m.
        tolerance_m: Tolerance of the last waypoint, m.
        intermediate_tolerance_m: Tolerance of the others, m.
        timeout_ticks: Ticks after which the goal times out.
        start: Odometry pose when the goal began.
        start_tick: Tick of ``start``.
        rotation_rad: ``odom_yaw_start - believed_start.yaw_rad``: believed to odom rotation.
    """

    goal_id: int
    action: int
    target_place_id: int
    waypoints: tuple[tuple[float, float], ...]
    tail_m: tuple[float, ...]
    tolerance_m: float
    intermediate_tolerance_m: float
    timeout_ticks: int
    start: Pose2D
    start_tick: int
    rotation_rad: float


@dataclass(frozen=True, slots=True)
class MotionState:
    """Everything the controller remembers between two ticks.

    Attributes:
        goal: The active goal, None when idle.
        waypoint_index: Index of the waypoint being driven to.
        last_pose: Odometry pose at the last tick handled for the goal.
        distance_m: Distance driven for the goal so far (odometry), m.
        best_remaining_m: Shortest remaining path seen so far, m.
        progress_tick: Last tick the remaining path shrank by ``progress_epsilon_m``.
        blocked_ticks: Consecutive ticks without an open heading.
        escape_side: 0 outside the escape, +1 turning left of the goal bearing, -1 right.
        escape_entry_m: Remaining path when the escape began, m.
        escape_heading_rad: The escape's first heading on its current side, odom frame, rad.
        escape_flips: Times the escape changed sides since it began.
        v_mps: Last commanded forward speed, m/s.
        w_radps: Last commanded turn rate, rad/s.
    """

    goal: Goal | None = None
    waypoint_index: int = 0
    last_pose: Pose2D | None = None
    distance_m: float = 0.0
    best_remaining_m: float = math.inf
    progress_tick: int = 0
    blocked_ticks: int = 0
    escape_side: int = 0
    escape_entry_m: float = math.inf
    escape_heading_rad: float = 0.0
    escape_flips: int = 0
    v_mps: float = 0.0
    w_radps: float = 0.0


@dataclass(frozen=True, slots=True)
class StepInfo:
    """Diagnostics of one tick, returned as data.

    Attributes:
        mode: ``idle``, ``field``, ``escape``, ``turn`` (in place), ``blocked`` or ``done``.
        heading_rad: Chosen heading in the robot frame (0 when none), rad.
        goal_bearing_rad: Bearing of the current waypoint in the robot frame, rad.
        goal_distance_m: Distance to the current waypoint, m.
        free_ahead_m: Free travel straight ahead, m.
        nearest_m: Nearest valid lidar range, m (inf when none).
    """

    mode: str
    heading_rad: float = 0.0
    goal_bearing_rad: float = 0.0
    goal_distance_m: float = 0.0
    free_ahead_m: float = math.inf
    nearest_m: float = math.inf


@dataclass(frozen=True, slots=True)
class StepOutput:
    """What one tick produced: the command, the new state and the result if the goal ended."""

    twist: Twist
    state: MotionState
    result: MoveResult | None
    info: StepInfo


def initial_state() -> MotionState:
    """The idle state: no goal, at rest."""
    return MotionState()


def odom_pose(odom: Odometry) -> Pose2D:
    """The odometry pose of an ``Odometry`` message."""
    return Pose2D(x_m=odom.odom_x_m, y_m=odom.odom_y_m, yaw_rad=odom.odom_yaw_rad)


def start_goal(state: MotionState, move: MoveTo, odom: Odometry, *,
               config: ControllerConfig) -> tuple[MotionState, MoveResult | None]:
    """Accept a ``MoveTo`` at the odometry pose ``odom``; a different active goal is cancelled.

    Args:
        state: Current state.
        move: The goal, waypoints in the believed frame.
        odom: Odometry of the tick the goal starts at.
        config: Controller configuration.

    Returns:
        The new state and the ``cancelled`` result of the superseded goal, if there was one. A
        ``MoveTo`` with the active goal's id is a duplicate and changes nothing.
    """
    if state.goal is not None and state.goal.goal_id == move.goal_id:
        return state, None
    cancelled: MoveResult | None = None
    if state.goal is not None:
        state, cancelled = cancel_goal(state, odom, reason=f"superseded by goal {move.goal_id}", config=config)
    start = odom_pose(odom)
    rotation = wrap_angle(start.yaw_rad - move.believed_start.yaw_rad)
    c, s = math.cos(rotation), math.sin(rotation)
    waypoints: list[tuple[float, float]] = []
    for wp in move.waypoints:
        dx = wp.x_m - move.believed_start.x_m
        dy = wp.y_m - move.believed_start.y_m
        waypoints.append((start.x_m + c * dx - s * dy, start.y_m + s * dx + c * dy))
    tail = [0.0] * len(waypoints)
    for i in range(len(waypoints) - 2, -1, -1):
        (x0, y0), (x1, y1) = waypoints[i], waypoints[i + 1]
        tail[i] = tail[i + 1] + math.hypot(x1 - x0, y1 - y0)
    goal = Goal(
        goal_id=move.goal_id, action=move.action, target_place_id=move.target_place_id,
        waypoints=tuple(waypoints), tail_m=tuple(tail), tolerance_m=move.tolerance_m,
        intermediate_tolerance_m=max(move.tolerance_m, config.intermediate_tolerance_m),
        timeout_ticks=max(1, math.ceil(move.timeout_s / config.control_period_s - 1e-9)),
        start=start, start_tick=odom.tick, rotation_rad=rotation,
    )
    return MotionState(goal=goal, last_pose=start, progress_tick=odom.tick), cancelled


def cancel_goal(state: MotionState, odom: Odometry, *, reason: str,
                config: ControllerConfig) -> tuple[MotionState, MoveResult | None]:
    """End the active goal as ``cancelled`` at the odometry pose ``odom``.

    Args:
        state: Current state.
        odom: Latest odometry.
        reason: Why (goes to ``failure_reason``).
        config: Controller configuration.

    Returns:
        The idle state (at rest) and the result, or ``(state, None)`` when no goal is active.
    """
    if state.goal is None:
        return state, None
    state = _account_motion(state, odom_pose(odom))
    result = _result(state, odom, MoveStatus.CANCELLED, reason, config=config)
    return initial_state(), result


def step(state: MotionState, scan: LaserScan, odom: Odometry, *, config: ControllerConfig) -> StepOutput:
    """One control tick: the command for ``odom.tick`` and, if the goal ended, its result.

    Args:
        state: Current state.
        scan: Lidar sweep of this tick (robot frame).
        odom: Odometry of this tick.
        config: Controller configuration.

    Returns:
        The twist (zero when idle or when the goal ended), the new state, the result or None, and
        diagnostics.

    Examples:
        >>> import struct
        >>> scan = LaserScan(tick=0, angle_min_rad=0.0, angle_increment_rad=math.pi / 2, range_min_m=0.1,
        ...                  range_max_m=10.0, beam_count=4, ranges_m=struct.pack("<4f", *[10.0] * 4))
        >>> odom = Odometry(tick=0, odom_x_m=0.0, odom_y_m=0.0, odom_yaw_rad=0.0, v_mps=0.0, w_radps=0.0)
        >>> out = step(initial_state(), scan, odom, config=ControllerConfig())
        >>> (out.twist.v_mps, out.twist.w_radps, out.result)
        (0.0, 0.0, None)
    """
    if state.goal is None:
        return StepOutput(_twist(odom, 0.0, 0.0), state, None, StepInfo(MODE_IDLE))
    goal = state.goal
    pose = odom_pose(odom)
    state = _account_motion(state, pose)

    index = state.waypoint_index
    last = len(goal.waypoints) - 1
    while index < last and _distance_to(pose, goal.waypoints[index]) <= goal.intermediate_tolerance_m:
        index += 1
    if index != state.waypoint_index:
        state = replace(state, waypoint_index=index, escape_side=0, escape_entry_m=math.inf)
    target = goal.waypoints[index]
    gx, gy = _to_robot(pose, target)
    dist_goal = math.hypot(gx, gy)
    bearing = math.atan2(gy, gx)

    if index == last and dist_goal <= goal.tolerance_m:
        return _finish(state, odom, MoveStatus.REACHED, "", config=config)
    elapsed = odom.tick - goal.start_tick
    if elapsed >= goal.timeout_ticks:
        return _finish(state, odom, MoveStatus.TIMEOUT,
                       f"not within {goal.tolerance_m:.2f} m after {elapsed * config.control_period_s:.1f} s "
                       f"({dist_goal:.2f} m to go)", config=config)

    remaining = dist_goal + goal.tail_m[index]
    if remaining < state.best_remaining_m - config.progress_epsilon_m:
        state = replace(state, best_remaining_m=remaining, progress_tick=odom.tick)
    stalled_ticks = odom.tick - state.progress_tick
    if stalled_ticks * config.control_period_s >= config.stall_time_s - 1e-9:
        return _finish(state, odom, MoveStatus.STALLED,
                       f"no progress for {stalled_ticks * config.control_period_s:.1f} s "
                       f"({remaining:.2f} m to go)", config=config)

    points = scan_points(scan)
    nearest = float(np.min(np.hypot(points[:, 0], points[:, 1]))) if points.size else math.inf
    force_escape = stalled_ticks * config.control_period_s >= config.escape_after_s - 1e-9
    open_travel = min(config.stop_distance_m, max(dist_goal - goal.tolerance_m, 0.05))
    choice = choose_heading(points, (gx, gy), beam_spacing_rad=scan.angle_increment_rad,
                            escape_side=state.escape_side,
                            escape_heading_rad=wrap_angle(state.escape_heading_rad - pose.yaw_rad),
                            may_flip=state.escape_flips < MAX_ESCAPE_FLIPS, force_escape=force_escape,
                            open_travel_m=open_travel, config=config)
    side = choice.escape_side
    entry = state.escape_entry_m
    first_heading = state.escape_heading_rad
    flips = state.escape_flips + int(choice.flipped)
    if choice.mode == MODE_ESCAPE and (state.escape_side == 0 or choice.flipped):
        assert choice.heading_rad is not None
        first_heading = wrap_angle(choice.heading_rad + pose.yaw_rad)
        if state.escape_side == 0:
            entry, flips = remaining, 0
    if side != 0 and choice.goal_open and remaining < entry - config.progress_epsilon_m:
        side, entry = 0, math.inf
    state = replace(state, escape_side=side, escape_entry_m=entry, escape_heading_rad=first_heading,
                    escape_flips=flips)

    if choice.heading_rad is None:
        blocked = state.blocked_ticks + 1
        state = replace(state, blocked_ticks=blocked)
        if blocked * config.control_period_s >= config.blocked_time_s - 1e-9:
            return _finish(state, odom, MoveStatus.BLOCKED,
                           f"no open heading within {math.degrees(config.escape_cone_rad):.0f} deg of the goal "
                           f"for {blocked * config.control_period_s:.1f} s (nearest obstacle {nearest:.2f} m)",
                           config=config)
        state = replace(state, v_mps=0.0, w_radps=0.0)
        info = StepInfo(MODE_BLOCKED, 0.0, bearing, dist_goal, 0.0, nearest)
        return StepOutput(_twist(odom, 0.0, 0.0), state, None, info)
    state = replace(state, blocked_ticks=0)

    heading = choice.heading_rad
    v, w, free_ahead, turning = _command(points, heading, dist_goal=dist_goal, final=index == last,
                                         state=state, config=config)
    state = replace(state, v_mps=v, w_radps=w)
    info = StepInfo(MODE_TURN if turning else choice.mode, heading, bearing, dist_goal, free_ahead, nearest)
    return StepOutput(_twist(odom, v, w), state, None, info)


def _command(points: FloatArray, heading: float, *, dist_goal: float, final: bool, state: MotionState,
             config: ControllerConfig) -> tuple[float, float, float, bool]:
    """Velocity for a heading: turn in place or drive, speed capped by free travel, accel limited."""
    dt = config.control_period_s
    err = wrap_angle(heading)
    w_des = max(-config.max_w_radps, min(config.max_w_radps, config.heading_gain * err))
    turning = abs(err) > config.turn_in_place_rad
    if turning:
        v_des = 0.0
    else:
        v_des = config.max_v_mps * (1.0 - abs(err) / config.turn_in_place_rad)
        if final:
            v_des = min(v_des, max(config.min_v_mps, config.max_v_mps * dist_goal / config.goal_slowdown_m))
    w = _clamp_step(w_des, state.w_radps, config.max_alpha_radps2 * dt)
    arc = max(-abs(err), min(abs(err), w * dt))
    ahead = free_travel(points, np.array([0.0, arc]), config=config)
    free_ahead = float(np.min(ahead))
    v_cap = min(config.max_v_mps * free_ahead / config.slowdown_travel_m,
                math.sqrt(2.0 * config.max_accel_mps2 * free_ahead), free_ahead / dt)
    v = _clamp_step(min(v_des, v_cap), state.v_mps, config.max_accel_mps2 * dt)
    v = max(0.0, min(v, v_cap))
    return v, w, free_ahead, turning


def _clamp_step(target: float, current: float, max_delta: float) -> float:
    return current + max(-max_delta, min(max_delta, target - current))


def _account_motion(state: MotionState, pose: Pose2D) -> MotionState:
    """Add the odometry distance since the last tick."""
    if state.last_pose is None:
        return replace(state, last_pose=pose)
    step_m = math.hypot(pose.x_m - state.last_pose.x_m, pose.y_m - state.last_pose.y_m)
    return replace(state, last_pose=pose, distance_m=state.distance_m + step_m)


def _finish(state: MotionState, odom: Odometry, status: MoveStatus, reason: str, *,
            config: ControllerConfig) -> StepOutput:
    result = _result(state, odom, status, reason, config=config)
    return StepOutput(_twist(odom, 0.0, 0.0), initial_state(), result, StepInfo(MODE_DONE))


def _result(state: MotionState, odom: Odometry, status: MoveStatus, reason: str, *,
            config: ControllerConfig) -> MoveResult:
    goal = state.goal
    assert goal is not None
    final = odom_pose(odom)
    dx_b, dy_b = believed_displacement(goal, final)
    return MoveResult(
        stamp_ns=odom.stamp_ns, goal_id=goal.goal_id, status=status, action=goal.action,
        target_place_id=goal.target_place_id, start_odom=goal.start, final_odom=final,
        believed_dx_m=dx_b, believed_dy_m=dy_b, believed_dyaw_rad=wrap_angle(final.yaw_rad - goal.start.yaw_rad),
        distance_m=state.distance_m, duration_s=max(0, odom.tick - goal.start_tick) * config.control_period_s,
        tick=odom.tick, failure_reason=reason[:200],
    )


def believed_displacement(goal: Goal, pose: Pose2D) -> tuple[float, float]:
    """The odometry displacement since the goal began, rotated into the goal's believed frame.

    Args:
        goal: The active goal.
        pose: Current odometry pose.

    Returns:
        ``(dx_m, dy_m)`` in the believed frame.
    """
    dx = pose.x_m - goal.start.x_m
    dy = pose.y_m - goal.start.y_m
    c, s = math.cos(goal.rotation_rad), math.sin(goal.rotation_rad)
    return c * dx + s * dy, -s * dx + c * dy


def _distance_to(pose: Pose2D, xy: tuple[float, float]) -> float:
    return math.hypot(xy[0] - pose.x_m, xy[1] - pose.y_m)


def _to_robot(pose: Pose2D, xy: tuple[float, float]) -> tuple[float, float]:
    dx = xy[0] - pose.x_m
    dy = xy[1] - pose.y_m
    c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    return c * dx + s * dy, -s * dx + c * dy


def _twist(odom: Odometry, v: float, w: float) -> Twist:
    return Twist(stamp_ns=odom.stamp_ns, tick=odom.tick, v_mps=v, w_radps=w)
