"""Where the lidar looked: the action sectors a sweep covered, so that evidence comes only from there.

Pure: numpy only. A narrower lidar than 360 degrees (a rig's field of view, ``schemas.rig``) says
nothing about what lies behind it: perception's free distance of a sector it did not look into is
no evidence (no obstacle point fell in its corridor because no beam went there). The belief adds
hypothetical places and predicted (or blocked) transitions only along the sectors this module
says the sweep covered, computed from the scan itself (``angle_min_rad``, ``angle_increment_rad``,
``beam_count``), so a real robot's lidar needs no configuration.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from schemas.geometry import TWO_PI, sector_width
from schemas.simulator import LaserScan

BoolArray = npt.NDArray[np.bool_]


def looked_sectors(scan: LaserScan | None, yaw_rad: float, sector_count: int) -> BoolArray:
    """Which sectors of a frame the sweep covered whole.

    Sector ``k`` covers yaw ``[k, k+1) * 2*pi/n`` of the frame in which the robot's heading is
    ``yaw_rad``. The sweep covers the arc from its first beam to its last, half a beam spacing
    wider on each side; a sector counts only if it lies entirely inside (a sector the fan's edge
    cuts is unknown). A sweep of a full turn, or no sweep at all, covers every sector (without a
    sweep perception reports every sector blocked, and that is evidence of its own kind).

    Args:
        scan: The observation's sweep (None: no sweep).
        yaw_rad: Robot heading in the sectors' frame, radians.
        sector_count: Number of sectors n.

    Returns:
        Shape (n,) bool.

    Examples:
        >>> import math
        >>> scan = LaserScan(tick=0, angle_min_rad=-3 * math.pi / 4, angle_increment_rad=math.radians(1.0),
        ...                  range_min_m=0.1, range_max_m=12.0, beam_count=271, ranges_m=bytes(4 * 271))
        >>> looked_sectors(scan, 0.0, 12).tolist()
        [True, True, True, True, False, False, False, False, True, True, True, True]
    """
    if scan is None:
        return np.ones(sector_count, dtype=bool)
    increment = scan.angle_increment_rad
    span = (scan.beam_count - 1) * increment + increment
    if span >= TWO_PI - 1e-9:
        return np.ones(sector_count, dtype=bool)
    start = yaw_rad + scan.angle_min_rad - increment / 2.0
    width = sector_width(sector_count)
    rel = (np.arange(sector_count) * width - start) % TWO_PI
    return rel + width <= span + 1e-9

