"""The belief adds places and sector evidence only where the lidar looked (a rig's field of view)."""

import math
import struct

import numpy as np
import pytest

from schemas.base import Pose2D
from schemas.geometry import sector_mid
from schemas.perception import Observation
from schemas.simulator import LaserScan
from services.belief.config import BeliefConfig
from services.belief.core import initial_belief, step
from services.belief.sweep import looked_sectors


def _fan(fov_deg: float, beams: int, range_m: float = 3.0) -> LaserScan:
    if fov_deg >= 360:
        angle_min, increment = 0.0, 2 * math.pi / beams
    else:
        angle_min, increment = -math.radians(fov_deg) / 2, math.radians(fov_deg) / (beams - 1)
    return LaserScan(tick=0, angle_min_rad=angle_min, angle_increment_rad=increment, range_min_m=0.12,
                     range_max_m=12.0, beam_count=beams, ranges_m=struct.pack(f"<{beams}f", *[range_m] * beams))


def test_a_full_turn_or_no_sweep_looks_everywhere():
    assert looked_sectors(_fan(360, 360), 0.7, 12).all()
    assert looked_sectors(None, 0.0, 12).all()


@pytest.mark.parametrize("yaw", [0.0, 0.3, math.pi / 2, -2.5])
def test_a_270_degree_fan_looks_into_the_sectors_it_covers_whole(yaw):
    looked = looked_sectors(_fan(270, 271), yaw, 12)
    assert 8 <= looked.sum() <= 9
    width = math.radians(30)
    for k in range(12):
        # The sector's edges, relative to the heading, both within the fan (half a beam spacing of slack).
        lo = math.remainder(k * width - yaw, 2 * math.pi)
        hi = lo + width
        inside = lo >= -math.radians(135.5) - 1e-9 and hi <= math.radians(135.5) + 1e-9
        assert looked[k] == inside, k


def test_a_narrow_fan_looks_into_few_sectors():
    looked = looked_sectors(_fan(90, 91), 0.0, 12)
    assert looked.tolist() == [True, False, False, False, False, False, False, False, False, False, False, True]


def _first_step(scan: LaserScan):
    config = BeliefConfig()
    obs = Observation(step=0, view_id=0, match_score=1.0, is_new_view=True, view_count=1, sector_free_m=[3.0] * 12,
                      odom=Pose2D(x_m=0.0, y_m=0.0, yaw_rad=0.0), tick=0, scan=scan)
    belief, _ = step(initial_belief(config), obs, config)
    return belief, config


def test_no_hypothetical_place_and_no_transition_behind_a_fan_lidar():
    belief, config = _first_step(_fan(270, 271))
    places = belief.places
    xy = places.xy[1:]
    far = np.hypot(xy[:, 0], xy[:, 1]) > 0.5
    bearings = np.degrees(np.arctan2(xy[far, 1], xy[far, 0]))
    assert far.sum() > 10 and np.abs(bearings).max() < 140.0, "nothing was added where the lidar did not look"
    looked = looked_sectors(_fan(270, 271), 0.0, 12)
    for k in np.flatnonzero(~looked):
        assert places.row(0, int(k)) == (), f"evidence (a predicted or blocked move) in unseen sector {k}"
        mid = sector_mid(int(k), 12)
        ahead = np.array([math.cos(mid), math.sin(mid)]) * config.body.step_m
        assert not places.near(float(ahead[0]), float(ahead[1]), 0.2), f"a place in unseen sector {k}"


def test_a_full_lidar_grows_places_all_around():
    belief, _ = _first_step(_fan(360, 360))
    xy = belief.places.xy[1:]
    bearings = np.degrees(np.arctan2(xy[:, 1], xy[:, 0]))
    assert np.abs(bearings).max() > 165.0


def test_a_fan_is_held_to_its_own_kidnap_threshold():
    from services.belief.relocalise import Fit, is_kidnapped

    config = BeliefConfig()
    assert config.kidnap_fan_fit_threshold < config.kidnap_fit_threshold
    between = (config.kidnap_fan_fit_threshold + config.kidnap_fit_threshold) / 2
    assert is_kidnapped(Fit(0.0, 0.0, 0.0, between, 1.0, 100), config)
    assert not is_kidnapped(Fit(0.0, 0.0, 0.0, between, 1.0, 100, fan=True), config)
    assert is_kidnapped(Fit(0.0, 0.0, 0.0, config.kidnap_fan_fit_threshold - 0.05, 1.0, 100, fan=True), config)


def test_a_fit_knows_whether_its_sweep_was_a_fan():
    from services.belief.relocalise import GridFit, scan_fit
    from services.belief.visibility import integrate_observation

    config = BeliefConfig()
    full = _fan(360, 360)
    obs = Observation(step=0, view_id=0, match_score=1.0, is_new_view=True, view_count=1, sector_free_m=[3.0] * 12,
                      odom=Pose2D(x_m=0.0, y_m=0.0, yaw_rad=0.0), tick=0, scan=full)
    grid = integrate_observation(None, obs, 0.0, 0.0, 0.0, config)
    assert grid is not None
    gf = GridFit(grid)
    assert not scan_fit(gf, full, 0.0, 0.0, 0.0, config).fan
    assert scan_fit(gf, _fan(270, 271), 0.0, 0.0, 0.0, config).fan
