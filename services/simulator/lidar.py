"""The 2-D lidar: ray casts in the physics space, then range noise, limits and beam dropout.

A 360-degree lidar's beam ``i`` points at ``yaw + i * 2*pi / beam_count`` (counter-clockwise from the
robot's x axis); a narrower one (``fov_rad`` < 2 pi) spans ``yaw - fov/2 .. yaw + fov/2`` with both
edges included (``schemas.rig``). Every beam starts at the robot centre.
A beam with no return within ``range_max_m`` reads ``range_max_m``; a
dropped-out beam, or one closer than ``range_min_m``, reads 0.0 (the ``LaserScan`` convention).
Lidar-invisible obstacles are filtered out of the ray casts by shape category.
Pure: the caller passes the random generator.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk

from schemas.simulator import LaserScan
from services.simulator.config import LidarConfig
from services.simulator.physics import LIDAR_FILTER
from worlds.maps import FloatArray
from worlds.raycast import RayCaster


class Lidar:
    """A lidar of ``config.beam_count`` beams over ``config.fov_rad``.

    Args:
        config: Field of view, beam count, range limits, noise and dropout.
        shape_filter: What the beams meet (a fleet's robot: its own group skipped, the other robots met).
    """

    def __init__(self, config: LidarConfig, *, shape_filter: pymunk.ShapeFilter = LIDAR_FILTER):
        self.config = config
        self.shape_filter = shape_filter
        self.full_circle = config.fov_rad >= 2.0 * math.pi - 1e-9
        if self.full_circle:
            self.angle_min_rad = 0.0
            self.angle_increment_rad = 2.0 * math.pi / config.beam_count
        else:
            self.angle_min_rad = -config.fov_rad / 2.0
            self.angle_increment_rad = config.fov_rad / (config.beam_count - 1)
        self.angles_rad = self.angle_min_rad + np.arange(config.beam_count) * self.angle_increment_rad
        self._casters: dict[int, RayCaster] = {}

    @property
    def full_circle_beams(self) -> int:
        """Beams a 360-degree lidar of the same spacing has: what scans from a point see when the robot turns."""
        return self.config.beam_count if self.full_circle else max(3, round(2.0 * math.pi / self.angle_increment_rad))

    def true_ranges(self, space: pymunk.Space, x_m: float, y_m: float, yaw_rad: float) -> FloatArray:
        """Exact distance to the first lidar-visible shape per beam, ``inf`` when none within range.

        Returns:
            Shape (beam_count,), metres.
        """
        rmax = self.config.range_max_m
        angles = self.angles_rad + yaw_rad
        ex = (x_m + rmax * np.cos(angles)).tolist()
        ey = (y_m + rmax * np.sin(angles)).tolist()
        n = len(ex)
        caster = self._casters.get(id(space))
        if caster is None or caster.space is not space:
            caster = self._casters[id(space)] = RayCaster(space, self.shape_filter)
        alpha, _, _, _ = caster.cast([x_m] * n, [y_m] * n, ex, ey)
        return alpha * rmax

    def measure(self, true_ranges: FloatArray, rng: np.random.Generator, *,
                dropout_fraction: float | None = None) -> np.ndarray:
        """Noisy float32 readings from exact ranges (see the module docstring for the conventions).

        Args:
            true_ranges: Shape (beam_count,), metres, ``inf`` for no return.
            rng: Random generator (noise, then dropout draws).
            dropout_fraction: Override of the configured dropout share (scenario faults).

        Returns:
            Shape (beam_count,), float32, metres.
        """
        cfg = self.config
        n = true_ranges.shape[0]
        noise = rng.normal(0.0, cfg.noise_std_m, n) if cfg.noise_std_m > 0 else np.zeros(n)
        hit = np.isfinite(true_ranges)
        ranges = np.where(hit, true_ranges + noise, cfg.range_max_m)
        ranges = np.minimum(ranges, cfg.range_max_m)
        ranges = np.where(ranges < cfg.range_min_m, 0.0, ranges)
        fraction = cfg.dropout_fraction if dropout_fraction is None else dropout_fraction
        if fraction > 0:
            ranges = np.where(rng.random(n) < fraction, 0.0, ranges)
        return ranges.astype(np.float32)

    def message(self, tick: int, ranges: np.ndarray, *, stamp_ns: int) -> LaserScan:
        """The ``LaserScan`` of float32 ``ranges`` (shape (beam_count,))."""
        cfg = self.config
        return LaserScan(stamp_ns=stamp_ns, tick=tick, angle_min_rad=self.angle_min_rad,
                         angle_increment_rad=self.angle_increment_rad, range_min_m=cfg.range_min_m,
                         range_max_m=cfg.range_max_m, beam_count=cfg.beam_count,
                         ranges_m=np.ascontiguousarray(ranges, dtype="<f4").tobytes())
