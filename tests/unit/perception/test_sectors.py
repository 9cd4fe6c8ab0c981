import math

import numpy as np
import pytest

from schemas.robot import RobotBody
from services.perception.config import SectorConfig
from services.perception.errors import ScanError
from services.perception.sectors import scan_sector_distances, sector_free_distances

from .conftest import make_scan


def _config(*, sector_count=12, robot_radius_m=0.22, **rest):
    return SectorConfig(body=RobotBody(sector_count=sector_count, radius_m=robot_radius_m), **rest)


def _free(ranges, *, yaw=0.0, **cfg):
    r = np.asarray(ranges, float)
    return sector_free_distances(r, angle_min_rad=0.0, angle_increment_rad=2 * math.pi / r.size, range_min_m=0.12,
                                 range_max_m=12.0, odom_yaw_rad=yaw, config=_config(**cfg))


def _wall_x(x_wall: float, n: int = 3600) -> np.ndarray:
    """Ranges of a robot at the origin facing an infinite wall x = x_wall (no return elsewhere)."""
    a = np.arange(n) * 2 * math.pi / n
    with np.errstate(divide="ignore"):
        r = np.where(np.cos(a) > 1e-9, x_wall / np.cos(a), np.inf)
    return np.minimum(r, 12.0)


def test_circle_gives_its_radius_everywhere():
    d = _free(np.full(360, 2.0))
    assert d.shape == (12,)
    assert np.all((d > 1.98) & (d <= 2.0))


def test_wall_matches_the_hand_computed_corridor_distance():
    # Sector 0 centre line at 15 deg; wall x = 1. Corridor points (1, y) with |lateral| < 0.22:
    # y in ((sin15 - 0.22)/cos15, ...); the nearest along the line is cos15 + y_min * sin15.
    c, s = math.cos(math.radians(15)), math.sin(math.radians(15))
    y_min = (s - 0.22) / c
    expected = c + y_min * s
    d = _free(_wall_x(1.0), percentile=0.0)
    assert d[0] == pytest.approx(expected, abs=0.005)
    # Sector 11 (345 deg) is the mirror image; sector 6 (195 deg) looks away from the wall.
    assert d[11] == pytest.approx(expected, abs=0.005)
    assert d[6] == pytest.approx(12.0)


def test_robot_width_corridor():
    # A single point 1 m ahead along sector 0's centre line, offset sideways.
    centre = math.radians(15)
    for lateral, blocked in ((0.15, True), (0.30, False)):
        r = np.full(3600, 12.0)
        along = 1.0
        angle = centre + math.atan2(lateral, along)
        r[round(angle / (2 * math.pi / 3600))] = math.hypot(along, lateral)
        d = _free(r, percentile=0.0)
        assert bool(d[0] < 1.1) == blocked


def test_thin_pole_shortens_the_sector_despite_the_percentile():
    r = np.full(360, 5.0)
    r[15] = 1.5  # one beam at 15 deg, the centre of sector 0
    d = _free(r)
    assert d[0] < 2.0
    assert d[1] > 4.9


def test_dropped_beams_are_ignored_and_no_return_is_range_max():
    r = np.full(360, 3.0)
    r[::2] = 0.0
    r[100:110] = 0.05  # below range_min: dropped too
    assert np.all(_free(r) > 2.9)
    assert np.all(_free(np.full(360, np.inf)) == 12.0)
    assert np.all(_free(np.full(360, 0.0)) == 12.0)


def test_sectors_are_in_the_odometry_frame():
    r = np.full(360, 6.0)
    r[0:4] = 1.0  # obstacle straight ahead of the robot (robot frame)
    base = _free(r)
    turned = _free(r, yaw=math.pi / 2)  # robot faces odom +y: sector 3
    assert base[0] < 1.5 and turned[3] < 1.5 and turned[0] > 5


def test_scan_message_and_errors():
    scan = make_scan(np.full(360, 2.0))
    assert scan.beam_count == 360
    d = scan_sector_distances(scan, odom_yaw_rad=0.0, config=_config(sector_count=8))
    assert d.shape == (8,)
    with pytest.raises(ScanError):
        sector_free_distances(np.zeros(0), angle_min_rad=0.0, angle_increment_rad=0.1, range_min_m=0.1,
                              range_max_m=12.0, odom_yaw_rad=0.0, config=SectorConfig())
