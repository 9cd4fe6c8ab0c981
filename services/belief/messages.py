"""Wire messages of the belief: map deltas, snapshots and the belief state, from the core's data.

Pure: builds ``schemas.belief`` messages, no I/O. The planner reads a row as P(to | from, action) =
count / row total over the row's outcomes (``to_place_id`` -1 = BLOCKED: the action leaves the robot
where it is). STAY is never stored: it is the identity.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from schemas.base import Pose2D
from schemas.belief import BeliefState, EdgeInfo, MapSnapshot, MapUpdate, OccupancyGrid, PlaceInfo, PlaceProbability
from services.belief.config import BeliefConfig
from services.belief.core import Belief, StepReport
from services.belief.graph import PlaceMap, row_probabilities
from services.belief.gridstate import seen_box_of


def place_info(places: PlaceMap, place_id: int, novelty_m2: float | None = None) -> PlaceInfo:
    """``PlaceInfo`` of one place (``novelty_m2``: its expected novelty, None when not estimated)."""
    view_id, share = places.best_view(place_id)
    return PlaceInfo(place_id=place_id, x_m=float(places.xy[place_id, 0]), y_m=float(places.xy[place_id, 1]),
                     visited=bool(places.visited[place_id]), view_id=view_id,
                     view_confidence=min(1.0, max(0.0, share)),
                     novelty_m2=None if novelty_m2 is None else max(0.0, round(novelty_m2, 3)))


def edge_infos(places: PlaceMap, rows: Iterable[tuple[int, int]]) -> list[EdgeInfo]:
    """Complete ``EdgeInfo`` rows of the given (place_id, action) pairs."""
    out: list[EdgeInfo] = []
    for place_id, action in rows:
        for target, probability, count in row_probabilities(places.row(place_id, action)):
            out.append(EdgeInfo(from_place_id=place_id, action=action, to_place_id=target,
                                probability=min(1.0, probability), count=count))
    return out


def map_update(belief: Belief, report: StepReport, *, seq: int, config: BeliefConfig) -> MapUpdate:
    """The delta of one step: changed places and the complete rows of every changed (place, action)."""
    places = belief.places
    return MapUpdate(seq=seq, places=[place_info(places, p, belief.novelty_of(p)) for p in report.changed_places],
                     edges=edge_infos(places, report.changed_rows), action_count=config.body.action_count)


def map_snapshot(belief: Belief, *, seq: int, config: BeliefConfig) -> MapSnapshot:
    """The whole map at ``seq``."""
    places = belief.places
    rows = [(p, a) for p in range(places.place_count) for a in sorted(places.rows[p])]
    return MapSnapshot(seq=seq, places=[place_info(places, p, belief.novelty_of(p)) for p in range(places.place_count)],
                       edges=edge_infos(places, rows), action_count=config.body.action_count,
                       influence_radius_m=config.influence_radius_m, step_m=config.body.step_m)


def belief_state(belief: Belief, *, seq: int, map_seq: int, top: int, stamp_ns: int = 0) -> BeliefState:
    """The published belief state."""
    tops = [PlaceProbability(place_id=int(i), probability=min(1.0, float(p)))
            for i, p in zip(belief.q_ids[:top], belief.q_probs[:top], strict=True)]
    return BeliefState(stamp_ns=stamp_ns, seq=seq, step=max(0, belief.last_step), map_seq=map_seq,
                       current_place_id=belief.current_place_id, top_places=tops,
                       confidence=min(1.0, belief.confidence), entropy_nats=belief.entropy_nats,
                       believed=Pose2D(x_m=belief.believed_x_m, y_m=belief.believed_y_m,
                                       yaw_rad=belief.believed_yaw_rad),
                       localised=belief.localised, place_count=belief.places.place_count,
                       view_count=belief.view_count, learning_frozen=not belief.localised)


def occupancy_grid(belief: Belief) -> OccupancyGrid | None:
    """The visibility grid as an ``OccupancyGrid`` cropped to its seen cells (None before any sweep).

    Cells: -1 unknown, 0 seen free, 100 seen occupied (occupancy evidence > 0); row 0 is the lowest y.
    The box of the seen cells is the derived masks' (``GridState.seen_box``) when they describe
    this grid, and the cells are made in int8 (two passes over the whole grid and int64
    temporaries took 9 ms at 10,000 places).
    """
    grid = belief.grid
    if grid is None:
        return None
    derived = belief.derived
    box = derived.seen_box if derived is not None and derived.seen is grid.seen else seen_box_of(grid.seen)
    step = max(0, belief.last_step)
    if box is None:
        return OccupancyGrid(step=step, origin_x_m=grid.origin_x_m, origin_y_m=grid.origin_y_m, cell_m=grid.cell_m,
                             width_cells=0, height_cells=0, data=b"")
    r0, r1, c0, c1 = box
    cells = (grid.occ[r0:r1, c0:c1] > 0).view(np.int8) * np.int8(100)  # seen * (1 + 100 occupied) - 1
    cells += 1
    cells *= grid.seen[r0:r1, c0:c1].view(np.int8)
    cells -= 1
    return OccupancyGrid(step=step, origin_x_m=grid.origin_x_m + c0 * grid.cell_m,
                         origin_y_m=grid.origin_y_m + r0 * grid.cell_m, cell_m=grid.cell_m,
                         width_cells=c1 - c0, height_cells=r1 - r0, data=cells.tobytes())
