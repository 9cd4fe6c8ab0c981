"""Hand-built maps for the planner tests: places on a lattice, rows to the geometric neighbours."""

from __future__ import annotations

from schemas.base import Pose2D
from schemas.belief import BeliefState, EdgeInfo, MapUpdate, PlaceInfo, PlaceProbability
from schemas.geometry import sector_toward

SECTORS = 12
ACTIONS = SECTORS + 1
STEP_M = 0.65


def sector_of(dx: float, dy: float, sectors: int = SECTORS) -> int:
    return sector_toward(dx, dy, sectors)


def lattice_map(cells: dict[tuple[int, int], tuple[bool, int]], *, seq: int = 0, p_move: float = 0.9,
                blocked: dict[tuple[int, int], float] | None = None, diagonal: bool = True) -> MapUpdate:
    """Places at ``(i, j) * STEP_M``; ``cells[(i, j)] = (visited, view_id)``; place ids in insertion order.

    ``blocked[(place_id, action)] = p`` overrides the BLOCKED probability of that row.
    """
    blocked = blocked or {}
    ids = {c: k for k, c in enumerate(cells)}
    places = [PlaceInfo(place_id=ids[c], x_m=c[0] * STEP_M, y_m=c[1] * STEP_M, visited=v, view_id=view,
                        view_confidence=0.9 if v else 0.0) for c, (v, view) in cells.items()]
    edges: list[EdgeInfo] = []
    steps = [(1, 0), (0, 1), (-1, 0), (0, -1)]
    if diagonal:
        steps += [(1, 1), (-1, 1), (-1, -1), (1, -1)]
    for c in cells:
        for dx, dy in steps:
            n = (c[0] + dx, c[1] + dy)
            a = sector_of(dx, dy)
            pb = blocked.get((ids[c], a))
            if n in cells:
                pb = 1.0 - p_move if pb is None else pb
                if pb < 1.0:
                    edges.append(EdgeInfo(from_place_id=ids[c], action=a, to_place_id=ids[n],
                                          probability=1.0 - pb, count=5.0))
                if pb > 0:
                    edges.append(EdgeInfo(from_place_id=ids[c], action=a, to_place_id=-1, probability=pb,
                                          count=1.0))
        edges.append(EdgeInfo(from_place_id=ids[c], action=SECTORS, to_place_id=ids[c], probability=1.0,
                              count=5.0))
    return MapUpdate(seq=seq, places=places, edges=edges, action_count=ACTIONS)


def belief_at(update: MapUpdate, place_id: int, *, step: int = 1, map_seq: int | None = None,
              localised: bool = True, top: list[tuple[int, float]] | None = None) -> BeliefState:
    place = next(p for p in update.places if p.place_id == place_id)
    top = top or [(place_id, 1.0)]
    return BeliefState(seq=step, step=step, map_seq=update.seq if map_seq is None else map_seq,
                       current_place_id=place_id,
                       top_places=[PlaceProbability(place_id=p, probability=q) for p, q in top],
                       confidence=max(q for _, q in top), entropy_nats=0.0,
                       believed=Pose2D(x_m=place.x_m, y_m=place.y_m), localised=localised,
                       place_count=len(update.places), view_count=3)


def place_id_at(update: MapUpdate, cells: dict, cell: tuple[int, int]) -> int:
    return list(cells).index(cell)
