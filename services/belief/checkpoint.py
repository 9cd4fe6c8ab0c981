"""Checkpoints of the whole belief model: one compact ``.npz`` file (no pickle), written atomically.

The file holds the place table, the view counts and transition rows as flat arrays, the sparse
posterior, the believed pose, the odometry of the last observation, the lidar visibility grid and
the places' expected novelty (the last three optional: older files restore without them), counters
and the adapter's sequence numbers. The view images live in
perception's memory; only ``view_count`` is stored here. ``save`` writes a temporary file in the same
directory, fsyncs it and ``os.replace``s it over the old one, so a crash leaves either the old or the
new checkpoint, never half of one.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from runtime.files import write_atomic
from services.belief.config import BeliefConfig
from services.belief.core import Belief
from services.belief.errors import CheckpointError
from services.belief.graph import MapEditor, PlaceMap
from services.belief.visibility import VisibilityGrid

FORMAT_VERSION = 1
FILE_NAME = "belief.npz"


def save(directory: Path, belief: Belief, *, map_seq: int, state_seq: int) -> Path:
    """Write the checkpoint of ``belief`` into ``directory`` atomically; return its path."""
    directory.mkdir(parents=True, exist_ok=True)
    places = belief.places
    view_rows = [(p, v, c) for p in range(places.place_count) for v, c in sorted(places.view_counts[p].items())]
    edge_rows = [(p, a, t, c) for p in range(places.place_count) for a in sorted(places.rows[p])
                 for t, c in places.rows[p][a]]
    meta = {"format": FORMAT_VERSION, "map_seq": map_seq, "state_seq": state_seq,
            "believed": [belief.believed_x_m, belief.believed_y_m, belief.believed_yaw_rad],
            "localised": belief.localised, "last_step": belief.last_step, "observations": belief.observations,
            "view_count": belief.view_count, "cell_m": places.cell_m,
            # the odometry of the last observation: the first step after a restore measures the move
            # made since (a run can stop with a move under way) instead of assuming none
            "last_odom": list(belief.last_odom) if belief.last_odom is not None else None}
    grid = belief.grid
    arrays = {
        "xy": places.xy,
        "visited": places.visited,
        "view_place": np.array([r[0] for r in view_rows], dtype=np.int64),
        "view_id": np.array([r[1] for r in view_rows], dtype=np.int64),
        "view_count": np.array([r[2] for r in view_rows], dtype=np.float64),
        "edge_place": np.array([r[0] for r in edge_rows], dtype=np.int64),
        "edge_action": np.array([r[1] for r in edge_rows], dtype=np.int64),
        "edge_target": np.array([r[2] for r in edge_rows], dtype=np.int64),
        "edge_count": np.array([r[3] for r in edge_rows], dtype=np.float64),
        "q_ids": belief.q_ids,
        "q_probs": belief.q_probs,
        "meta": np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8),
    }
    if grid is not None:  # a restore without it would forget what the lidar saw: novelty and scan matching
        meta["grid"] = [grid.origin_x_m, grid.origin_y_m, grid.cell_m, grid.scans]
        arrays.update(grid_seen=grid.seen, grid_occ=grid.occ, meta=np.frombuffer(json.dumps(meta).encode(),
                                                                                  dtype=np.uint8))
    if belief.novelty_m2 is not None:
        arrays["novelty_m2"] = np.asarray(belief.novelty_m2, dtype=np.float64)
    path = directory / FILE_NAME
    write_atomic(path, lambda f: np.savez(f, **arrays))
    return path


def _odom_key(raw: list[float] | None) -> tuple[float, float, float, int] | None:
    if raw is None or len(raw) != 4:
        return None
    return float(raw[0]), float(raw[1]), float(raw[2]), int(raw[3])


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a)
    a.setflags(write=False)
    return a


def _grid(meta: dict, arrays: dict[str, np.ndarray]) -> VisibilityGrid | None:
    if "grid" not in meta or "grid_seen" not in arrays or "grid_occ" not in arrays:
        return None
    ox, oy, cell, scans = meta["grid"]
    return VisibilityGrid(seen=_readonly(arrays["grid_seen"].astype(bool)),
                          occ=_readonly(arrays["grid_occ"].astype(np.int8)), origin_x_m=float(ox),
                          origin_y_m=float(oy), cell_m=float(cell), scans=int(scans))


def load(directory: Path, config: BeliefConfig) -> tuple[Belief, int, int] | None:
    """The checkpointed belief and its (map_seq, state_seq), or None when there is no checkpoint.

    Raises:
        CheckpointError: The file exists but cannot be read or has another format version.
    """
    path = directory / FILE_NAME
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
        meta = json.loads(arrays["meta"].tobytes().decode())
    except (OSError, ValueError, KeyError) as exc:
        raise CheckpointError(f"cannot read checkpoint {path}: {exc}") from exc
    if meta.get("format") != FORMAT_VERSION:
        raise CheckpointError(f"checkpoint {path} has format {meta.get('format')}, expected {FORMAT_VERSION}")
    editor = MapEditor(PlaceMap.empty(float(meta["cell_m"])))
    for (x, y), visited in zip(arrays["xy"].reshape(-1, 2), arrays["visited"], strict=True):
        editor.add_place(float(x), float(y), visited=bool(visited))
    for p, v, c in zip(arrays["view_place"], arrays["view_id"], arrays["view_count"], strict=True):
        editor.add_view(int(p), int(v), float(c))
    rows: dict[int, dict[int, list[tuple[int, float]]]] = {}
    for p, a, t, c in zip(arrays["edge_place"], arrays["edge_action"], arrays["edge_target"], arrays["edge_count"],
                          strict=True):
        rows.setdefault(int(p), {}).setdefault(int(a), []).append((int(t), float(c)))
    places = editor.freeze()
    row_maps = list(places.rows)
    for p, actions in rows.items():
        row_maps[p] = {a: tuple(sorted(r)) for a, r in actions.items()}
    places = PlaceMap(xy=places.xy, visited=places.visited, view_counts=places.view_counts, rows=tuple(row_maps),
                      cells=places.cells, view_index=places.view_index, cell_m=places.cell_m)
    q_ids = arrays["q_ids"].astype(np.int64)
    q_probs = arrays["q_probs"].astype(np.float64)
    q_ids.setflags(write=False)
    q_probs.setflags(write=False)
    bx, by, byaw = meta["believed"]
    belief = Belief(places=places, q_ids=q_ids, q_probs=q_probs, believed_x_m=bx, believed_y_m=by,
                    believed_yaw_rad=byaw, localised=bool(meta["localised"]), last_step=int(meta["last_step"]),
                    observations=int(meta["observations"]), view_count=int(meta["view_count"]),
                    last_odom=_odom_key(meta.get("last_odom")), grid=_grid(meta, arrays),
                    novelty_m2=_readonly(arrays["novelty_m2"]) if "novelty_m2" in arrays else None)
    return belief, int(meta["map_seq"]), int(meta["state_seq"])
