"""The oracle's decision rule: greedy next-best-view on the true map, for a lower bound of exploration.

It knows the world, the robot's true pose and therefore exactly what the simulator's lidar has seen
(``observe`` fills each true pose's scan polygon as the simulator's coverage does, with the same
lidar model: ``worlds.visibility``). Candidates are the lattice of reachable centres the coverage
ceiling is computed from; each holds the polygon a scan from it would see. A decision:

1. path costs from the robot to every candidate: one Dijkstra on a 0.1 m grid of the cells the
   robot's centre can occupy (8-connected, no corner cutting), a step paying extra near walls
   (``clearance_weight`` at the robot's radius, nothing beyond ``clearance_m``), as a costmap's
   inflation would, so that paths keep to the middle of passages where motion drives well;
2. the *gain* of a candidate: the reachable area its polygon holds that no scan has seen yet, m²;
3. the target maximises ``gain / (cost + distance_offset_m)``: newly seen area per metre;
   candidates of less than ``min_gain_m2`` are ignored, and exploration is done when none is left,
   or once ``stop_share`` of the reachable area has been seen (past that the oracle would only
   chase scraps: on office_300_s1 it drove 87 m after 99 %; the lower bound is of d90/d95/d99).

Gains only shrink as the robot sees more, so the last computed gain of a candidate bounds its gain
now: candidates are examined by that bound, best first, and the search ends once the best exact
score beats every remaining bound (lazy greedy). A candidate the robot came within ``arrive_m``
of, or whose moves failed ``max_failures`` times, is not pursued again.

Pure: arrays in, decisions out (the oracle process in ``evaluation.oracle`` owns the bus).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from schemas.robot import RobotBody
from worlds.maps import FloatArray, World
from worlds.reachability import Reach, fitting_cells
from worlds.visibility import SHIFT, StaticScene, lattice, lattice_yaw, polygon_window, scan_polygon


@dataclass(frozen=True)
class NbvSettings:
    """Tuning of the rule (``evaluation.oracle.OracleConfig`` carries them).

    Attributes:
        spacing_m: Candidate lattice spacing (the coverage ceiling's).
        min_gain_m2: Candidates that would reveal less are ignored; none left: done.
        distance_offset_m: Added to the path cost in the score (a candidate next to the robot is not
            worth infinitely much).
        clearance_m: Steps pay extra closer than this to a wall.
        clearance_weight: Extra cost per metre at ``safety_m`` from a wall (0 at ``clearance_m``).
        safety_m: Motion's safety distance (robot radius + margin): no heading toward an obstacle closer
            than this is open, so a step closer to a wall pays ``tight_weight`` more per metre.
        tight_weight: That extra cost (narrow doors stay passable, only dear).
        arrive_m: Coming this close to a candidate uses it up.
        stop_share: Done once this share of the reachable area has been seen.
        max_failures: Failed moves toward a candidate before it is dropped.
        failure_radius_m: A failure counts for the candidates this close to the target too.
        radius_m: The robot's radius.
    """

    spacing_m: float = 0.5
    min_gain_m2: float = 0.1
    distance_offset_m: float = 1.0
    clearance_m: float = 0.6
    clearance_weight: float = 3.0
    safety_m: float = 0.27
    tight_weight: float = 6.0
    arrive_m: float = 0.25
    stop_share: float = 0.995
    max_failures: int = 2
    failure_radius_m: float = 1.0
    radius_m: float = RobotBody().radius_m


@dataclass(frozen=True)
class Target:
    """The chosen candidate and the way there.

    Attributes:
        index: Candidate index.
        xy_m: Candidate position, world frame.
        gain_m2: Reachable area it would reveal.
        cost_m: Clearance-weighted path cost.
        length_m: Path length.
        path_m: World points from the robot to the candidate (0.1 m grid cells).
        examined: Candidates whose gain was computed for this decision.
    """

    index: int
    xy_m: tuple[float, float]
    gain_m2: float
    cost_m: float
    length_m: float
    path_m: list[tuple[float, float]]
    examined: int


class ViewCandidates:
    """Where the oracle may look from, and what it would see there: the part that needs no start.

    A lattice over every cell where the robot's centre fits (``worlds.reachability.fitting_cells``),
    a block's point being one that keeps motion's safety distance from walls where the block has
    one, and each point's scan polygon; this is the expensive part (one ray-cast scan per point),
    done once per world.

    Args:
        world: The true map.
        settings: The rule's tuning (lattice spacing, robot radius).
        beam_count: Lidar beams.
        range_max_m: Lidar range.
    """

    def __init__(self, world: World, settings: NbvSettings, *, beam_count: int = 360, range_max_m: float = 12.0):
        self.world = world
        self.scene = StaticScene(world, beam_count=beam_count, range_max_m=range_max_m)
        fits = fitting_cells(world.solid, settings.radius_m, world.resolution_m)
        # a block's point keeps the safety distance from walls where it can: motion will not drive closer
        room = np.minimum(np.asarray(world.clearance) - world.resolution_m / 2, settings.safety_m + 0.05)
        self.points = lattice(fits, max(1, int(round(settings.spacing_m / world.resolution_m))),
                              prefer=np.round(room / world.resolution_m))
        increment = 2.0 * math.pi / beam_count
        self.xy_m = [world.cell_center(int(r), int(c)) for r, c in self.points]
        self.polygons = [self.scene.polygon(x, y, lattice_yaw(i, increment)) for i, (x, y) in enumerate(self.xy_m)]


def polygon_bound_m2(polygon: np.ndarray, resolution_m: float) -> float:
    """More than the area of the cells ``fill_polygon`` sets for ``polygon``: its area plus a cell along its rim."""
    xy = polygon.astype(np.float64) / (1 << SHIFT) * resolution_m
    x, y = xy[:, 0], xy[:, 1]
    area = 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))
    rim = float(np.hypot(*(xy - np.roll(xy, -1, axis=0)).T).sum())
    return area + 2.0 * rim * resolution_m + 4.0 * resolution_m**2


class NextBestView:
    """The oracle's state: what has been seen, the candidates of the run's start and their gain bounds.

    Args:
        world: The true map.
        reach: The reachable area of the run's start.
        settings: The rule's tuning.
        beam_count: Lidar beams.
        range_max_m: Lidar range.
        candidates: The world's ``ViewCandidates`` if already made (same settings and lidar).
    """

    def __init__(self, world: World, reach: Reach, settings: NbvSettings | None = None, *, beam_count: int = 360,
                 range_max_m: float = 12.0, candidates: ViewCandidates | None = None):
        self.world = world
        self.reach = reach
        self.settings = settings = settings or NbvSettings()
        if candidates is None:
            candidates = ViewCandidates(world, settings, beam_count=beam_count, range_max_m=range_max_m)
        self.scene = candidates.scene
        keep = [i for i, (r, c) in enumerate(candidates.points) if reach.centres[r, c]]
        self.points = candidates.points[keep]
        self.xy_m = [candidates.xy_m[i] for i in keep]
        self._xy = np.asarray(self.xy_m, dtype=np.float64).reshape(-1, 2)
        self.polygons = [candidates.polygons[i] for i in keep]
        self.seen = np.zeros(world.shape, np.uint8)
        self.unseen = reach.area.copy()
        self.cell_m2 = world.resolution_m ** 2
        self.bound_m2 = np.array([polygon_bound_m2(p, world.resolution_m) for p in self.polygons])
        self.used = np.zeros(len(self.points), bool)
        self.failures = np.zeros(len(self.points), np.int64)
        self._graph = _PathGrid(world, reach, settings)
        self._coarse = np.array([self._graph.node_of(int(r), int(c)) for r, c in self.points], dtype=np.int64)

    def observe(self, x_m: float, y_m: float, yaw_rad: float) -> None:
        """A scan from the true pose ``(x, y, yaw)``: mark what it sees, use up candidates within ``arrive_m``."""
        scene = self.scene
        polygon = scan_polygon(self.world, x_m, y_m, scene.angles_rad + yaw_rad, scene.ranges(x_m, y_m, yaw_rad),
                               scene.range_max_m)
        r0, c0, cells = polygon_window(self.seen.shape, polygon)
        if cells.size:
            h, w = cells.shape
            self.seen[r0:r0 + h, c0:c0 + w] |= cells
            self.unseen[r0:r0 + h, c0:c0 + w] &= cells == 0
        if len(self.points):
            self.used |= np.hypot(self._xy[:, 0] - x_m, self._xy[:, 1] - y_m) <= self.settings.arrive_m

    def gain_m2(self, index: int) -> float:
        """The unseen reachable area a scan from candidate ``index`` would see, m²."""
        r0, c0, cells = polygon_window(self.seen.shape, self.polygons[index])
        if not cells.size:
            return 0.0
        h, w = cells.shape
        return float(np.count_nonzero((cells != 0) & self.unseen[r0:r0 + h, c0:c0 + w])) * self.cell_m2

    def fail(self, index: int) -> None:
        """A move toward candidate ``index`` failed: it and its neighbours within ``failure_radius_m`` count a failure.

        A candidate with ``max_failures`` is dropped; the neighbours count too because they lie on
        nearly the same path.
        """
        near = np.hypot(*(self._xy - self._xy[index]).T) <= self.settings.failure_radius_m
        self.failures[near] += 1
        self.used |= self.failures >= self.settings.max_failures

    @property
    def unseen_m2(self) -> float:
        """Reachable area no scan has seen yet, m²."""
        return float(np.count_nonzero(self.unseen)) * self.cell_m2

    def decide(self, x_m: float, y_m: float) -> Target | None:
        """The next target from the robot's true position, or None when nothing worth seeing is left."""
        s = self.settings
        if self.unseen_m2 <= (1.0 - s.stop_share) * self.reach.area_m2:
            return None
        cost, pred, start = self._graph.costs(x_m, y_m)
        cand_cost = cost[self._coarse]
        alive = ~self.used & np.isfinite(cand_cost) & (self.bound_m2 >= s.min_gain_m2)
        order = np.flatnonzero(alive)
        if order.size == 0:
            return None
        bound_score = self.bound_m2[order] / (cand_cost[order] + s.distance_offset_m)
        order = order[np.argsort(-bound_score, kind="stable")]
        best, best_score, examined = -1, -math.inf, 0
        for k, i in enumerate(order):
            i = int(i)
            if best >= 0 and best_score >= self.bound_m2[i] / (cand_cost[i] + s.distance_offset_m):
                break
            gain = self.gain_m2(i)
            self.bound_m2[i] = gain
            examined = k + 1
            if gain < s.min_gain_m2:
                continue
            score = gain / (cand_cost[i] + s.distance_offset_m)
            if score > best_score:
                best, best_score = i, score
        if best < 0:
            return None
        path = self._graph.path(pred, start, int(self._coarse[best]))
        return Target(best, self.xy_m[best], float(self.bound_m2[best]), float(cand_cost[best]), path_length_m(path),
                      path, examined)


class _PathGrid:
    """The 0.1 m planning grid of the robot's centre positions and its Dijkstra."""

    def __init__(self, world: World, reach: Reach, settings: NbvSettings):
        self.world = world
        self.factor = f = 2
        rows, cols = reach.centres.shape
        pr, pc = -rows % f, -cols % f
        centres = np.pad(reach.centres, ((0, pr), (0, pc)))
        clearance = np.pad(np.asarray(world.clearance), ((0, pr), (0, pc)))
        blocks = centres.reshape((rows + pr) // f, f, (cols + pc) // f, f)
        self.passable: np.ndarray = np.asarray(blocks.any(axis=(1, 3)), dtype=bool)
        # clearance is centre to the nearest solid cell's centre: half a cell more than to its edge
        best = np.where(centres, clearance, 0.0).reshape(blocks.shape).max(axis=(1, 3)) - world.resolution_m / 2
        safe = settings.safety_m
        soft = max(settings.clearance_m, safe + 1e-6)
        penalty = settings.clearance_weight * np.clip((soft - best) / (soft - safe), 0.0, 1.0)
        penalty += np.where(best < safe, settings.tight_weight, 0.0)
        self.shape: tuple[int, int] = (int(self.passable.shape[0]), int(self.passable.shape[1]))
        flat = np.flatnonzero(self.passable)
        self.nodes = flat
        index = np.full(self.passable.size, -1, np.int64)
        index[flat] = np.arange(flat.size)
        self.index = index.reshape(self.shape)
        res = world.resolution_m * f
        src: list[np.ndarray] = []
        dst: list[np.ndarray] = []
        cost: list[np.ndarray] = []
        prow, pcol = self.shape
        ok = self.passable
        for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
            step = res * math.hypot(dr, dc)
            a = ok[:prow - dr, max(0, -dc):pcol - max(0, dc)]
            b = ok[dr:, max(0, dc):pcol + min(0, dc)]
            m = a & b
            if dr and dc:  # no corner cutting
                m &= ok[dr:, max(0, -dc):pcol - max(0, dc)] & ok[:prow - dr, max(0, dc):pcol + min(0, dc)]
            na = self.index[:prow - dr, max(0, -dc):pcol - max(0, dc)][m]
            nb = self.index[dr:, max(0, dc):pcol + min(0, dc)][m]
            pa = penalty[:prow - dr, max(0, -dc):pcol - max(0, dc)][m]
            pb = penalty[dr:, max(0, dc):pcol + min(0, dc)][m]
            w = step * (1.0 + 0.5 * (pa + pb))
            src += [na, nb]
            dst += [nb, na]
            cost += [w, w]
        n = flat.size
        self.graph = csr_matrix((np.concatenate(cost), (np.concatenate(src), np.concatenate(dst))), shape=(n, n))

    def node_of(self, row: int, col: int) -> int:
        """The graph node of a fine cell's block (-1 if it holds no centre)."""
        return int(self.index[row // self.factor, col // self.factor])

    def _nearest_node(self, x_m: float, y_m: float) -> int:
        r, c = self.world.cell_of(x_m, y_m)
        node = self.node_of(r, c) if self.world.in_bounds(r, c) else -1
        if node >= 0:
            return node
        br, bc = np.divmod(self.nodes, self.shape[1])
        d = (br - r / self.factor) ** 2 + (bc - c / self.factor) ** 2
        return int(np.argmin(d))

    def costs(self, x_m: float, y_m: float) -> tuple[FloatArray, np.ndarray, int]:
        """Path cost to every node from the robot (and inf at index -1), predecessors, and the robot's node."""
        start = self._nearest_node(x_m, y_m)
        cost, pred = dijkstra(self.graph, directed=True, indices=start, return_predecessors=True)
        extra = np.append(np.asarray(cost, dtype=np.float64), np.inf)  # index -1: a candidate off the grid
        return extra, np.asarray(pred), start

    def path(self, pred: np.ndarray, start: int, node: int) -> list[tuple[float, float]]:
        """World points (block centres) from ``start`` to ``node`` along the predecessors."""
        nodes = [node]
        while nodes[-1] != start and pred[nodes[-1]] >= 0:
            nodes.append(int(pred[nodes[-1]]))
        out = []
        rows = self.world.shape[0]
        for k in reversed(nodes):
            br, bc = divmod(int(self.nodes[k]), self.shape[1])
            col = (bc + 0.5) * self.factor
            row = (br + 0.5) * self.factor
            out.append((self.world.origin_x_m + col * self.world.resolution_m,
                        self.world.origin_y_m + (rows - row) * self.world.resolution_m))
        return out


def path_length_m(points: list[tuple[float, float]]) -> float:
    """Length of a polyline, metres."""
    return float(sum(math.dist(a, b) for a, b in zip(points, points[1:], strict=False)))


def along(points: list[tuple[float, float]], max_m: float, spacing_m: float) -> list[tuple[float, float]]:
    """Waypoints every ``spacing_m`` along ``points`` up to ``max_m`` of it; the last one ends the cut."""
    if len(points) < 2:
        return list(points[-1:])
    out: list[tuple[float, float]] = []
    travelled, since = 0.0, 0.0
    for a, b in zip(points, points[1:], strict=False):
        step = math.dist(a, b)
        if travelled + step > max_m + 1e-9:
            break
        travelled += step
        since += step
        if since >= spacing_m - 1e-9:
            out.append(b)
            since = 0.0
    end = _point_at(points, min(max_m, path_length_m(points)))
    if not out or math.dist(out[-1], end) > 1e-6:
        out.append(end)
    return out


def _point_at(points: list[tuple[float, float]], distance_m: float) -> tuple[float, float]:
    """The point ``distance_m`` along the polyline (its end if longer)."""
    left = distance_m
    for a, b in zip(points, points[1:], strict=False):
        step = math.dist(a, b)
        if step >= left:
            t = left / step if step > 0 else 0.0
            return (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))
        left -= step
    return points[-1]
