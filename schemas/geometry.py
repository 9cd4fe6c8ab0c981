"""Shared geometry of the robot's action model: angle wrapping and yaw sectors.

One implementation for every service and tool. Pure: stdlib only.

The action model (``ARCHITECTURE.md``): ``n`` yaw sectors plus STAY (action ``n``). Sector ``k``
covers yaw ``[k, k+1) * 2*pi/n`` in the frame of the angles given; its centre line points at
``(k + 0.5) * 2*pi/n``. Angles on a sector boundary (within ``SECTOR_TOLERANCE_RAD``) belong to the
sector that starts there, so ``sector_of(sector_start(k), n) == k`` despite rounding.
"""

from __future__ import annotations

import math

TWO_PI = 2.0 * math.pi
SECTOR_TOLERANCE_RAD = 1e-9
"""Angles this close below a sector boundary count as on it (rounding in ``k * 2*pi/n``)."""


def wrap_angle(angle_rad: float) -> float:
    """The same direction in ``(-pi, pi]``, radians.

    Examples:
        >>> round(wrap_angle(3 * math.pi / 2), 6)
        -1.570796
        >>> wrap_angle(-math.pi) == math.pi
        True
    """
    r = math.remainder(angle_rad, TWO_PI)
    return math.pi if r <= -math.pi else r


def sector_width(sector_count: int) -> float:
    """Width ``2*pi/n`` of one sector, radians."""
    return TWO_PI / sector_count


def sector_of(angle_rad: float, sector_count: int) -> int:
    """The sector ``k`` whose yaw range ``[k, k+1) * 2*pi/n`` holds ``angle_rad``.

    Examples:
        >>> sector_of(0.0, 12), sector_of(-0.01, 12), sector_of(math.pi / 6, 12)
        (0, 11, 1)
    """
    width = TWO_PI / sector_count
    return int(math.floor((angle_rad % TWO_PI + SECTOR_TOLERANCE_RAD) / width)) % sector_count


def sector_toward(dx_m: float, dy_m: float, sector_count: int) -> int:
    """The sector holding the bearing of the vector ``(dx_m, dy_m)``."""
    return sector_of(math.atan2(dy_m, dx_m), sector_count)


def sector_mid(sector: int, sector_count: int) -> float:
    """Mid-angle ``(k + 0.5) * 2*pi/n`` of sector ``k``, radians."""
    return (sector + 0.5) * TWO_PI / sector_count


def sector_start(sector: int, sector_count: int) -> float:
    """First angle ``k * 2*pi/n`` of sector ``k``, radians."""
    return sector * TWO_PI / sector_count


def reverse_action(action: int, sector_count: int) -> int:
    """The sector holding the mid-angle of ``action`` plus pi; STAY (``action >= n``) maps to itself.

    Examples:
        >>> reverse_action(0, 12), reverse_action(7, 12), reverse_action(12, 12)
        (6, 1, 12)
    """
    if action >= sector_count:
        return action
    return int(math.floor(action + 0.5 + sector_count / 2.0)) % sector_count


def sector_step(x_m: float, y_m: float, sector: int, sector_count: int, step_m: float) -> tuple[float, float]:
    """The point ``step_m`` along the centre line of ``sector`` from ``(x_m, y_m)``; STAY stays."""
    if sector >= sector_count:
        return x_m, y_m
    yaw = sector_mid(sector, sector_count)
    return x_m + step_m * math.cos(yaw), y_m + step_m * math.sin(yaw)
