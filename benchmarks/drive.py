"""An exploration without processes, for the belief and planner benchmarks: the real handlers, a simulated robot.

``ExploreDrive`` runs one exploration in this process: the simulator core (physics, the 360-beam
lidar model, odometry) and the belief and planner services' own handlers (``BeliefHandler``,
``PlannerHandler``), which receive exactly the messages the services would: each ``Observation``
goes to ``BeliefHandler.handle``, its ``MapUpdate`` and ``BeliefState`` to ``PlannerHandler.handle``,
and the ``MoveTo`` that comes back is carried out. Only two services are stood in for:

- *motion*: the robot is carried along the ``MoveTo``'s waypoints (``Simulator.teleport``, the
  odometry moved exactly as far, then one control tick at rest) while the floor joins each to the
  next within 1 m of the straight way (motion's controller slides around obstacles), to the last
  one or, as the controller does, to the nearest point within the move's tolerance of it where the
  body fits; otherwise to the last waypoint it can reach, ``BLOCKED``;
- *perception*: the observation is built from the real scan (perception's ``scan_sector_distances``)
  and odometry; each spot (0.1 m) shows its own view (a revisit shows it again), standing in for
  panorama matching, which is not what the belief's cost depends on.

So a 10,000-place map takes minutes, not hours, and every step goes through the services' entry
points.

``bench_world`` names the worlds: a shipped one, a generated one (``warehouse``, ``office``,
``house``: ``worlds.generate``, 2,000 m²) or ``campus`` (generated buildings side by side, joined
by doors: the 10,000-place world).
"""

from __future__ import annotations

import math
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import cast

import numpy as np
from scipy import ndimage

from runtime.bus import Bus
from schemas.base import Message, Pose2D
from schemas.belief import BeliefState, MapSnapshot, MapSnapshotRequest, MapUpdate
from schemas.geometry import wrap_angle
from schemas.mission import Mission, MissionKind
from schemas.motion import MoveResult, MoveStatus
from schemas.perception import Observation
from schemas.planner import Decision, MoveTo
from schemas.robot import RobotBody
from schemas.simulator import Odometry
from services.belief.adapter import BeliefHandler
from services.belief.config import BeliefServiceConfig
from services.perception.config import PerceptionConfig
from services.perception.sectors import scan_sector_distances
from services.planner.adapter import PlannerHandler
from services.planner.config import PlannerConfig
from services.simulator.core import Simulator
from worlds.generate import KINDS, generate_world
from worlds.maps import Pose, World, load_world, world_from_grid

VIEW_SPOT_M = 0.1
"""Poses this close show the same view (perception's panorama matching stands in), metres."""
CAMPUS = ("warehouse", "office", "warehouse")
"""The buildings of ``campus``, left to right."""
DOOR_M = 1.6
"""Width of the doors between the buildings of ``campus``, metres."""


def bench_world(name: str, *, area_m2: float = 2000.0, seed: int = 1) -> World:
    """A world by name: ``campus``, a generated kind (``warehouse``, ``office``, ``house``) or a shipped one.

    Raises:
        worlds.errors.WorldError: no such world (``load_world``).
    """
    if name == "campus":
        return campus_world(CAMPUS, area_m2=area_m2, seed=seed)
    if name in KINDS:
        gen = generate_world(name, area_m2, seed)
        return world_from_grid(gen.solid, tall_solid=gen.tall_solid, objects=list(gen.objects), starts=gen.starts,
                               name=gen.name, resolution_m=gen.resolution_m)
    return load_world(name)


def campus_world(kinds: tuple[str, ...], *, area_m2: float, seed: int) -> World:
    """Generated buildings side by side (bottoms aligned), a door every ~8 m through each shared wall.

    A door is cut where both buildings have free floor within 1.5 m of the shared wall all across
    its width; the starts are the first building's. The cameras see the low band only (benchmarks).
    """
    gens = [generate_world(kind, area_m2, seed + k) for k, kind in enumerate(kinds)]
    res = gens[0].resolution_m
    rows = max(g.solid.shape[0] for g in gens)
    parts = [np.vstack([np.ones((rows - g.solid.shape[0], g.solid.shape[1]), dtype=bool), g.solid]) for g in gens]
    solid = np.hstack(parts)
    seams = np.cumsum([p.shape[1] for p in parts])[:-1]
    door, reach = int(round(DOOR_M / res)), int(round(1.5 / res))
    for seam in seams:
        r = 0
        while r + door <= rows:
            band = slice(r, r + door)
            left = _free_run(solid[band, seam - reach:seam][:, ::-1])
            right = _free_run(solid[band, seam:seam + reach])
            if left is not None and right is not None:
                solid[band, seam - left:seam + right] = False
                r += int(round(8.0 / res))
            else:
                r += door // 4
    starts = tuple((x, y, yaw) for x, y, yaw in gens[0].starts)
    return world_from_grid(solid, resolution_m=res, starts=starts, name="campus_" + "_".join(kinds))


def _free_run(strip: np.ndarray) -> int | None:
    """Columns from the seam (column 0) to where every row of ``strip`` has reached free floor, or None."""
    free = ~strip
    first = np.where(free.any(axis=1), free.argmax(axis=1), -1)
    if (first < 0).any():
        return None
    return int(first.max()) + 1


def compose(a: Pose, b: Pose) -> Pose:
    """The pose ``a ∘ b`` (``b`` given in ``a``'s frame, returned in ``a``'s parent frame)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], wrap_angle(a[2] + b[2])


def invert(a: Pose) -> Pose:
    """The pose ``a^-1``."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return -c * a[0] - s * a[1], s * a[0] - c * a[1], -a[2]


def drive_planner_config(seed: int) -> PlannerConfig:
    """The exploration's planner: the default one, except that it explores until no novelty is left.

    ``efe.explore_stop_cost_nats`` 0: the stop rule that ends a run when the last scraps of unseen
    space are not worth the way there would end the campus at ~6,000 places; the benchmarks need the
    map to grow to 10,000 (the decisions themselves are made as usual).
    """
    return PlannerConfig.model_validate({"seed": seed, "efe": {"explore_stop_cost_nats": 0.0}})


class LocalBus:
    """The part of the ``Bus`` the planner handler uses: its queries, answered by the belief handler in-process."""

    def __init__(self, belief: BeliefHandler) -> None:
        self.belief = belief

    def query(self, request: Message, reply_cls: type, *, timeout_s: float) -> Message | None:
        """``MapSnapshotRequest`` -> the belief's ``MapSnapshot``; anything else: no reply."""
        if isinstance(request, MapSnapshotRequest) and reply_cls is MapSnapshot:
            return self.belief.serve(request)
        return None


def local_bus(belief: BeliefHandler) -> Bus:
    """A ``LocalBus`` where a planner handler wants a ``Bus`` (it only queries)."""
    return cast(Bus, LocalBus(belief))


@dataclass
class StepTiming:
    """What one step of the drive cost and made.

    Attributes:
        places: Places in the map after the step.
        belief_ms: ``BeliefHandler.handle`` of the observation, wall milliseconds.
        belief_cpu_ms: Its process CPU time, milliseconds (less sensitive to a loaded machine).
        planner_ms: ``PlannerHandler.handle`` of the ``MapUpdate`` and the ``BeliefState``, milliseconds.
        planner_cpu_ms: Its process CPU time, milliseconds.
        map_update_places: Places in the step's ``MapUpdate``.
        map_update_edges: Edges in it.
        stage: The decision's ``diagnostics.stage`` (empty without a decision).
    """

    places: int
    belief_ms: float
    belief_cpu_ms: float
    planner_ms: float
    planner_cpu_ms: float
    map_update_places: int
    map_update_edges: int
    stage: str


@dataclass
class ExploreDrive:
    """One in-process exploration (see the module docstring).

    Args:
        world: The world.
        seed: Simulator and planner seed.
        start_index: Which start pose of the world.
        checkpoint_dir: The belief's checkpoint directory (a temporary one if None; checkpoints are
            part of the step the service runs).
        belief_config: Belief parameters (defaults otherwise, with the checkpoint directory).
        planner_config: Planner parameters (``drive_planner_config`` otherwise).
    """

    world: World
    seed: int = 0
    start_index: int = 0
    checkpoint_dir: Path | None = None
    belief_config: BeliefServiceConfig | None = None
    planner_config: PlannerConfig | None = None
    steps: list[StepTiming] = field(default_factory=list)
    on_messages: Callable[[list[Message]], None] | None = None

    def __post_init__(self) -> None:
        starts = self.world.starts
        start = starts[self.start_index % len(starts)] if starts else None
        self.sim = Simulator(self.world, start=start, seed=self.seed)
        self.body = RobotBody()
        if self.checkpoint_dir is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="cogmap-bench-")
            self.checkpoint_dir = Path(self._tmp.name)
        config = self.belief_config or BeliefServiceConfig()
        self.belief = BeliefHandler(config.model_copy(update={"checkpoint_dir": str(self.checkpoint_dir)}))
        self.planner = PlannerHandler(self.planner_config or drive_planner_config(self.seed), local_bus(self.belief))
        self.sectors = PerceptionConfig().sectors
        self._views: dict[tuple[int, int], int] = {}
        self._step = 0
        self._move: MoveResult | None = None
        self.done = False
        self.last_update: MapUpdate | None = None
        self.last_state: BeliefState | None = None
        mission = Mission(mission_id=1, kind=MissionKind.EXPLORE)
        self.belief.handle(mission)
        self.planner.handle(mission)

    @property
    def place_count(self) -> int:
        """Places in the belief's map."""
        return self.belief.belief.places.place_count

    def step(self) -> StepTiming:
        """One observation, belief step, decision and move (a line on stderr every 100 steps)."""
        obs = self._observe()
        c0, t0 = time.process_time(), time.perf_counter()
        out = list(self.belief.handle(obs))
        c1, t1 = time.process_time(), time.perf_counter()
        update = next(m for m in out if isinstance(m, MapUpdate))
        state = next(m for m in out if isinstance(m, BeliefState))
        decided = list(self.planner.handle(update)) + list(self.planner.handle(state))
        c2, t2 = time.process_time(), time.perf_counter()
        self.last_update, self.last_state = update, state
        if self.on_messages is not None:
            self.on_messages(out + decided)
        decision = next((m for m in decided if isinstance(m, Decision)), None)
        goal = next((m for m in decided if isinstance(m, MoveTo)), None)
        self._move = self._carry_out(goal, state) if goal is not None else None
        self.done = self.done or (decision is not None and decision.done)
        timing = StepTiming(self.place_count, (t1 - t0) * 1000.0, (c1 - c0) * 1000.0, (t2 - t1) * 1000.0,
                            (c2 - c1) * 1000.0, len(update.places),
                            len(update.edges),
                            decision.diagnostics.stage.value if decision and decision.diagnostics else "")
        self.steps.append(timing)
        if len(self.steps) % 100 == 0:
            sys.stderr.write(f"drive: step {len(self.steps)}, {timing.places} places\n")
        return timing

    def _observe(self) -> Observation:
        sim = self.sim
        scan = sim.scan_message()
        odom = sim.odometry_message()
        x, y, _ = sim.true_pose
        spot = (round(x / VIEW_SPOT_M), round(y / VIEW_SPOT_M))
        is_new = spot not in self._views
        view_id = self._views.setdefault(spot, len(self._views))
        sectors = scan_sector_distances(scan, odom_yaw_rad=odom.odom_yaw_rad, config=self.sectors)
        obs = Observation(stamp_ns=scan.stamp_ns, step=self._step, view_id=view_id, match_score=0.9,
                          is_new_view=is_new, view_count=len(self._views), sector_free_m=[float(d) for d in sectors],
                          odom=_pose(odom), move=self._move, tick=scan.tick, scan=scan)
        self._step += 1
        return obs

    def _carry_out(self, goal: MoveTo, state: BeliefState) -> MoveResult:
        """Motion's part: along the waypoints (believed frame) while the robot fits, then one tick at rest."""
        sim = self.sim
        before = sim.odometry_message()
        odom0 = (before.odom_x_m, before.odom_y_m, before.odom_yaw_rad)
        believed0 = (state.believed.x_m, state.believed.y_m, state.believed.yaw_rad)
        # believed -> world: start ∘ odom0 ∘ believed0^-1 (odometry is exact: teleports carry it)
        to_world = compose(compose(sim.start_pose, odom0), invert(believed0))
        x, y, yaw = sim.true_pose
        status = MoveStatus.REACHED
        for wp in goal.waypoints:
            gx, gy, _ = compose(to_world, (wp.x_m, wp.y_m, 0.0))
            if math.hypot(gx - x, gy - y) < 1e-9:
                continue
            # the controller ends the move within the tolerance of the last waypoint, and passes the others
            tolerance = goal.tolerance_m if wp is goal.waypoints[-1] else 0.0
            stop = self._reach((x, y), (gx, gy), tolerance)
            if stop is None:
                status = MoveStatus.BLOCKED
                break
            x, y, yaw = stop[0], stop[1], math.atan2(stop[1] - y, stop[0] - x)
        sim.teleport(x, y, yaw, move_odometry=True)
        sim.step(0.0, 0.0)
        after = sim.odometry_message()
        ox, oy = after.odom_x_m - odom0[0], after.odom_y_m - odom0[1]
        rot = believed0[2] - odom0[2]
        c, s = math.cos(rot), math.sin(rot)
        return MoveResult(goal_id=goal.goal_id, status=status, action=goal.action,
                          target_place_id=goal.target_place_id, start_odom=_pose(before), final_odom=_pose(after),
                          believed_dx_m=c * ox - s * oy, believed_dy_m=s * ox + c * oy,
                          believed_dyaw_rad=wrap_angle(after.odom_yaw_rad - odom0[2]),
                          distance_m=math.hypot(ox, oy), duration_s=1.0, tick=sim.tick,
                          failure_reason="" if status is MoveStatus.REACHED else "blocked")


    def _reach(self, a: tuple[float, float], b: tuple[float, float], tolerance_m: float) -> tuple[float, float] | None:
        """Where the robot stops going from ``a`` to ``b``: within ``tolerance_m`` of ``b``, or None (blocked).

        Motion's controller slides around obstacles toward its goal and ends the move once it is
        within the goal's tolerance: the robot gets to the point of that disc nearest ``b`` where
        its body fits, if the floor joins it to ``a`` within 1 m of the straight way; a way that
        needs a longer detour it does not find (and reports ``blocked``). Requiring ``b`` itself
        refused moves the controller makes: a place closer to a wall than the robot's radius
        (measured on a generated 2,000 m² office: 365 of the first 400 moves, and the exploration
        stuck at 438 places).
        """
        world, radius = self.world, self.body.radius_m
        (ra, ca), (rb, cb) = world.cell_of(*a), world.cell_of(*b)
        pad = int(math.ceil(1.0 / world.resolution_m))
        r0, c0 = max(0, min(ra, rb) - pad), max(0, min(ca, cb) - pad)
        window = world.clearance[r0:max(ra, rb) + pad + 1, c0:max(ca, cb) + pad + 1] >= radius
        labels = np.asarray(ndimage.label(window)[0])  # type: ignore[index]  # (labels, count)
        la = labels[ra - r0, ca - c0]
        if la <= 0:
            return None
        if labels[rb - r0, cb - c0] == la:
            return b
        k = int(math.ceil(tolerance_m / world.resolution_m))
        rows, cols = np.mgrid[rb - k:rb + k + 1, cb - k:cb + k + 1]
        inside = (rows - r0 >= 0) & (rows - r0 < labels.shape[0]) & (cols - c0 >= 0) & (cols - c0 < labels.shape[1])
        rows, cols = rows[inside], cols[inside]
        near = np.hypot(rows - rb, cols - cb) * world.resolution_m
        ok = (near <= tolerance_m + 1e-9) & (labels[rows - r0, cols - c0] == la)
        if not ok.any():
            return None
        best = int(np.argmin(np.where(ok, near, np.inf)))
        return world.cell_center(int(rows[best]), int(cols[best]))


def _pose(odom: Odometry) -> Pose2D:
    return Pose2D(x_m=odom.odom_x_m, y_m=odom.odom_y_m, yaw_rad=odom.odom_yaw_rad)
