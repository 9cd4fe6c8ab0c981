"""The belief's durable state: snapshots of the whole model plus a journal of every step since.

Writing the whole model every step (format 1: one ``belief.npz`` per step) cost more the larger
the map: ~40 ms at 2,000 places, fsync included. ``BeliefStore`` writes, per step, one journal
record of what the step changed (``delta.step_delta``: its size depends on the step, not on the
map), appended and ``fdatasync``'d (``storage.Journal``), and every ``compact_every`` records (or
``compact_bytes``) a new snapshot of the whole model, after which a new journal begins:

- ``snapshot-<gen>.npz``: the whole model at the start of generation ``gen`` (``save_snapshot``:
  one compact ``.npz``, no pickle, written atomically by ``runtime.files.write_atomic``; zip's
  CRC-32 guards each array). Generation 0 has no file: it starts from the empty map.
- ``journal-<gen>.log``: the steps after that snapshot, in order.

Recovery (``load``) takes the newest snapshot that reads back whole (else the one before: one
generation is kept back, with its journal), replays every journal from its generation on, and stops
at the first bad record: a write cut short by a SIGKILL, a flipped bit. That tail is set aside
(``journal-<gen>.log.damaged-<offset>``, reported by ``Restored.notes``) and the state is that of
the last good record: the same places, rows, views, grid, novelty and posterior the service had
after that step. An old run's ``belief.npz`` (format 1) is still loaded, and becomes the first
snapshot of the new layout.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from runtime.files import fsync_dir, write_atomic
from services.belief.config import BeliefConfig
from services.belief.core import Belief, StepReport, initial_belief
from services.belief.delta import Replay, step_delta
from services.belief.errors import CheckpointError
from services.belief.graph import MapEditor, PlaceMap
from services.belief.storage import Damage, Journal, encode_record, read_records, set_aside
from services.belief.visibility import VisibilityGrid

FORMAT_VERSION = 2
LEGACY_FORMAT = 1
LEGACY_FILE = "belief.npz"
"""Format 1: the whole model, rewritten every step."""
_SNAPSHOT = re.compile(r"^snapshot-(\d{8})\.npz$")
_JOURNAL = re.compile(r"^journal-(\d{8})\.log$")


def snapshot_path(directory: Path, gen: int) -> Path:
    """The snapshot file of generation ``gen``."""
    return directory / f"snapshot-{gen:08d}.npz"


def journal_path(directory: Path, gen: int) -> Path:
    """The journal file of generation ``gen``."""
    return directory / f"journal-{gen:08d}.log"


@dataclass
class Restored:
    """What ``BeliefStore.load`` found.

    Attributes:
        belief: The belief after the last good step.
        map_seq: The adapter's ``MapUpdate`` sequence number then.
        state_seq: Its ``BeliefState`` sequence number.
        notes: What was set aside or skipped, one line each (data lost: the adapter logs them as errors).
        source: Where it came from, for the log.
    """

    belief: Belief
    map_seq: int
    state_seq: int
    notes: list[str] = field(default_factory=list)
    source: str = ""


class BeliefStore:
    """Snapshots and journal of one belief (see the module docstring).

    Args:
        directory: The checkpoint folder (created if missing).
        compact_every: Journal records after which a new snapshot is written.
        compact_bytes: Journal size after which a new snapshot is written.
    """

    def __init__(self, directory: Path, *, compact_every: int = 1000, compact_bytes: int = 64 * 1024 * 1024) -> None:
        self.directory = directory
        self.compact_every = compact_every
        self.compact_bytes = compact_bytes
        self.gen = 0
        self._journal: Journal | None = None

    def load(self, config: BeliefConfig) -> Restored | None:
        """The last good state on disk, or None when there is none (a fresh start).

        Raises:
            CheckpointError: Nothing usable although files exist (every snapshot unreadable, or a
                format-1 file of another version).
        """
        d = self.directory
        if not d.exists():
            return None
        snapshots = sorted(_gens(d, _SNAPSHOT), reverse=True)
        journals = sorted(_gens(d, _JOURNAL))
        notes: list[str] = []
        base: tuple[int, Belief, int, int] | None = None
        for gen in snapshots:
            path = snapshot_path(d, gen)
            try:
                belief, map_seq, state_seq = load_snapshot(path, config)
            except CheckpointError as exc:
                aside = path.with_name(path.name + ".damaged")
                path.replace(aside)
                notes.append(f"{exc}; set aside as {aside.name}, using the generation before")
                continue
            base = (gen, belief, map_seq, state_seq)
            break
        if base is None:
            legacy = d / LEGACY_FILE
            if legacy.exists() and not journals:
                belief, map_seq, state_seq = load_snapshot(legacy, config)
                self.gen = 0
                self._compact(belief, map_seq, state_seq)
                return Restored(belief, map_seq, state_seq, notes, source=f"{legacy} (format 1)")
            if snapshots:
                raise CheckpointError(f"no snapshot in {d} reads back: {'; '.join(notes)}")
            if not journals:
                return None
            base = (0, initial_belief(config), 0, 0)
        gen0, belief, map_seq, state_seq = base
        replay = Replay.of(belief, map_seq=map_seq, state_seq=state_seq)
        applied = 0
        gen, in_journal = gen0, 0
        for gen in (g for g in journals if g >= gen0):
            path = journal_path(d, gen)
            records, damage = read_records(path)
            for k, record in enumerate(records):
                try:
                    replay.apply(record)
                except (KeyError, TypeError, ValueError) as exc:
                    damage = self._cut(path, records, k)
                    notes.append(f"{path}: record {k} does not apply ({exc}); set aside")
                    break
                applied += 1
            in_journal = len(records) if damage is None else min(len(records), applied)
            if damage is not None:
                aside = set_aside(path, damage)
                notes.append(f"{path}: {damage.reason} at byte {damage.offset}; its {damage.size} bytes were "
                             f"set aside in {aside.name}; going on from the last good step")
                for later in (g for g in journals if g > gen):
                    lost = journal_path(d, later)
                    lost.replace(lost.with_name(lost.name + ".damaged"))
                    notes.append(f"{lost}: follows the damage, set aside")
                break
        self.gen = gen
        self._open()
        assert self._journal is not None
        self._journal.records = in_journal
        source = f"{d}: generation {gen}, {applied} journal records replayed"
        return Restored(replay.freeze(), replay.map_seq, replay.state_seq, notes, source=source)

    @staticmethod
    def _cut(path: Path, records: list[Any], k: int) -> Damage:
        """The damage that starts at record ``k`` (a record that decodes but does not apply)."""
        offset = sum(len(encode_record(r)) for r in records[:k])
        return Damage(offset, path.stat().st_size - offset, f"record {k} does not apply")

    def commit(self, before: Belief, after: Belief, report: StepReport, *, map_seq: int, state_seq: int,
               sweep_range_m: float | None) -> None:
        """Make one step durable: its journal record, then a new snapshot if the journal is due.

        Raises:
            OSError: The write failed; the step is not durable (the next load sets any partial
                record aside).
        """
        if self._journal is None:
            self.directory.mkdir(parents=True, exist_ok=True)
            self._open()
        assert self._journal is not None
        self._journal.append(step_delta(before, after, report, sweep_range_m=sweep_range_m, map_seq=map_seq,
                                        state_seq=state_seq))
        if self._journal.records >= self.compact_every or self._journal.bytes >= self.compact_bytes:
            self._compact(after, map_seq, state_seq)

    def _open(self) -> None:
        if self._journal is not None:
            self._journal.close()
        self._journal = Journal(journal_path(self.directory, self.gen))

    def _compact(self, belief: Belief, map_seq: int, state_seq: int) -> None:
        """Snapshot generation ``gen + 1``, a new journal, and drop what is two generations old."""
        d = self.directory
        gen = self.gen + 1
        save_snapshot(snapshot_path(d, gen), belief, map_seq=map_seq, state_seq=state_seq)
        self.gen = gen
        self._open()
        for old in _gens(d, _SNAPSHOT):
            if old < gen - 1:
                snapshot_path(d, old).unlink(missing_ok=True)
        for old in _gens(d, _JOURNAL):
            if old < gen - 1:
                journal_path(d, old).unlink(missing_ok=True)
        fsync_dir(d)

    def close(self) -> None:
        """Close the journal."""
        if self._journal is not None:
            self._journal.close()
            self._journal = None


def _gens(directory: Path, pattern: re.Pattern[str]) -> list[int]:
    return [int(m.group(1)) for p in directory.iterdir() if (m := pattern.match(p.name))]


def save_snapshot(path: Path, belief: Belief, *, map_seq: int, state_seq: int) -> None:
    """Write the whole model to ``path`` atomically (format 2).

    View counts and rows are stored in their dictionaries' order, so a restored place sums its
    counts in the same order (bit-identical likelihoods).
    """
    places = belief.places
    view_rows = [(p, v, c) for p in range(places.place_count) for v, c in places.view_counts[p].items()]
    edge_rows = [(p, a, t, c) for p in range(places.place_count) for a, row in places.rows[p].items()
                 for t, c in row]
    meta: dict[str, Any] = {
        "format": FORMAT_VERSION, "map_seq": map_seq, "state_seq": state_seq,
        "believed": [belief.believed_x_m, belief.believed_y_m, belief.believed_yaw_rad],
        "localised": belief.localised, "last_step": belief.last_step, "observations": belief.observations,
        "view_count": belief.view_count, "cell_m": places.cell_m,
        "last_odom": list(belief.last_odom) if belief.last_odom is not None else None}
    arrays: dict[str, np.ndarray] = {
        "xy": places.xy, "visited": places.visited,
        "view_place": np.array([r[0] for r in view_rows], dtype=np.int64),
        "view_id": np.array([r[1] for r in view_rows], dtype=np.int64),
        "view_count": np.array([r[2] for r in view_rows], dtype=np.float64),
        "edge_place": np.array([r[0] for r in edge_rows], dtype=np.int64),
        "edge_action": np.array([r[1] for r in edge_rows], dtype=np.int64),
        "edge_target": np.array([r[2] for r in edge_rows], dtype=np.int64),
        "edge_count": np.array([r[3] for r in edge_rows], dtype=np.float64),
        "q_ids": belief.q_ids, "q_probs": belief.q_probs,
        "links": np.array(sorted(belief.frontier_links), dtype=np.int64).reshape(-1, 2),
    }
    grid = belief.grid
    if grid is not None:
        meta["grid"] = [grid.origin_x_m, grid.origin_y_m, grid.cell_m, grid.scans]
        arrays.update(grid_seen=grid.seen, grid_occ=grid.occ)
    if belief.novelty_m2 is not None:
        arrays["novelty_m2"] = np.asarray(belief.novelty_m2, dtype=np.float64)
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    write_atomic(path, lambda f: np.savez(f, **arrays))  # type: ignore[arg-type]  # numpy's stub: arrays by name


def load_snapshot(path: Path, config: BeliefConfig) -> tuple[Belief, int, int]:
    """The belief in a snapshot (format 2) or an old ``belief.npz`` (format 1), and its (map_seq, state_seq).

    Raises:
        CheckpointError: The file cannot be read whole (a zip CRC fails on damage) or has another format.
    """
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
        meta = json.loads(arrays["meta"].tobytes().decode())
    except (OSError, ValueError, KeyError, EOFError) as exc:
        raise CheckpointError(f"cannot read checkpoint {path}: {exc}") from exc
    except Exception as exc:  # zipfile.BadZipFile and friends: damage, whatever the kind
        raise CheckpointError(f"cannot read checkpoint {path}: {type(exc).__name__}: {exc}") from exc
    version = meta.get("format")
    if version not in (LEGACY_FORMAT, FORMAT_VERSION):
        raise CheckpointError(f"checkpoint {path} has format {version}, expected {LEGACY_FORMAT} or {FORMAT_VERSION}")
    del config  # the map's own cell size is stored; the configuration does not change a stored model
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
    links = frozenset((int(a), int(b)) for a, b in arrays["links"]) if "links" in arrays else frozenset()
    bx, by, byaw = meta["believed"]
    belief = Belief(places=places, q_ids=_readonly(arrays["q_ids"].astype(np.int64)),
                    q_probs=_readonly(arrays["q_probs"].astype(np.float64)), believed_x_m=bx, believed_y_m=by,
                    believed_yaw_rad=byaw, localised=bool(meta["localised"]), last_step=int(meta["last_step"]),
                    observations=int(meta["observations"]), view_count=int(meta["view_count"]),
                    last_odom=_odom_key(meta.get("last_odom")), grid=_grid(meta, arrays),
                    novelty_m2=_readonly(arrays["novelty_m2"]) if "novelty_m2" in arrays else None,
                    frontier_links=links)
    return belief, int(meta["map_seq"]), int(meta["state_seq"])


def _odom_key(raw: list[float] | None) -> tuple[float, float, float, int] | None:
    if raw is None or len(raw) != 4:
        return None
    return float(raw[0]), float(raw[1]), float(raw[2]), int(raw[3])


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a)
    a.setflags(write=False)
    return a


def _grid(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> VisibilityGrid | None:
    if "grid" not in meta or "grid_seen" not in arrays or "grid_occ" not in arrays:
        return None
    ox, oy, cell, scans = meta["grid"]
    return VisibilityGrid(seen=_readonly(arrays["grid_seen"].astype(bool)),
                          occ=_readonly(arrays["grid_occ"].astype(np.int8)), origin_x_m=float(ox),
                          origin_y_m=float(oy), cell_m=float(cell), scans=int(scans))
