"""The drive's stand-in for motion: a move ends within the goal's tolerance, as the controller's does."""

import numpy as np

from benchmarks.drive import ExploreDrive
from worlds.maps import world_from_grid


def _room() -> ExploreDrive:
    """A 4 m x 3 m room with walls one cell thick; the robot starts in the middle."""
    solid = np.zeros((60, 80), dtype=bool)
    solid[0, :] = solid[-1, :] = solid[:, 0] = solid[:, -1] = True
    world = world_from_grid(solid, starts=((2.0, 1.5, 0.0),))
    return ExploreDrive(world, seed=0)


def test_a_point_closer_to_a_wall_than_the_body_is_reached_within_the_tolerance():
    drive = _room()
    # 0.1 m from the east wall's face, the body (0.22 m) does not fit there; 0.15 m of tolerance reaches it
    wall_x = 4.0 - 0.05
    goal = (wall_x - 0.1, 1.5)
    stop = drive._reach((2.0, 1.5), goal, 0.15)
    assert stop is not None and abs(stop[0] - goal[0]) <= 0.15 + 1e-9
    assert drive.world.clearance_m(*stop) >= drive.body.radius_m
    assert drive._reach((2.0, 1.5), goal, 0.0) is None, "without a tolerance the point itself must fit"


def test_a_point_beyond_the_tolerance_from_where_the_body_fits_is_blocked():
    drive = _room()
    assert drive._reach((2.0, 1.5), (3.98, 1.5), 0.05) is None
    assert drive._reach((2.0, 1.5), (3.0, 1.0), 0.15) == (3.0, 1.0), "a free point is reached as it is"
