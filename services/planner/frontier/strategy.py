"""The frontier baseline as a planning strategy (``strategy = "frontier"``): rank frontiers, send a path.

Pure apart from ``FrontierState`` (its grid and blacklist, owned by the adapter through the strategy
context). See the package docstring for the rules.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import cast

import numpy as np
from scipy import ndimage

from schemas.base import Point2D, Pose2D
from schemas.geometry import sector_toward, wrap_angle
from schemas.planner import CandidateTerms, DecisionDiagnostics, DecisionStage, PlannerMode
from schemas.simulator import LaserScan, Odometry
from services.planner.config import FrontierConfig, PlannerConfig
from services.planner.frontier.grid import (
    OccupancyGrid,
    _escape,
    block_clearance,
    classify,
    clearance_penalty,
    coarsen,
    extract_path,
    frontier_clusters,
    passable_mask,
    path_costs,
)
from services.planner.plan import Plan, PlanContext

ODOMETRY_KEPT = 32
"""Odometry samples kept to find the pose of a scan's tick."""

MAX_ATTEMPTS = 8
"""Consecutive decisions on one frontier without progress before it is blacklisted (a timeout)."""


PROGRESS_M = 0.1
"""A decision makes progress when the path to the target is this much shorter than ever before."""


@dataclass(frozen=True, slots=True)
class Frontier:
    """One frontier cluster.

    Attributes:
        size_m: Cells x resolution.
        distance_m: Path cost from the robot to its nearest reachable cell (m, clearance-weighted).
        target: ``(row, column)``, in the decision's planning grid (``Search``), of the reachable cell
            nearest its centroid.
        target_xy_m: That planning cell's centre, odom frame.
        cost: explore_lite cost (lower is better).
    """

    size_m: float
    distance_m: float
    target: tuple[int, int]
    target_xy_m: tuple[float, float]
    cost: float


@dataclass
class FrontierState:
    """What the frontier strategy remembers (owned by the adapter).

    Attributes:
        grid: The occupancy grid, None before the first scan.
        pose: Latest odometry pose.
        blacklist: Failed frontier targets, odom frame.
        goal_id: ``MoveTo.goal_id`` of the pending frontier move, -1 if none.
        target_xy_m: Frontier target of that move.
        attempts: Consecutive decisions on that target without progress.
        best_distance_m: Lowest path cost to that target seen so far.
        odometry: Recent odometry (to find the pose each scan was taken at).
        last_scan_tick: Tick of the last scan integrated (-1 for none).
        pending: The scans whose tick no odometry has reached yet, oldest first (each integrated, in
            tick order, once odometry has reached its tick). Scans and odometry come through two
            subscriptions, each with its own delivery thread, so the odometry of tick k may come
            after the scan of tick k + 1: keeping only the newest lost tick k's scan now and then,
            and the grid (and the frontier run) then depended on the machine's load.
        config: The configuration the last scan came with (for a pending scan).
    """

    grid: OccupancyGrid | None = None
    pose: Pose2D | None = None
    blacklist: list[tuple[float, float]] = field(default_factory=list)
    goal_id: int = -1
    target_xy_m: tuple[float, float] | None = None
    attempts: int = 0
    best_distance_m: float = math.inf
    odometry: deque[Odometry] = field(default_factory=lambda: deque(maxlen=ODOMETRY_KEPT))
    last_scan_tick: int = -1
    pending: list[LaserScan] = field(default_factory=list)
    config: FrontierConfig | None = None

    def observe_odometry(self, odom: Odometry) -> None:
        """Remember an odometry sample (the latest is the robot's pose); integrate the scans that waited for it."""
        self.odometry.append(odom)
        self.pose = Pose2D(x_m=odom.odom_x_m, y_m=odom.odom_y_m, yaw_rad=odom.odom_yaw_rad)
        if self.config is not None:
            self._integrate_pending(self.config)

    def pose_at(self, tick: int) -> Pose2D | None:
        """The odometry pose at ``tick``: its own sample, else interpolated between the samples around it.

        None while no sample at or after ``tick`` has arrived: the simulator publishes a tick's scan
        before its odometry, and a scan placed at the previous tick's pose is off by a whole tick of
        motion (0.18 rad while turning in place: 1.8 m at 10 m), which smeared free space into the
        shadows behind obstacles and hid their frontiers.
        """
        before = after = None
        for o in self.odometry:
            if o.tick == tick:
                return Pose2D(x_m=o.odom_x_m, y_m=o.odom_y_m, yaw_rad=o.odom_yaw_rad)
            if o.tick < tick and (before is None or o.tick > before.tick):
                before = o
            if o.tick > tick and (after is None or o.tick < after.tick):
                after = o
        if after is None:
            return None
        if before is None:
            return Pose2D(x_m=after.odom_x_m, y_m=after.odom_y_m, yaw_rad=after.odom_yaw_rad)
        t = (tick - before.tick) / (after.tick - before.tick)
        turn = wrap_angle(after.odom_yaw_rad - before.odom_yaw_rad)
        return Pose2D(x_m=before.odom_x_m + t * (after.odom_x_m - before.odom_x_m),
                      y_m=before.odom_y_m + t * (after.odom_y_m - before.odom_y_m),
                      yaw_rad=before.odom_yaw_rad + t * turn)

    def observe_scan(self, scan: LaserScan, config: FrontierConfig) -> bool:
        """Integrate ``scan`` at the odometry pose of its tick (``pose_at``), or keep it until that is known.

        Returns:
            Whether the scan was integrated now (not a repeat, and the pose of its tick was known).
        """
        self.config = config
        if scan.tick == self.last_scan_tick or any(p.tick == scan.tick for p in self.pending):
            return False
        self.pending.append(scan)
        del self.pending[:-ODOMETRY_KEPT]
        self._integrate_pending(config)
        return self.last_scan_tick == scan.tick

    def _integrate_pending(self, config: FrontierConfig) -> None:
        """Integrate the waiting scans, oldest first, as long as the pose of the next one's tick is known."""
        while self.pending:
            pose = self.pose_at(self.pending[0].tick)
            if pose is None:
                return
            self._integrate(self.pending.pop(0), pose, config)

    def _integrate(self, scan: LaserScan, pose: Pose2D, config: FrontierConfig) -> None:
        if self.grid is None:
            self.grid = OccupancyGrid(pose.x_m, pose.y_m, config)
        ranges = np.frombuffer(scan.ranges_m, dtype="<f4").astype(np.float64)
        angles = scan.angle_min_rad + scan.angle_increment_rad * np.arange(scan.beam_count)
        self.grid.integrate(ranges, angles, pose, range_min_m=scan.range_min_m, range_max_m=scan.range_max_m)
        self.last_scan_tick = scan.tick

    def for_new_mission(self) -> FrontierState:
        """The state a new mission starts from: the same grid, pose and waiting scans, nothing else."""
        return FrontierState(grid=self.grid, pose=self.pose, odometry=self.odometry,
                             last_scan_tick=self.last_scan_tick, pending=self.pending, config=self.config)

    def fail(self) -> None:
        """Blacklist the current target (its move failed or timed out)."""
        if self.target_xy_m is not None:
            self.blacklist.append(self.target_xy_m)
        self.target_xy_m = None
        self.attempts = 0
        self.best_distance_m = math.inf


@dataclass
class Search:
    """The planning-grid arrays of one decision.

    Attributes:
        passable: Coarse passable mask (inflated, robot escape applied).
        distance: Path cost (m, clearance-weighted) from the robot to each coarse cell.
        predecessor: Dijkstra predecessors (flat coarse indices).
        origin: Fine ``(row, column)`` of the window's corner (coarse cell ``[0, 0]`` starts there).
        factor: Fine cells per coarse cell side.
        robot: Robot's coarse cell.
    """

    passable: np.ndarray
    distance: np.ndarray
    predecessor: np.ndarray
    origin: tuple[int, int]
    factor: int
    robot: tuple[int, int]


def rank_frontiers(state: FrontierState, config: FrontierConfig) -> tuple[list[Frontier], Search]:
    """Reachable frontiers of the grid, cheapest first, blacklisted ones removed; plus the search.

    Frontiers are found on the mapping grid; reachability and distance come from one Dijkstra on the
    coarser planning grid (``planning_resolution_m``, obstacles inflated by the robot radius). A
    frontier's cells are approached from the nearest reachable planning cell within ``approach_m``
    (none: the frontier is ignored). Its distance is the path cost to its nearest cell (explore_lite's
    ``min_distance``, along the path, weighted near obstacles), its target the approach cell of the
    cell nearest its centroid.
    """
    grid, pose = state.grid, state.pose
    assert grid is not None and pose is not None
    res = config.resolution_m
    factor = max(1, int(round(config.planning_resolution_m / res)))
    pres = factor * res
    rs, cs = grid.window(margin=max(3, int(math.ceil(config.body.radius_m / res)) + 2))
    robot_f = grid.cell_of(pose.x_m, pose.y_m)
    # keep the robot inside the window (it may stand on cells no scan touched)
    rows, cols = grid.shape
    rr_, rc_ = min(max(robot_f[0], 0), rows - 1), min(max(robot_f[1], 0), cols - 1)
    r0, c0 = min(rs.start, max(0, rr_ - factor)), min(cs.start, max(0, rc_ - factor))
    r1, c1 = max(rs.stop, min(rows, rr_ + factor + 1)), max(cs.stop, min(cols, rc_ + factor + 1))
    lo = grid.log_odds[r0:r1, c0:c1]
    free, occupied = classify(lo, config)
    cfree, cocc = coarsen(free, occupied, factor)
    robot = ((rr_ - r0) // factor, (rc_ - c0) // factor)
    # clearance from the mapping cells, not from the coarse blocks: a block is occupied when any of its
    # cells is, which narrowed 0.8 m doors that run diagonally through the grid (the odom frame is
    # the start's heading) until the robot, standing in one, had no way out
    clearance = block_clearance(occupied, res, factor)
    passable = passable_mask(cfree, cocc, res, config.body.radius_m, clearance)
    passable = _escape(passable, cocc, robot, int(math.ceil(config.body.radius_m / pres)) + 1)
    distance, predecessor = path_costs(passable, robot, pres, clearance_penalty(clearance, config, res))
    search = Search(passable, distance, predecessor, (r0, c0), factor, robot)
    # every planning cell's nearest reachable cell: a frontier is approached from there if it is
    # within approach_m (the lidar sees past it without standing on it)
    reachable = np.isfinite(distance)
    gap, (near_r, near_c) = cast(tuple[np.ndarray, np.ndarray],
                                 ndimage.distance_transform_edt(~reachable, return_indices=True))
    gap = gap * pres
    ranked: list[Frontier] = []
    for rr, cc in frontier_clusters(free, occupied, config):
        kr, kc = rr // factor, cc // factor
        ok = gap[kr, kc] <= config.approach_m
        if not ok.any() or not reachable.any():
            continue  # unreachable now (ignored, not blacklisted: it may open up later)
        ar, ac = near_r[kr, kc], near_c[kr, kc]
        d = distance[ar, ac] + gap[kr, kc]
        cy, cx = rr.mean(), cc.mean()
        pr, pc = rr[ok], cc[ok]
        j = int(np.argmin((pr - cy) ** 2 + (pc - cx) ** 2))
        target = (int(ar[ok][j]), int(ac[ok][j]))
        tx = grid.origin_x_m + (c0 + (target[1] + 0.5) * factor) * res
        ty = grid.origin_y_m + (r0 + (target[0] + 0.5) * factor) * res
        if any(math.hypot(tx - bx, ty - by) <= config.blacklist_radius_m for bx, by in state.blacklist):
            continue
        dmin = float(d[ok].min())
        size = rr.size * res
        ranked.append(Frontier(size, dmin, target, (tx, ty),
                               config.distance_weight * dmin - config.size_weight * size))
    ranked.sort(key=lambda f: (f.cost, f.target))
    return ranked, search


def _waypoints(path: list[tuple[int, int]], grid: OccupancyGrid, search: Search,
               config: FrontierConfig) -> list[Point2D]:
    """Waypoints every ``waypoint_spacing_m`` along the path, up to ``max_path_m`` of it."""
    pres = search.factor * config.resolution_m
    cells_a = np.asarray(path, dtype=np.float64)
    along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(cells_a, axis=0).T) * pres)])
    keep = [i for i in range(1, len(path)) if along[i] <= config.max_path_m] or [len(path) - 1]
    out: list[Point2D] = []
    last = 0.0
    for n, i in enumerate(keep):
        if along[i] - last >= config.waypoint_spacing_m - 1e-9 or n == len(keep) - 1:
            r, c = path[i]
            x = grid.origin_x_m + search.origin[1] * config.resolution_m + (c + 0.5) * pres
            y = grid.origin_y_m + search.origin[0] * config.resolution_m + (r + 0.5) * pres
            out.append(Point2D(x_m=x, y_m=y))
            last = along[i]
    return out


def plan_frontier(ctx: PlanContext, config: PlannerConfig) -> Plan:
    """The frontier baseline's decision (a ``core.PlanningStrategy``); mutates only the target memory.

    The cheapest reachable frontier (explore_lite cost) is pursued along its Dijkstra path. It is
    blacklisted when pursued ``MAX_ATTEMPTS`` decisions without getting closer (a progress timeout), or
    when the robot stands on its target and it is still a frontier (nothing more to see from there).
    Done when no reachable, non-blacklisted frontier of at least ``min_frontier_size_m`` is left.

    Args:
        ctx: A ``PlanContext`` whose ``frontier`` is a ``FrontierState``.
        config: Planner configuration (``config.frontier``).

    Returns:
        A plan whose waypoints follow the path (odom frame), or a done plan.
    """
    state = ctx.frontier
    fcfg = config.frontier
    sectors = ctx.graph.action_count - 1
    if not isinstance(state, FrontierState) or state.grid is None or state.pose is None:
        return Plan(PlannerMode.FRONTIER, -1, -1, reason="no scan with odometry yet: waiting",
                    diagnostics=DecisionDiagnostics(stage=DecisionStage.FRONTIER_WAITING))
    pose = state.pose
    ranked, search = rank_frontiers(state, fcfg)
    arrive_m = max(fcfg.blacklist_radius_m, 2 * config.move_tolerance_m)

    def blacklisted(f: Frontier) -> bool:
        return any(math.hypot(f.target_xy_m[0] - bx, f.target_xy_m[1] - by) <= fcfg.blacklist_radius_m
                   for bx, by in state.blacklist)

    chosen: Frontier | None = None
    for f in ranked:
        if blacklisted(f):
            continue
        same = state.target_xy_m is not None and math.hypot(
            f.target_xy_m[0] - state.target_xy_m[0], f.target_xy_m[1] - state.target_xy_m[1]) <= fcfg.blacklist_radius_m
        remaining = float(search.distance[f.target])
        if same:
            progressed = remaining < state.best_distance_m - PROGRESS_M
            attempts = 1 if progressed else state.attempts + 1
            here = math.hypot(f.target_xy_m[0] - pose.x_m, f.target_xy_m[1] - pose.y_m) <= arrive_m
            if here or attempts > MAX_ATTEMPTS:
                state.fail()  # reached and still a frontier, or no progress: give up on it
                continue
            state.attempts = attempts
            state.best_distance_m = min(state.best_distance_m, remaining)
        else:
            state.attempts, state.best_distance_m = 1, remaining
        state.target_xy_m = f.target_xy_m
        chosen = f
        break
    if chosen is None:
        state.target_xy_m = None
        return Plan(PlannerMode.FRONTIER, -1, -1, done=True,
                    diagnostics=DecisionDiagnostics(stage=DecisionStage.FRONTIER_COMPLETE),
                    reason=f"exploration complete: no reachable frontier of {fcfg.min_frontier_size_m:.2f} m "
                           f"or more left ({len(state.blacklist)} blacklisted)")
    candidates = [CandidateTerms(
        action=sector_toward(f.target_xy_m[0] - pose.x_m, f.target_xy_m[1] - pose.y_m, sectors),
        target_place_id=-1, info_gain=fcfg.size_weight * f.size_m, utility=0.0,
        collision_cost=fcfg.distance_weight * f.distance_m, visits=0, value=-f.cost,
        probability=1.0 if f is chosen else 0.0) for f in ranked if not blacklisted(f)][:config.max_candidates]
    path = extract_path(search.predecessor, search.robot, chosen.target)
    return Plan(PlannerMode.FRONTIER, -1, -1, candidates, _waypoints(path, state.grid, search, fcfg),
                start=pose, reason=f"frontier of {chosen.size_m:.2f} m at {chosen.distance_m:.2f} m "
                                   f"(cost {chosen.cost:.2f}), path {len(path)} cells",
                timeout_s=fcfg.move_timeout_s,
                diagnostics=DecisionDiagnostics(stage=DecisionStage.FRONTIER, path_length_m=chosen.distance_m,
                                                info_gain_nats=fcfg.size_weight * chosen.size_m,
                                                step_cost_nats=fcfg.distance_weight * chosen.distance_m,
                                                value_nats=-chosen.cost))
