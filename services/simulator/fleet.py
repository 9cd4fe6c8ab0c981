"""Several robots in one world: one physics space, one clock, each robot's sensors and truth of its own.

A ``Fleet`` holds one ``Simulator`` per robot, all joined to the first one's pymunk space
(``Simulator(shared=..., group=k)``): each robot is a disc the other robots' lidars see and their
bodies meet (``services.simulator.physics``). Every robot keeps its own lidar, cameras, odometry,
coverage, interventions and counters, so each robot's messages are exactly what a simulator of its
own would send, with the other robots in its world.

The clock (lockstep) is shared: tick ``k`` becomes ``k + 1`` once every robot that holds the clock
has sent its command for tick ``k`` (``submit``), and at least one robot has: then every robot steps
once, in the fleet's order (robot 0 first). A robot holds the clock until it is *parked*: its
exploration is over (its planner said done, or its mission is STOP). While a robot thinks (no
command for the tick yet) the whole world waits, as one robot's world does, so what is decided
never depends on how fast a process is: same seed, same run. A parked robot stands still (zero
command), no longer holds the others up and is not carried back for standing still (the
intervention rule is about robots that should move); a new mission un-parks it.

Team coverage: the union over robots of the reachable cells some robot's lidar has seen, and the
*overlap* (cells seen by two robots or more), kept incrementally from each robot's new cells
(``Coverage.on_new``) and given to every robot's ``TruthState``. Cameras see the other robots as
discs of their radius (an obstacle polygon per other robot, placed where it is at the look).
Pure: no bus, clock, files or global RNG.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from schemas.simulator import CameraFrames
from services.simulator.config import SimulatorConfig, member_config
from services.simulator.core import Simulator
from services.simulator.errors import PoseError, SimulatorError
from worlds.maps import Pose, World, default_start, load_world

ROBOT_COLOUR_BGR = (40, 40, 40)
"""How a robot looks in the other robots' cameras."""
_DISC_SIDES = 16


@dataclass(frozen=True, slots=True)
class FleetMember:
    """One robot of a fleet: its id, its configuration (rig, body, seed) and its true start pose."""

    robot_id: str
    config: SimulatorConfig
    start: Pose


def disc_polygon(x_m: float, y_m: float, radius_m: float, sides: int = _DISC_SIDES) -> np.ndarray:
    """A regular polygon around a disc (its circumscribed polygon), shape (sides, 2), m."""
    a = np.arange(sides) * (2.0 * math.pi / sides)
    r = radius_m / math.cos(math.pi / sides)
    return np.stack([x_m + r * np.cos(a), y_m + r * np.sin(a)], axis=1)


class Fleet:
    """K robots in one world, stepped together.

    Args:
        world: The loaded world.
        members: The robots, in stepping order (at least one; ids distinct; starts at least two radii apart).
        seed: The world's seed; robot ``k``'s sensor noise uses ``seed + 1000 * k`` (robot 0: ``seed``).

    Raises:
        PoseError: a start is not free, or two robots would overlap.
        ValueError: no robot, or a robot id twice.
    """

    def __init__(self, world: World, members: Sequence[FleetMember], *, seed: int):
        if not members:
            raise ValueError("a fleet needs at least one robot")
        ids = [m.robot_id for m in members]
        if len(set(ids)) != len(ids):
            raise ValueError(f"robot ids must differ: {ids}")
        for i, a in enumerate(members):
            for b in members[i + 1:]:
                gap = math.hypot(a.start[0] - b.start[0], a.start[1] - b.start[1])
                if gap < a.config.body.radius_m + b.config.body.radius_m:
                    raise PoseError(f"robots {a.robot_id} and {b.robot_id} would start {gap:.2f} m apart: "
                                    "closer than their radii")
        self.world = world
        self.ids = ids
        self.sims: dict[str, Simulator] = {}
        first: Simulator | None = None
        for k, m in enumerate(members):
            sim = Simulator(world, m.config, start=m.start, seed=seed + 1000 * k, shared=first, group=k + 1)
            first = first or sim
            self.sims[m.robot_id] = sim
        for sim in self.sims.values():  # each sensed the robots made before it only
            sim.sensors_changed()
        self.tick = 0
        self.parked: set[str] = set()
        self._commands: dict[str, tuple[float, float]] = {}
        first_cov = next(iter(self.sims.values())).coverage
        self._count = np.zeros(world.shape, dtype=np.uint8) if first_cov is not None else None
        self._team_cells = 0
        self._overlap_cells = 0
        self._area_m2 = first_cov.reachable_m2 if first_cov is not None else 0.0
        for sim in self.sims.values():
            if sim.coverage is not None and self._count is not None:
                self._absorb(0, 0, (sim.coverage.seen != 0) & sim.coverage.reach.area)
                sim.coverage.on_new = self._absorb
        self._publish_team()

    @classmethod
    def from_config(cls, config: SimulatorConfig) -> Fleet:
        """The fleet of ``config.fleet`` in ``config``'s world (``map_path`` else ``world``).

        Raises:
            SimulatorError: a scenario was given (scenarios move one robot's world), or no robot.
            PoseError: a start is not free or two robots would overlap.
        """
        if config.scenario:
            raise SimulatorError("a scenario is for one robot: a fleet runs in the plain world")
        if not config.fleet:
            raise SimulatorError("the fleet has no robot")
        world = load_world(config.map_path or config.world)
        members = []
        for robot in config.fleet:
            start = robot.start
            if start is None:
                start = world.starts[robot.start_index % len(world.starts)] if world.starts else default_start(world)
            members.append(FleetMember(robot.robot_id, member_config(config, robot),
                                       (float(start[0]), float(start[1]), float(start[2]))))
        return cls(world, members, seed=config.seed)

    # --- team coverage ------------------------------------------------------------------------

    def _absorb(self, r0: int, c0: int, new: np.ndarray) -> None:
        """Count one robot's newly seen reachable cells into the team's union and overlap."""
        count = self._count
        if count is None or not new.any():
            return
        h, w = new.shape
        window = count[r0:r0 + h, c0:c0 + w]
        before = window[new]
        self._team_cells += int(np.count_nonzero(before == 0))
        self._overlap_cells += int(np.count_nonzero(before == 1))
        window[new] = np.minimum(before.astype(np.uint16) + 1, 255).astype(np.uint8)

    def _publish_team(self) -> None:
        res2 = self.world.resolution_m ** 2
        team = {"covered_m2": self._team_cells * res2, "overlap_m2": self._overlap_cells * res2,
                "fraction": min(1.0, self._team_cells * res2 / self._area_m2) if self._area_m2 > 0 else 0.0}
        for sim in self.sims.values():
            sim.set_team(team)

    @property
    def team_covered_m2(self) -> float:
        """Reachable area some robot has seen, m²."""
        return self._team_cells * self.world.resolution_m ** 2

    @property
    def overlap_m2(self) -> float:
        """Reachable area two robots or more have seen, m²."""
        return self._overlap_cells * self.world.resolution_m ** 2

    # --- the clock ----------------------------------------------------------------------------

    def holding(self) -> list[str]:
        """The robots the next tick waits for (not parked, no command for this tick yet)."""
        return [r for r in self.ids if r not in self.parked and r not in self._commands]

    def submit(self, robot_id: str, tick: int, v_mps: float, w_radps: float) -> bool:
        """Robot ``robot_id``'s command for ``tick``; True if the world stepped (tick + 1).

        A command for another tick than the current one is ignored (a resent ``Twist``: harmless).
        A parked robot that sends a command holds the clock again until it is parked again.
        """
        if tick != self.tick or robot_id not in self.sims:
            return False
        self._commands[robot_id] = (v_mps, w_radps)
        return self._maybe_step()

    def park(self, robot_id: str) -> bool:
        """Robot ``robot_id`` no longer holds the clock (its exploration is over); True if the world stepped."""
        if robot_id not in self.sims or robot_id in self.parked:
            return False
        self.parked.add(robot_id)
        return self._maybe_step()

    def unpark(self, robot_id: str) -> None:
        """Robot ``robot_id`` holds the clock again (a new mission); its progress is watched from now."""
        if robot_id in self.parked:
            self.parked.discard(robot_id)
            self.sims[robot_id].hold_progress()

    def _maybe_step(self) -> bool:
        if not self._commands or self.holding():
            return False
        commands, self._commands = self._commands, {}
        for rid in self.ids:
            v, w = commands.get(rid, (0.0, 0.0))
            sim = self.sims[rid]
            if rid in self.parked:
                sim.hold_progress()  # a robot that is done stands still: nobody carries it back for that
            sim.step(v, w)
        self.tick += 1
        for sim in self.sims.values():  # what each robot senses now includes the others where they ended
            sim.sensors_changed()
        self._publish_team()
        return True

    # --- sensors ------------------------------------------------------------------------------

    def camera_frames(self, robot_id: str) -> CameraFrames:
        """Robot ``robot_id``'s camera frames, the other robots in view as discs where they stand now."""
        sim = self.sims[robot_id]
        for other_id, other in self.sims.items():
            if other_id == robot_id:
                continue
            x, y, _ = other.true_pose
            sim.cameras.set_obstacle(f"robot:{other_id}", disc_polygon(x, y, other.config.body.radius_m),
                                     ROBOT_COLOUR_BGR)
        sim.sensors_changed()
        return sim.camera_frames()

    def teleport(self, robot_id: str, x_m: float, y_m: float, yaw_rad: float, *, move_odometry: bool = False) -> None:
        """Carry one robot (``Simulator.teleport``); the others' sensors see it where it lands.

        Raises:
            PoseError: the pose is not free.
        """
        self.sims[robot_id].teleport(x_m, y_m, yaw_rad, move_odometry=move_odometry)
        for sim in self.sims.values():
            sim.sensors_changed()
        self._publish_team()

