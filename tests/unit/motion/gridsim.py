"""A tiny kinematic simulator for the motion tests: occupancy grid, ray-marched lidar, unicycle.

Not the real simulator (``services/simulator``): just enough physics to drive the controller core
tick by tick. The grid's row index grows with y (not image orientation). The odom frame is the world
frame rotated by ``odom_yaw_offset_rad`` about the start (a pure heading offset, no random drift).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from schemas.geometry import wrap_angle
from schemas.planner import MoveTo
from schemas.simulator import LaserScan, Odometry
from services.motion import controller
from services.motion.config import ControllerConfig

RES = 0.05
RADIUS = 0.22


@dataclass
class GridWorld:
    """Solid cells of a rectangle, origin at (0, 0), ``RES`` metres per cell."""

    solid: np.ndarray

    @classmethod
    def from_boxes(cls, size_x: float, size_y: float, boxes: list[tuple[float, float, float, float]],
                   border: bool = True) -> GridWorld:
        rows, cols = round(size_y / RES), round(size_x / RES)
        solid = np.zeros((rows, cols), dtype=bool)
        if border:
            solid[0, :] = solid[-1, :] = solid[:, 0] = solid[:, -1] = True
        for x0, y0, x1, y1 in boxes:
            rows_ = slice(max(0, math.floor(y0 / RES)), math.ceil(y1 / RES))
            solid[rows_, max(0, math.floor(x0 / RES)):math.ceil(x1 / RES)] = True
        return cls(solid)

    def __post_init__(self) -> None:
        self.clearance = ndimage.distance_transform_edt(~self.solid) * RES - RES / 2

    def is_solid(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        rows, cols = self.solid.shape
        i = np.floor(y / RES).astype(int)
        j = np.floor(x / RES).astype(int)
        outside = (i < 0) | (j < 0) | (i >= rows) | (j >= cols)
        return outside | self.solid[np.clip(i, 0, rows - 1), np.clip(j, 0, cols - 1)]

    def clearance_at(self, x: float, y: float) -> float:
        rows, cols = self.solid.shape
        i, j = math.floor(y / RES), math.floor(x / RES)
        if not (0 <= i < rows and 0 <= j < cols):
            return -1.0
        return float(self.clearance[i, j])


@dataclass
class KinematicSim:
    """Unicycle with acceleration limits; a tick that would overlap geometry is a contact (no motion)."""

    world: GridWorld
    x: float
    y: float
    yaw: float
    odom_yaw_offset_rad: float = 0.0
    beams: int = 360
    range_max: float = 6.0
    drop_every: int = 0
    tick: int = 0
    contacts: int = 0
    v: float = 0.0
    w: float = 0.0
    start: tuple[float, float, float] = field(init=False)

    def __post_init__(self) -> None:
        self.start = (self.x, self.y, self.yaw)
        self._t = np.arange(0.12, self.range_max, RES / 2)

    def scan(self) -> LaserScan:
        angles = self.yaw + 2 * math.pi * np.arange(self.beams) / self.beams
        xs = self.x + np.cos(angles)[:, None] * self._t[None, :]
        ys = self.y + np.sin(angles)[:, None] * self._t[None, :]
        hit = self.world.is_solid(xs, ys)
        first = np.argmax(hit, axis=1)
        ranges = np.where(hit.any(axis=1), self._t[first], self.range_max).astype(np.float32)
        if self.drop_every:
            ranges[:: self.drop_every] = 0.0
        return LaserScan(stamp_ns=self.tick * 100_000_000, tick=self.tick, angle_min_rad=0.0,
                         angle_increment_rad=2 * math.pi / self.beams, range_min_m=0.12, range_max_m=self.range_max,
                         beam_count=self.beams, ranges_m=struct.pack(f"<{self.beams}f", *ranges.tolist()))

    def odometry(self) -> Odometry:
        sx, sy, _ = self.start
        c, s = math.cos(self.odom_yaw_offset_rad), math.sin(self.odom_yaw_offset_rad)
        dx, dy = self.x - sx, self.y - sy
        return Odometry(stamp_ns=self.tick * 100_000_000, tick=self.tick, odom_x_m=c * dx - s * dy,
                        odom_y_m=s * dx + c * dy,
                        odom_yaw_rad=wrap_angle(self.yaw + self.odom_yaw_offset_rad),
                        v_mps=self.v, w_radps=self.w)

    def step(self, v: float, w: float, dt: float = 0.1, substeps: int = 10) -> None:
        h = dt / substeps
        contact = False
        for _ in range(substeps):
            self.v += max(-1.0 * h, min(1.0 * h, v - self.v))
            self.w += max(-6.0 * h, min(6.0 * h, w - self.w))
            nx = self.x + self.v * math.cos(self.yaw + 0.5 * self.w * h) * h
            ny = self.y + self.v * math.sin(self.yaw + 0.5 * self.w * h) * h
            if self.world.clearance_at(nx, ny) < RADIUS:
                contact = True
                self.v = 0.0
            else:
                self.x, self.y = nx, ny
            self.yaw += self.w * h
        self.contacts += contact
        self.tick += 1


@dataclass
class Run:
    result: object
    infos: list
    twists: list
    min_clearance: float


def drive(sim: KinematicSim, move: MoveTo, config: ControllerConfig | None = None, max_ticks: int = 1500,
          state: controller.MotionState | None = None) -> Run:
    """Run one goal to its end through the pure core; returns the result and the trace."""
    config = config or ControllerConfig()
    state, _ = controller.start_goal(state or controller.initial_state(), move, sim.odometry(), config=config)
    infos, twists = [], []
    min_clear = math.inf
    for _ in range(max_ticks):
        out = controller.step(state, sim.scan(), sim.odometry(), config=config)
        infos.append(out.info)
        twists.append(out.twist)
        state = out.state
        if out.result is not None:
            return Run(out.result, infos, twists, min_clear)
        sim.step(out.twist.v_mps, out.twist.w_radps)
        min_clear = min(min_clear, sim.world.clearance_at(sim.x, sim.y))
    return Run(None, infos, twists, min_clear)
