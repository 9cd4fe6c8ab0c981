"""Frontier-exploration baseline (explore_lite-like), a planning strategy with its own lidar grid.

``grid``: the occupancy grid and its algorithms; ``strategy``: ``FrontierState`` (grid, blacklist,
current goal: the mutable state the adapter keeps and feeds with ``LaserScan`` + ``Odometry`` and
``MoveResult`` through ``FrontierState.observe_scan`` / ``fail``) and ``plan_frontier``.

- Grid: log-odds per cell (default 0.05 m), built with *raw wheel odometry*, drift included, as a
  lidar-only baseline without SLAM would be. Beams are ray-traced (cells crossed: miss, end cell:
  hit); a beam reading ``range_max`` or beyond ``max_range_m`` marks only free space.
- Frontiers: free cells with an unknown 4-neighbour, grouped by 8-connectivity; clusters smaller
  than ``min_frontier_size_m`` are ignored, and so are gaps between diverging beams
  (``significant_unknown``).
- Paths: one Dijkstra per decision (``scipy.sparse.csgraph``, 8-connected) from the robot over a
  coarser planning grid (``planning_resolution_m``, blocks of mapping cells), obstacles inflated by
  the robot radius; it gives the path length to every frontier cell at once. A frontier is approached
  from reachable cells within ``approach_m`` of it; one with none is ignored (it may become
  reachable later).
- Cost as in explore_lite: ``distance_weight * distance_m - size_weight * size_m`` (path cost
  from the robot to the nearest reachable cell of the frontier, metres weighted up within
  ``clearance_m`` of obstacles as a costmap's inflation does; size = cells x resolution);
  cheapest first. Target: the reachable cell nearest the frontier's centroid.
- Frame: waypoints are in the odom frame and ``MoveTo.believed_start`` is the odometry pose at the
  decision, so motion's believed-to-odom rotation is the identity and the move is pure odometry.
  (At the first observation the believed frame equals the odom frame.)
- Failure: a frontier whose move ends in anything but REACHED, that was pursued ``MAX_ATTEMPTS``
  decisions without getting closer, or that is still a frontier once the robot stands on its
  target is blacklisted (targets within ``blacklist_radius_m`` are skipped from then on).
- Stop rule: done when no reachable, non-blacklisted frontier of ``min_frontier_size_m`` is left.
"""

from services.planner.frontier.grid import OccupancyGrid
from services.planner.frontier.strategy import FrontierState, plan_frontier

__all__ = ["FrontierState", "OccupancyGrid", "plan_frontier"]
