"""Free distance per action sector from one 2-D lidar scan, with a robot-wide corridor check.

Pure: numpy only. Sector ``k`` of ``n`` covers yaw ``[k, k+1) * 2*pi/n`` in the odometry frame
(``ARCHITECTURE.md``); its direction is the centre line at yaw ``(k + 0.5) * 2*pi/n``. Beam ``i``
points at odometry-frame yaw ``odom_yaw + angle_min + i * increment``.

The free distance of a sector is how far the robot can go along the centre line before something
is in the way of its body: every lidar point in front of the robot (positive distance along the
line) whose lateral offset from the line is below the robot radius lies in the corridor the robot
would sweep; the free distance is a low percentile (``method="lower"``: an actual point, the
minimum while the corridor holds fewer than ``100/percentile + 1`` points) of those points'
distances along the line. A thin pole, which returns only a beam or two among few corridor
points, therefore still shortens the sector, while the one or two shortest of a crowded corridor
(noise on a near wall) are ignored. It is the distance to the obstacle, not to contact:
subtract the robot radius for clearance. This replaces the reference's sector *mean*, which let
the robot plan through poles and door frames.

Beam rules: a beam reading 0.0 or below ``range_min`` is dropped (ignored); NaN is dropped;
infinity or anything at or above ``range_max`` is a no-return: it blocks nothing. A sector whose
corridor holds no obstacle point is free to ``range_max``.

A lidar narrower than 360 degrees (a rig's field of view) sends no beam into some sectors: their
free distance here is ``range_max`` too, which means only that nothing was seen there. It is no
evidence, and the belief takes none from it (``services/belief/sweep.py`` reads from the scan which
sectors it covered); neighbouring sectors' corridor checks still use it.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from schemas.geometry import sector_width
from schemas.simulator import LaserScan
from services.perception.config import SectorConfig
from services.perception.errors import ScanError

F64Array = npt.NDArray[np.float64]



def scan_ranges(scan: LaserScan) -> F64Array:
    """The ranges of a ``LaserScan`` as a (beam_count,) float64 array, metres."""
    return np.frombuffer(scan.ranges_m, dtype="<f4").astype(np.float64)


def sector_free_distances(ranges_m: npt.ArrayLike, *, angle_min_rad: float, angle_increment_rad: float,
                          range_min_m: float, range_max_m: float, odom_yaw_rad: float,
                          config: SectorConfig) -> F64Array:
    """Free distance along each action sector's centre line.

    Args:
        ranges_m: Shape (N,) beam ranges, metres (robot frame; beam i at ``angle_min + i*increment``).
        angle_min_rad: Angle of beam 0 in the robot frame.
        angle_increment_rad: Angle between consecutive beams (> 0).
        range_min_m: Shorter readings are dropped beams.
        range_max_m: No-return reading; every distance is capped at it.
        odom_yaw_rad: Robot yaw in the odometry frame.
        config: Sector count, robot radius and percentile.

    Returns:
        Shape (sector_count,) free distances in ``[0, range_max_m]``, metres.

    Raises:
        ScanError: on an empty scan or a non-positive increment.

    Examples:
        >>> import numpy as np
        >>> from schemas.robot import RobotBody
        >>> from services.perception.config import SectorConfig
        >>> d = sector_free_distances(np.full(360, 2.0), angle_min_rad=0.0, angle_increment_rad=np.pi / 180,
        ...                           range_min_m=0.1, range_max_m=12.0, odom_yaw_rad=0.0,
        ...                           config=SectorConfig(body=RobotBody(sector_count=4)))
        >>> bool(np.all((d > 1.9) & (d <= 2.0)))
        True
    """
    r = np.asarray(ranges_m, dtype=np.float64).ravel()
    if r.size == 0:
        raise ScanError("the scan has no beam")
    if not angle_increment_rad > 0:
        raise ScanError(f"angle_increment_rad must be positive, got {angle_increment_rad}")
    angles = odom_yaw_rad + angle_min_rad + angle_increment_rad * np.arange(r.size)
    keep = ~np.isnan(r) & (r > 0.0) & (r >= range_min_m)
    r = np.minimum(r[keep], range_max_m)
    angles = angles[keep]
    n = config.body.sector_count
    out = np.full(n, range_max_m, dtype=np.float64)
    if r.size == 0:
        return out
    obstacle = r < range_max_m
    px, py = r[obstacle] * np.cos(angles[obstacle]), r[obstacle] * np.sin(angles[obstacle])
    centres = (np.arange(n) + 0.5) * sector_width(n)
    along = np.outer(px, np.cos(centres)) + np.outer(py, np.sin(centres))
    lateral = np.outer(py, np.cos(centres)) - np.outer(px, np.sin(centres))
    in_corridor = (along > 0.0) & (np.abs(lateral) < config.body.radius_m)
    for k in range(n):
        hits = along[in_corridor[:, k], k]
        if hits.size:
            out[k] = float(np.percentile(hits, config.percentile, method="lower"))
    return np.clip(out, 0.0, range_max_m)


def scan_sector_distances(scan: LaserScan, *, odom_yaw_rad: float, config: SectorConfig) -> F64Array:
    """``sector_free_distances`` of a ``LaserScan`` message (see there)."""
    return sector_free_distances(
        scan_ranges(scan), angle_min_rad=scan.angle_min_rad, angle_increment_rad=scan.angle_increment_rad,
        range_min_m=scan.range_min_m, range_max_m=scan.range_max_m, odom_yaw_rad=odom_yaw_rad, config=config,
    )
