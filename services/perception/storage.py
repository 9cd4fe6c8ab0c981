"""Save and restore the view memory and the observation counter in a state directory.

This module does file I/O (used by the adapter only). Layout of ``state_dir``:

- ``views/NNNNNN.npz``: the view memory in segments of ``SEGMENT_VIEWS`` views, segment ``k``
  holding view ids ``k * SEGMENT_VIEWS`` on: ``format_version`` 3, ``first_view_id``,
  ``panoramas`` (m, H, W) uint8 in view-id order and ``range_profiles`` (m, W) float32 metres, NaN
  unknown (a row of NaN: the view has none). A new view rewrites only the last segment, so a save
  costs the same however many views there are: 1.5-2 ms at 100, 500 or 2,000 views. The whole
  memory in one file took 9, 36 and 144 ms, at every new view, on the way to the observation.
  A segment that holds fewer views than it should (its previous generation, after damage) ends the
  memory there: the segments after it are set aside as ``NAME.set_aside``, so view ids stay those
  the belief knows.
- ``views.npz`` (before the segments): ``format_version`` 2 (with range profiles) or 1 (panoramas
  only: the views keep their ids and match on appearance alone) still loads when there is no
  segment; the first save writes it out as segments and leaves the file as it was. Any other
  version is refused.
- ``progress.json``: ``{"step": int, "mission_id": int}``, the last published observation.
- ``looks/NNNNNN.npz``: one file per look of the look log (``looks``), written once when the look
  is taken: ``step``, ``view_id``, ``grey`` (H, W) and ``lab`` (H, W, 3) uint8; and
  ``looks/places.json``: ``{"<index>": [place_id, x_m, y_m], ...}``, the belief's place of each
  look, rewritten as places come in. Per-look files keep a save cheap however long the log.

Every write goes through ``runtime.files.write_verified``: atomic (a crash leaves the old or the new
file, never half of one), behind a SHA-256 header, the file it replaces kept as ``NAME.prev``. On
load a damaged file (truncated, zeroed, a flipped bit) is set aside as ``NAME.damaged`` with a clear
message and the previous generation is used; only when no intact generation is left is it an error.
"""

from __future__ import annotations

import io
import json
import logging
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from runtime.files import DamagedFile, previous_path, read_verified, set_aside, write_atomic, write_verified
from services.perception.config import LookConfig, ViewMemoryConfig
from services.perception.errors import StorageError
from services.perception.looks import LookLog
from services.perception.views import ViewMemory

log = logging.getLogger(__name__)

VIEWS_FILE = "views.npz"
VIEWS_DIR = "views"
SEGMENT_VIEWS = 32
"""Views per file of ``views/``: a new view rewrites at most this many (0.4 MB of panoramas and profiles)."""
LOOKS_DIR = "looks"
PLACES_FILE = "places.json"
PROGRESS_FILE = "progress.json"
FORMAT_VERSION = 3
READABLE_VERSIONS = (1, 2)
"""Of ``views.npz``; a segment is ``FORMAT_VERSION``."""


@dataclass(frozen=True, slots=True)
class Progress:
    """The last observation published: ``step`` -1 and ``mission_id`` -1 before the first.

    ``last_goal_id`` is the goal of the last ``MoveResult`` observed (-1 for none): a result that is
    delivered again (motion re-publishes its last one while idle) is not observed twice.
    ``yaw_offset_rad`` is the believed heading minus the odometry heading at the last belief step
    (panoramas are aligned with the believed heading).
    """

    step: int = -1
    mission_id: int = -1
    last_goal_id: int = -1
    yaw_offset_rad: float = 0.0


def segment_path(state_dir: str | Path, index: int) -> Path:
    """The file of view segment ``index`` (view ids ``index * SEGMENT_VIEWS`` on)."""
    return Path(state_dir) / VIEWS_DIR / f"{index:06d}.npz"


def save_views(memory: ViewMemory, state_dir: str | Path, *, from_view: int = 0) -> int:
    """Write the segments of ``memory`` that hold views ``from_view`` on (atomically); returns ``len(memory)``.

    Pass the count a previous save returned: only the segment it ended in and the ones after are
    written (one, after one new view). ``from_view`` 0 writes them all.
    """
    panoramas, profiles = memory.panoramas(), memory.profiles()
    count = len(memory)
    for index in range(from_view // SEGMENT_VIEWS, (count + SEGMENT_VIEWS - 1) // SEGMENT_VIEWS):
        first = index * SEGMENT_VIEWS
        pano = np.ascontiguousarray(panoramas[first:first + SEGMENT_VIEWS])
        prof = np.ascontiguousarray(profiles[first:first + SEGMENT_VIEWS])
        path = segment_path(state_dir, index)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_verified(path, lambda f, pano=pano, prof=prof, first=first: np.savez(
            f, panoramas=pano, range_profiles=prof, first_view_id=np.int64(first),
            format_version=np.int64(FORMAT_VERSION)))
    return count


def _read_views(path: Path, *, readable: tuple[int, ...], height_px: int, width_px: int
                ) -> tuple[np.ndarray, np.ndarray | None, int] | None:
    """``(panoramas, range_profiles or None, first_view_id)`` of one verified views file; None if absent.

    Raises:
        StorageError: as ``load_views``.
    """
    try:
        payload = read_verified(path)
    except (DamagedFile, OSError) as exc:
        raise StorageError(f"cannot read the saved view memory: {exc}") from exc
    if payload is None:
        return None
    try:
        with np.load(io.BytesIO(payload), allow_pickle=False) as data:
            version = int(data["format_version"])
            panoramas = data["panoramas"]
            profiles = data["range_profiles"] if "range_profiles" in data.files else None
            first = int(data["first_view_id"]) if "first_view_id" in data.files else 0
    except (OSError, KeyError, ValueError, zipfile.BadZipFile) as exc:
        raise StorageError(f"{path}: cannot read the saved view memory: {exc}") from exc
    if version not in readable:
        raise StorageError(f"{path}: format_version {version}, this perception reads {readable}")
    if version == 1:
        profiles = None
    elif profiles is None:
        raise StorageError(f"{path}: format_version {version} but no range_profiles array")
    if panoramas.dtype != np.uint8 or panoramas.ndim != 3 or panoramas.shape[1:] != (height_px, width_px):
        raise StorageError(
            f"{path}: panoramas are {panoramas.dtype} {panoramas.shape}, expected uint8 (n, {height_px}, {width_px})"
        )
    if profiles is not None and (profiles.dtype != np.float32 or profiles.shape != (len(panoramas), width_px)):
        raise StorageError(
            f"{path}: range_profiles are {profiles.dtype} {profiles.shape}, expected float32 "
            f"({len(panoramas)}, {width_px})"
        )
    return panoramas, profiles, first


def _segment_exists(path: Path) -> bool:
    return path.exists() or previous_path(path).exists()


def load_views(state_dir: str | Path, config: ViewMemoryConfig, *, height_px: int, width_px: int
               ) -> ViewMemory | None:
    """The saved memory of ``state_dir`` (its segments, else ``views.npz``), or None if nothing was saved there.

    Raises:
        StorageError: if a file is corrupt with no intact previous generation, of an unknown
            ``format_version``, its panoramas are not (n, height_px, width_px) uint8, or its range
            profiles are missing or not (n, width_px) float32; or a segment starts at another view id
            than its place says.
    """
    if not _segment_exists(segment_path(state_dir, 0)):
        legacy = _read_views(Path(state_dir) / VIEWS_FILE, readable=READABLE_VERSIONS, height_px=height_px,
                             width_px=width_px)
        if legacy is None:
            return None
        return ViewMemory(config, height_px=height_px, width_px=width_px, panoramas=legacy[0], profiles=legacy[1])
    panoramas: list[np.ndarray] = []
    profiles: list[np.ndarray] = []
    index = 0
    while _segment_exists(path := segment_path(state_dir, index)):
        segment = _read_views(path, readable=(FORMAT_VERSION,), height_px=height_px, width_px=width_px)
        if segment is None:  # only a previous generation, which read_verified then used: not here
            break
        pano, prof, first = segment
        if first != index * SEGMENT_VIEWS or len(pano) > SEGMENT_VIEWS:
            raise StorageError(f"{path}: holds {len(pano)} views from id {first}, expected at most "
                               f"{SEGMENT_VIEWS} from id {index * SEGMENT_VIEWS}")
        panoramas.append(pano)
        profiles.append(prof if prof is not None else np.full((len(pano), width_px), np.nan, np.float32))
        index += 1
        if len(pano) < SEGMENT_VIEWS:
            _set_aside_from(state_dir, index)
            break
    return ViewMemory(config, height_px=height_px, width_px=width_px, panoramas=np.concatenate(panoramas),
                      profiles=np.concatenate(profiles))


def _set_aside_from(state_dir: str | Path, index: int) -> None:
    """Rename the segments from ``index`` on: a shorter segment before them ends the memory."""
    while _segment_exists(path := segment_path(state_dir, index)):
        for candidate in (path, previous_path(path)):
            if candidate.exists():
                set_aside(candidate, ".set_aside")
        log.error("%s follows a segment that lost views (its previous generation was used); set aside", path)
        index += 1


def save_progress(progress: Progress, state_dir: str | Path) -> Path:
    """Write ``progress`` to ``state_dir/progress.json`` atomically; returns the path."""
    path = Path(state_dir) / PROGRESS_FILE
    text = json.dumps({"step": progress.step, "mission_id": progress.mission_id,
                       "last_goal_id": progress.last_goal_id, "yaw_offset_rad": progress.yaw_offset_rad}).encode()
    write_verified(path, text)
    return path


def load_progress(state_dir: str | Path) -> Progress:
    """The saved progress of ``state_dir`` (the default ``Progress()`` if none).

    Raises:
        StorageError: if the file is not the expected JSON object.
    """
    path = Path(state_dir) / PROGRESS_FILE
    try:
        payload = read_verified(path)
        if payload is None:
            return Progress()
        data = json.loads(payload)
        return Progress(step=int(data["step"]), mission_id=int(data["mission_id"]),
                        last_goal_id=int(data.get("last_goal_id", -1)),
                        yaw_offset_rad=float(data.get("yaw_offset_rad", 0.0)))
    except (DamagedFile, OSError, ValueError, KeyError, TypeError) as exc:
        raise StorageError(f"{path}: cannot read the saved progress: {exc}") from exc


def save_look(log: LookLog, index: int, state_dir: str | Path) -> Path:
    """Write look ``index`` of ``log`` to ``state_dir/looks/`` (atomically); returns the path."""
    path = Path(state_dir) / LOOKS_DIR / f"{index:06d}.npz"
    grey, lab = np.ascontiguousarray(log.grey(index)), np.ascontiguousarray(log.lab(index))
    step, view_id = np.int64(log.steps[index]), np.int64(log.view_ids[index])
    write_atomic(path, lambda f: np.savez(f, step=step, view_id=view_id, grey=grey, lab=lab), durable=False)
    return path


def save_look_places(log: LookLog, state_dir: str | Path) -> Path:
    """Write every known look place and position to ``state_dir/looks/places.json`` (atomically)."""
    path = Path(state_dir) / LOOKS_DIR / PLACES_FILE
    places = {str(i): [p, round(xy[0], 4), round(xy[1], 4)] for i, (p, xy) in
              enumerate(zip(log.place_ids, log.xy, strict=True)) if p >= 0 and np.isfinite(xy).all()}
    write_atomic(path, json.dumps(places).encode(), durable=False)
    return path


def load_looks(state_dir: str | Path, config: LookConfig, views: ViewMemoryConfig, *, height_px: int,
               width_px: int) -> LookLog:
    """The look log saved in ``state_dir`` (empty if none); stops at the first missing or unreadable look.

    Raises:
        StorageError: a look of another canvas size, or an unreadable ``places.json``.
    """
    log = LookLog(config, views, height_px=height_px, width_px=width_px)
    folder = Path(state_dir) / LOOKS_DIR
    places: dict[str, list[float]] = {}
    if (folder / PLACES_FILE).exists():
        try:
            places = json.loads((folder / PLACES_FILE).read_text())
        except (OSError, ValueError) as exc:
            raise StorageError(f"{folder / PLACES_FILE}: cannot read the look places: {exc}") from exc
    index = 0
    while (path := folder / f"{index:06d}.npz").exists():
        try:
            with np.load(path, allow_pickle=False) as data:
                step, view_id, grey, lab = int(data["step"]), int(data["view_id"]), data["grey"], data["lab"]
        except (OSError, KeyError, ValueError, zipfile.BadZipFile):
            break
        if grey.shape != (height_px, width_px) or lab.shape != (height_px, width_px, 3):
            raise StorageError(f"{path}: look of shape {grey.shape}/{lab.shape}, the canvas is ({height_px}, "
                               f"{width_px})")
        place, x, y = places.get(str(index), [-1, float("nan"), float("nan")])
        log.add(step, grey, lab, view_id=view_id, place_id=int(place), xy=(float(x), float(y)))
        index += 1
    return log
