"""The simulator core: one world, one robot, its sensors and the scenario, stepped by control ticks.

Public API (stable; other services' benchmarks use it in-process)::

    from services.simulator.core import Simulator

    sim = Simulator.from_world("warehouse_large", seed=0, start=(1.38, -5.43, 1.48))
    sim.tick                      # current control tick k (0 at start)
    sim.sim_time_s                # k * tick_s
    sim.true_pose                 # (x_m, y_m, yaw_rad) in the world frame (truth)
    sim.odom_pose                 # (x_m, y_m, yaw_rad) in the odom frame (drifts)
    sim.world.is_free(x, y)       # also world.clearance_m(x, y), world.extent, world.free_area_m2
    sim.scan_message()            # LaserScan of tick k (cached: same object until the state changes)
    sim.odometry_message()        # Odometry of tick k
    sim.truth_message()           # TruthState of tick k (pose, distance, lidar coverage, contacts)
    sim.ceiling_builder()         # computes the coverage ceiling; sim.set_ceiling(builder.mask()) reports it
    sim.camera_frames()           # CameraFrames of tick k (black images if a blackout is active)
    sim.camera_images()           # the same as a list of (h, w, 3) uint8 BGR arrays
    sim.tick_messages()           # [scan, odom, truth]: what the service publishes for tick k
    sim.step(v_mps, w_radps)      # one control tick (0.1 s, physics substeps inside) -> tick k+1
                                  #   (defer_coverage=True: the tick's coverage waits for the truth)
    sim.teleport(x, y, yaw, move_odometry=False)   # harness intervention / kidnapping
    sim.scan_ranges()             # float32 ranges of tick k (numpy); sim.true_ranges() exact ones

Also ``Simulator.from_config(SimulatorConfig(...))`` (loads world and scenario files) and
``Simulator(world, config, scenario=..., start=..., seed=...)`` for an already loaded ``World``.

Determinism: every random draw comes from a generator seeded with ``(seed, tick, stream)``, so the
same world, seed and command sequence give identical sensor streams, however often a message is
asked for. The core holds state but no bus, clock or global RNG; only the two constructors that
take names or paths read files (through ``world.load_world`` and ``scenario.load_scenario``).
"""

from __future__ import annotations

import math

import numpy as np

from schemas.geometry import wrap_angle
from schemas.simulator import CameraFrames, LaserScan, Odometry, TruthState
from services.simulator.camera import CameraRig
from services.simulator.config import OdometryConfig, SimulatorConfig
from services.simulator.coverage import Coverage, ceiling_key
from services.simulator.errors import PoseError
from services.simulator.lidar import Lidar
from services.simulator.odometry import WheelOdometry
from services.simulator.physics import Physics
from worlds.maps import FloatArray, Pose, World, default_start, load_world
from worlds.scenario import Scenario, load_scenario
from worlds.visibility import CeilingBuilder

_STREAM_LIDAR = 1
_STREAM_ODOM = 2
_STREAM_CAMERA = 3


class Simulator:
    """A deterministic simulation of one robot in one world.

    Args:
        world: The loaded world.
        config: Simulator configuration (robot, sensors, tick length); defaults if None.
        scenario: Optional scenario (obstacles, faults, drift, teleports); its start, seed and drift
            apply unless ``start``/``seed`` are given here.
        start: Initial true pose ``(x_m, y_m, yaw_rad)``; else config, scenario, then ``default_start``.
        seed: Random seed; else the scenario's, else the config's.
        shared: A fleet: the other robot whose physics space (walls, obstacles, robots) this one joins
            (``services.simulator.fleet``); None: a world of its own.
        group: This robot's shape group in a shared space (>= 1 in a fleet, 0 alone).

    Raises:
        PoseError: the start pose is not in a free cell.

    Examples:
        >>> sim = Simulator.from_world("warehouse_mini", seed=1)
        >>> sim.step(0.2, 0.0)
        >>> sim.tick, sim.scan_message().beam_count
        (1, 360)
    """

    def __init__(self, world: World, config: SimulatorConfig | None = None, *, scenario: Scenario | None = None,
                 start: Pose | None = None, seed: int | None = None, shared: Simulator | None = None,
                 group: int = 0):
        config = config or SimulatorConfig()
        if scenario is not None and scenario.drift is not None:
            config = config.model_copy(update={"odometry": OdometryConfig(**scenario.drift.model_dump())})
        self.config = config
        self.world = world
        self.scenario = scenario or Scenario()
        if seed is None:
            seed = self.scenario.seed if self.scenario.seed is not None else config.seed
        self.seed = int(seed)
        if start is None:
            start = config.start or self.scenario.start
        if start is None:
            starts = world.starts
            start = starts[config.start_index % len(starts)] if starts else default_start(world)
        start = (float(start[0]), float(start[1]), float(start[2]))
        self._check_pose(start)
        self.start_pose: Pose = start  # where the odom frame began (a viewer's believed -> world)
        self.physics = Physics(world, config.robot, start, radius_m=config.body.radius_m,
                               shared=shared.physics if shared is not None else None, group=group)
        self.lidar = Lidar(config.lidar, shape_filter=self.physics.lidar_filter)
        self.cameras = CameraRig(world, config.camera)
        self.odometry = WheelOdometry(config.odometry)
        self.coverage = Coverage(world, config.lidar.range_max_m, start_xy_m=start[:2],
                                 radius_m=config.body.radius_m) if config.coverage_enabled else None
        self.tick = 0
        self.distance_m = 0.0
        self.contacts = 0
        self.robot_contacts = 0  # ticks touching another robot (a fleet)
        self.robot_collisions = 0  # times it began touching one
        self._touching_robot = False
        self.team: dict[str, float] | None = None  # a fleet's team coverage, set by the fleet each tick
        self.interventions = 0
        self.last_reached: Pose | None = None
        self._anchor: tuple[float, float, float] = (start[0], start[1], 0.0)  # x, y, sim time of progress
        self._obstacle_poses: dict[str, tuple[float, float, float]] = {}
        self.teleports_fired: frozenset[int] = frozenset()  # coverage- or distance-triggered teleports done
        self._coverage_due = False  # the current tick's scan is not in the coverage yet (step's defer_coverage)
        self._apply_scenario(-1.0, 0.0)
        self._invalidate()
        self._update_coverage()

    @classmethod
    def from_world(cls, world: str = "warehouse_small", *, seed: int = 0, start: Pose | None = None,
                   config: SimulatorConfig | None = None, scenario: Scenario | str | None = None) -> Simulator:
        """Load a world by name or yaml path and build a simulator on it.

        Args:
            world: Shipped world name or map_server yaml path.
            seed: Random seed.
            start: Initial true pose; the world's first start pose (or a default) if None.
            config: Configuration (its ``world`` and ``seed`` are ignored here).
            scenario: A ``Scenario`` or the path of a scenario TOML file.
        """
        if isinstance(scenario, str):
            scenario = load_scenario(scenario)
        return cls(load_world(world), config, scenario=scenario, start=start, seed=seed)

    @classmethod
    def from_config(cls, config: SimulatorConfig) -> Simulator:
        """Build from a service configuration: world, scenario file, seed, start.

        The world is ``map_path`` if set, else the scenario's ``world`` if it names one (its obstacles
        and poses belong to that world), else ``world``.
        """
        scenario = load_scenario(config.scenario) if config.scenario else None
        name = config.map_path or (scenario.world if scenario is not None else None) or config.world
        return cls(load_world(name), config, scenario=scenario)

    # --- state -------------------------------------------------------------------------------

    @property
    def sim_time_s(self) -> float:
        """Simulated time of the current tick, s."""
        return self.tick * self.config.tick_s

    @property
    def stamp_ns(self) -> int:
        """Simulated time of the current tick, ns."""
        return round(self.tick * self.config.tick_s * 1e9)

    @property
    def true_pose(self) -> Pose:
        """True pose ``(x_m, y_m, yaw_rad)`` in the world frame."""
        return self.physics.pose

    @property
    def odom_pose(self) -> Pose:
        """Wheel-odometry pose ``(x_m, y_m, yaw_rad)`` in the odom frame."""
        s = self.odometry.state
        return (s.x_m, s.y_m, s.yaw_rad)

    def _rng(self, stream: int) -> np.random.Generator:
        return np.random.Generator(np.random.PCG64([self.seed, self.tick, stream]))

    def _invalidate(self) -> None:
        self._true_ranges: FloatArray | None = None
        self._scan: LaserScan | None = None
        self._odom: Odometry | None = None
        self._truth: TruthState | None = None
        self._frames: CameraFrames | None = None

    def sensors_changed(self) -> None:
        """Something else moved in this robot's world (another robot of a fleet): sense afresh."""
        self._invalidate()

    def set_team(self, team: dict[str, float]) -> None:
        """A fleet's team coverage (``covered_m2``, ``fraction``, ``overlap_m2``) for this robot's truth."""
        self.team = team
        self._truth = None

    def _check_pose(self, pose: Pose) -> None:
        if not self.world.is_free(pose[0], pose[1]):
            raise PoseError(f"pose ({pose[0]:.3f}, {pose[1]:.3f}) is not in a free cell of {self.world.name}")

    # --- stepping ------------------------------------------------------------------------------

    def step(self, v_mps: float, w_radps: float, *, defer_coverage: bool = False) -> None:
        """Advance one control tick under the command ``(v_mps, w_radps)``.

        The command is clamped to the robot's limits and reached under its acceleration limits;
        physics runs ``config.substeps`` substeps; odometry integrates the wheels; scenario events
        up to the new time apply. The tick then is ``tick + 1``.

        With ``defer_coverage`` the new tick's scan joins the coverage (truth only: nothing the robot
        senses) when something asks for it (``settle_coverage``: the truth message, the state, the
        next step or teleport), not now, so the service can publish the scan and the odometry first
        and draw the coverage while motion works on them. What is measured is the same.
        """
        self.settle_coverage()
        if not (math.isfinite(v_mps) and math.isfinite(w_radps)):
            v_mps, w_radps = 0.0, 0.0
        cfg = self.config
        x0, y0, _ = self.physics.pose
        result = self.physics.step(v_mps, w_radps, dt_s=cfg.tick_s, substeps=cfg.substeps)
        self.odometry.update(result.wheel_distance_m, result.wheel_turn_rad, cfg.tick_s, self._rng(_STREAM_ODOM))
        x1, y1, _ = self.physics.pose
        self.distance_m += math.hypot(x1 - x0, y1 - y0)
        if result.contact:
            self.contacts += 1
        if result.robot_contact:
            self.robot_contacts += 1
            if not self._touching_robot:
                self.robot_collisions += 1
        self._touching_robot = result.robot_contact
        t0 = self.sim_time_s
        self.tick += 1
        self._invalidate()
        self._apply_scenario(t0, self.sim_time_s)
        moved = (x1, y1) != (x0, y0) or result.w_radps != 0.0
        if moved or self._scenario_changed:
            self._coverage_due = True
            if not defer_coverage:
                self.settle_coverage()
        self._watch_progress()

    def settle_coverage(self) -> None:
        """Add the current tick's scan to the coverage if ``step(defer_coverage=True)`` left it out."""
        if self._coverage_due:
            self._coverage_due = False
            self._update_coverage()

    def mark_reached(self) -> None:
        """A move reached its goal here: an intervention carries the robot back to this pose."""
        self.last_reached = self.physics.pose

    def hold_progress(self) -> None:
        """The robot is meant to stand still now (a fleet's robot that is done): no intervention for it.

        Its progress is measured afresh from here and now, at every tick it holds.
        """
        x, y, _ = self.physics.pose
        self._anchor = (x, y, self.sim_time_s)

    def _watch_progress(self) -> None:
        """The person's rule (``config.interventions``), in simulated time."""
        rule = self.config.interventions
        if not rule.enabled:
            return
        x, y, _ = self.physics.pose
        ax, ay, at = self._anchor
        if math.hypot(x - ax, y - ay) >= rule.progress_m:
            self._anchor = (x, y, self.sim_time_s)
        elif self.sim_time_s - at >= rule.no_progress_s - 1e-9:
            target = self.last_reached or self.start_pose
            try:
                self.teleport(*target)
            except PoseError:  # something stands there now: the start, else nowhere to carry it
                target = self.start_pose
                try:
                    self.teleport(*target)
                except PoseError:
                    return
            self.interventions += 1
            self._anchor = (target[0], target[1], self.sim_time_s)

    def teleport(self, x_m: float, y_m: float, yaw_rad: float, *, move_odometry: bool = False) -> None:
        """Carry the robot to a world pose (at rest). The tick does not change.

        Args:
            x_m: World x, m.
            y_m: World y, m.
            yaw_rad: World heading, rad.
            move_odometry: Also move the odometry by the same displacement (default: wheels see nothing).

        Raises:
            PoseError: the pose is not in a free cell.
        """
        self._check_pose((x_m, y_m, yaw_rad))
        self.settle_coverage()
        ox, oy, oyaw = self.physics.pose
        if move_odometry:
            c, s = math.cos(oyaw), math.sin(oyaw)
            dx, dy = x_m - ox, y_m - oy
            self.odometry.carry(c * dx + s * dy, -s * dx + c * dy, wrap_angle(yaw_rad - oyaw))
        self.physics.set_pose(x_m, y_m, yaw_rad)
        self._invalidate()
        self._update_coverage()

    def _apply_scenario(self, t0_s: float, t1_s: float) -> None:
        scenario = self.scenario
        self._scenario_changed = False
        wanted = scenario.obstacles_at(t1_s)
        if wanted != self._obstacle_poses:
            by_id = {o.id: o for o in scenario.obstacles}
            for obstacle_id in set(self._obstacle_poses) - set(wanted):
                self.physics.remove_obstacle(obstacle_id)
                self.cameras.remove_obstacle(obstacle_id)
            for obstacle_id, pose in wanted.items():
                if self._obstacle_poses.get(obstacle_id) == pose:
                    continue
                spec = by_id[obstacle_id]
                polygon = spec.polygon_at(pose)
                self.physics.set_obstacle(obstacle_id, polygon, lidar_visible=spec.lidar_visible)
                if spec.camera_visible:
                    self.cameras.set_obstacle(obstacle_id, polygon, spec.colour_bgr)
            self._obstacle_poses = wanted
            self._scenario_changed = True
        for jump in scenario.teleports_in(t0_s, t1_s):
            self.teleport(*jump.target(self.start_pose), move_odometry=jump.move_odometry)
            self._scenario_changed = True
        if t1_s > 0:
            coverage = self.coverage.fraction if self.coverage is not None else 0.0
            for k in scenario.progress_teleports(coverage, self.distance_m, self.teleports_fired):
                jump = scenario.teleports[k]
                self.teleports_fired = self.teleports_fired | {k}
                self.teleport(*jump.target(self.start_pose), move_odometry=jump.move_odometry)
                self._scenario_changed = True

    def _update_coverage(self) -> None:
        if self.coverage is None:
            return
        x, y, yaw = self.physics.pose
        self.coverage.add_scan(x, y, np.asarray(self.lidar.angles_rad + yaw, dtype=np.float64), self.true_ranges(),
                               fan=not self.lidar.full_circle)

    # --- coverage ceiling ------------------------------------------------------------------------

    def ceiling_key(self) -> str | None:
        """The cache name of this world's and start's coverage ceiling (None without coverage)."""
        if self.coverage is None:
            return None
        lidar = self.config.lidar
        return ceiling_key(self.world, self.coverage.reach, spacing_m=self.config.ceiling_spacing_m,
                           beam_count=self.lidar.full_circle_beams, range_max_m=lidar.range_max_m)

    def ceiling_builder(self) -> CeilingBuilder | None:
        """A builder of the coverage ceiling (advance it, then ``set_ceiling(builder.mask())``).

        None without coverage.
        """
        if self.coverage is None:
            return None
        lidar = self.config.lidar
        return CeilingBuilder(self.world, self.coverage.reach, spacing_m=self.config.ceiling_spacing_m,
                              beam_count=self.lidar.full_circle_beams, range_max_m=lidar.range_max_m)

    def set_ceiling(self, mask: np.ndarray) -> None:
        """Report ``mask`` (cells a lattice scan saw, the map's shape) as the coverage ceiling from now on."""
        if self.coverage is not None:
            self.coverage.set_ceiling(mask.astype(bool))
            self._truth = None

    # --- persistence ---------------------------------------------------------------------------

    def state(self) -> dict[str, object]:
        """What a restarted simulator needs to go on where this one is: tick, poses, counters, coverage.

        Returns:
            JSON-able scalars plus ``coverage_seen`` (uint8 array, the map's shape) when coverage is on.
        """
        self.settle_coverage()
        s = self.odometry.state
        out: dict[str, object] = {
            "world": self.world.name, "tick": self.tick, "true_pose": list(self.physics.pose),
            "odom": [s.x_m, s.y_m, s.yaw_rad], "distance_m": self.distance_m, "contacts": self.contacts,
            "start_pose": list(self.start_pose), "interventions": self.interventions,
            "last_reached": list(self.last_reached) if self.last_reached is not None else None,
            "anchor": list(self._anchor), "teleports_fired": sorted(self.teleports_fired),
        }
        if self.coverage is not None:
            out["coverage_seen"] = self.coverage.seen
        return out

    def restore(self, state: dict[str, object]) -> None:
        """Go on from a ``state()`` of the same world (robot at rest; scenario applied at that time).

        Raises:
            PoseError: the saved pose is not free here, or the state is of another world.
        """
        if state.get("world") != self.world.name:
            raise PoseError(f"saved state is of world {state.get('world')!r}, not {self.world.name!r}")
        x, y, yaw = (float(v) for v in state["true_pose"])  # type: ignore[union-attr]
        self._check_pose((x, y, yaw))
        self.tick = int(state["tick"])  # type: ignore[arg-type]
        self.physics.set_pose(x, y, yaw)
        odom = self.odometry.state
        odom.x_m, odom.y_m, odom.yaw_rad = (float(v) for v in state["odom"])  # type: ignore[union-attr]
        odom.v_mps = odom.w_radps = 0.0
        self.distance_m = float(state["distance_m"])  # type: ignore[arg-type]
        self.contacts = int(state["contacts"])  # type: ignore[arg-type]
        if "start_pose" in state:  # older checkpoints lack it: the configured start stands
            sx, sy, syaw = (float(v) for v in state["start_pose"])  # type: ignore[union-attr]
            if self.coverage is not None and (sx, sy) != self.start_pose[:2]:
                self.coverage.set_start(sx, sy)
            self.start_pose = (sx, sy, syaw)
        self.interventions = int(state.get("interventions", 0))  # type: ignore[arg-type]
        reached = state.get("last_reached")
        if isinstance(reached, list):
            self.last_reached = (float(reached[0]), float(reached[1]), float(reached[2]))
        anchor = state.get("anchor")
        self._anchor = ((float(anchor[0]), float(anchor[1]), float(anchor[2])) if isinstance(anchor, list)
                        else (x, y, self.sim_time_s))
        self.teleports_fired = frozenset(int(k) for k in state.get("teleports_fired", []))  # type: ignore[union-attr]
        seen = state.get("coverage_seen")
        if self.coverage is not None and isinstance(seen, np.ndarray):
            self.coverage.load(seen)
        self._apply_scenario(self.sim_time_s, self.sim_time_s)
        self._invalidate()
        self._update_coverage()

    # --- sensors -------------------------------------------------------------------------------

    def true_ranges(self) -> FloatArray:
        """Exact lidar ranges of the current tick (``inf`` for no return), shape (beam_count,), m."""
        if self._true_ranges is None:
            x, y, yaw = self.physics.pose
            self._true_ranges = self.lidar.true_ranges(self.physics.space, x, y, yaw)
        return self._true_ranges

    def scan_ranges(self) -> np.ndarray:
        """The float32 lidar readings of the current tick (noise, limits, dropout), shape (beam_count,)."""
        return np.frombuffer(self.scan_message().ranges_m, dtype="<f4")

    def scan_message(self) -> LaserScan:
        """The ``LaserScan`` of the current tick."""
        if self._scan is None:
            dropout = self.scenario.dropout_at(self.sim_time_s, self.config.lidar.dropout_fraction)
            ranges = self.lidar.measure(self.true_ranges(), self._rng(_STREAM_LIDAR), dropout_fraction=dropout)
            self._scan = self.lidar.message(self.tick, ranges, stamp_ns=self.stamp_ns)
        return self._scan

    def odometry_message(self) -> Odometry:
        """The ``Odometry`` of the current tick."""
        if self._odom is None:
            self._odom = self.odometry.message(self.tick, stamp_ns=self.stamp_ns)
        return self._odom

    def truth_message(self) -> TruthState:
        """The ``TruthState`` of the current tick (evaluation only)."""
        if self._truth is None:
            self.settle_coverage()
            x, y, yaw = self.physics.pose
            cov = self.coverage
            team = self.team  # a fleet's (None alone: those fields keep their defaults)
            self._truth = TruthState(
                stamp_ns=self.stamp_ns, tick=self.tick, sim_time_s=self.sim_time_s, true_x_m=x, true_y_m=y,
                true_yaw_rad=yaw, distance_m=self.distance_m, covered_m2=cov.covered_m2 if cov else 0.0,
                coverage_fraction=min(1.0, cov.fraction) if cov else 0.0, free_area_m2=self.world.free_area_m2,
                contacts=self.contacts, start_x_m=self.start_pose[0], start_y_m=self.start_pose[1],
                start_yaw_rad=self.start_pose[2], reachable_area_m2=cov.reachable_m2 if cov else 0.0,
                coverage_ceiling=cov.ceiling_fraction if cov else None, interventions=self.interventions,
                robot_collisions=self.robot_collisions, robot_contacts=self.robot_contacts,
                team_covered_m2=team["covered_m2"] if team else None,
                team_coverage_fraction=team["fraction"] if team else None,
                overlap_m2=team["overlap_m2"] if team else None)
        return self._truth

    def tick_messages(self) -> list[LaserScan | Odometry | TruthState]:
        """What the service publishes for the current tick, in order: scan, odometry, truth."""
        return [self.scan_message(), self.odometry_message(), self.truth_message()]

    @property
    def camera_blackout(self) -> bool:
        """Whether a scenario camera blackout is active now."""
        return self.scenario.blackout_at(self.sim_time_s)

    def camera_images(self) -> list[np.ndarray]:
        """The rig's images at the current tick: one ``(h, w, 3)`` uint8 BGR array per camera."""
        if self.camera_blackout:
            return self.cameras.black()
        x, y, yaw = self.physics.pose
        return self.cameras.render(x, y, yaw, rng=self._rng(_STREAM_CAMERA))

    def camera_frames(self) -> CameraFrames:
        """The ``CameraFrames`` of the current tick, with intrinsics and extrinsics."""
        if self._frames is None:
            self._frames = self.cameras.frames_message(self.tick, self.camera_images(), stamp_ns=self.stamp_ns,
                                                       blackout=self.camera_blackout)
        return self._frames
