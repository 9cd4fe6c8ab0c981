"""Wheel odometry: integrates what the wheels did, with noise and drift, in the odom frame.

The odom frame starts at ``(0, 0, 0)`` where the robot starts. Because it integrates the wheels,
it keeps moving when the robot pushes against an obstacle (wheel slip) and it drifts with the
configured scale error and heading biases. Pure: the caller passes the random generator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from schemas.geometry import wrap_angle
from schemas.simulator import Odometry
from services.simulator.config import OdometryConfig


@dataclass
class OdometryState:
    """Odom-frame pose (m, rad) and the last measured speeds (m/s, rad/s)."""

    x_m: float = 0.0
    y_m: float = 0.0
    yaw_rad: float = 0.0
    v_mps: float = 0.0
    w_radps: float = 0.0


class WheelOdometry:
    """Integrates wheel motion into an odom-frame pose.

    Args:
        config: Noise and drift parameters.
    """

    def __init__(self, config: OdometryConfig):
        self.config = config
        self.state = OdometryState()

    def update(self, wheel_distance_m: float, wheel_turn_rad: float, dt_s: float,
               rng: np.random.Generator) -> None:
        """Integrate one control tick of wheel motion (midpoint rule).

        Args:
            wheel_distance_m: Signed distance the wheels rolled, m.
            wheel_turn_rad: Heading change the wheels commanded, rad.
            dt_s: Tick duration, s.
            rng: Generator for this tick's noise (two normal draws).
        """
        cfg = self.config
        n_v, n_w = rng.normal(0.0, 1.0, 2)
        distance = wheel_distance_m * (1.0 + cfg.scale_error + cfg.v_noise_frac * n_v)
        turn = (wheel_turn_rad * (1.0 + cfg.w_noise_frac * n_w) + cfg.yaw_bias_radps * dt_s
                + cfg.yaw_bias_rad_per_m * abs(wheel_distance_m))
        s = self.state
        mid = s.yaw_rad + 0.5 * turn
        s.x_m += distance * math.cos(mid)
        s.y_m += distance * math.sin(mid)
        s.yaw_rad = wrap_angle(s.yaw_rad + turn)
        s.v_mps = distance / dt_s
        s.w_radps = turn / dt_s

    def carry(self, dx_m: float, dy_m: float, dyaw_rad: float) -> None:
        """Apply a rigid displacement given in the robot frame before it (teleport with odometry)."""
        s = self.state
        c, sn = math.cos(s.yaw_rad), math.sin(s.yaw_rad)
        s.x_m += c * dx_m - sn * dy_m
        s.y_m += sn * dx_m + c * dy_m
        s.yaw_rad = wrap_angle(s.yaw_rad + dyaw_rad)

    def message(self, tick: int, *, stamp_ns: int) -> Odometry:
        """The ``Odometry`` message of the current state."""
        s = self.state
        return Odometry(stamp_ns=stamp_ns, tick=tick, odom_x_m=s.x_m, odom_y_m=s.y_m, odom_yaw_rad=s.yaw_rad,
                        v_mps=s.v_mps, w_radps=s.w_radps)
