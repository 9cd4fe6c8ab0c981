"""Save and restore the view memory and the observation counter in a state directory.

This module does file I/O (used by the adapter only). Layout of ``state_dir``:

- ``views.npz``: ``format_version`` 2, ``panoramas`` (n, H, W) uint8 in view-id order and
  ``range_profiles`` (n, W) float32 metres, NaN unknown (a row of NaN: the view has none).
  A format-1 file (panoramas only) still loads: its views keep their ids and have no range
  profile, so they match on appearance alone. Any other version is refused.
- ``progress.json``: ``{"step": int, "mission_id": int}``, the last published observation.

Every write goes through ``runtime.files.write_verified``: atomic (a crash leaves the old or the new
file, never half of one), behind a SHA-256 header, the file it replaces kept as ``NAME.prev``. On
load a damaged file (truncated, zeroed, a flipped bit) is set aside as ``NAME.damaged`` with a clear
message and the previous generation is used; only when no intact generation is left is it an error.
"""

from __future__ import annotations

import io
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from runtime.files import DamagedFile, read_verified, write_verified
from services.perception.config import ViewMemoryConfig
from services.perception.errors import StorageError
from services.perception.views import ViewMemory

VIEWS_FILE = "views.npz"
PROGRESS_FILE = "progress.json"
FORMAT_VERSION = 2
READABLE_VERSIONS = (1, 2)


@dataclass(frozen=True, slots=True)
class Progress:
    """The last observation published: ``step`` -1 and ``mission_id`` -1 before the first.

    ``last_goal_id`` is the goal of the last ``MoveResult`` observed (-1 for none): a result that is
    delivered again (motion re-publishes its last one while idle) is not observed twice.
    """

    step: int = -1
    mission_id: int = -1
    last_goal_id: int = -1


def save_views(memory: ViewMemory, state_dir: str | Path) -> Path:
    """Write ``memory`` to ``state_dir/views.npz`` atomically; returns the path."""
    path = Path(state_dir) / VIEWS_FILE
    panoramas = np.ascontiguousarray(memory.panoramas())
    profiles = np.ascontiguousarray(memory.profiles())
    write_verified(path, lambda f: np.savez(f, panoramas=panoramas, range_profiles=profiles,
                                             format_version=np.int64(FORMAT_VERSION)))
    return path


def load_views(state_dir: str | Path, config: ViewMemoryConfig, *, height_px: int, width_px: int
               ) -> ViewMemory | None:
    """The saved memory of ``state_dir``, or None if nothing was saved there.

    Format-1 files load without range profiles (``ViewMemory.has_profile`` is False for every view).

    Raises:
        StorageError: if the file is corrupt, of an unknown ``format_version``, its panoramas are
            not (n, height_px, width_px) uint8, or (format 2) its range profiles are missing or
            not (n, width_px) float32.
    """
    path = Path(state_dir) / VIEWS_FILE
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
    except (OSError, KeyError, ValueError, zipfile.BadZipFile) as exc:
        raise StorageError(f"{path}: cannot read the saved view memory: {exc}") from exc
    if version not in READABLE_VERSIONS:
        raise StorageError(f"{path}: format_version {version}, this perception reads {READABLE_VERSIONS}")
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
    return ViewMemory(config, height_px=height_px, width_px=width_px, panoramas=panoramas, profiles=profiles)


def save_progress(progress: Progress, state_dir: str | Path) -> Path:
    """Write ``progress`` to ``state_dir/progress.json`` atomically; returns the path."""
    path = Path(state_dir) / PROGRESS_FILE
    text = json.dumps({"step": progress.step, "mission_id": progress.mission_id,
                       "last_goal_id": progress.last_goal_id}).encode()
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
                        last_goal_id=int(data.get("last_goal_id", -1)))
    except (DamagedFile, OSError, ValueError, KeyError, TypeError) as exc:
        raise StorageError(f"{path}: cannot read the saved progress: {exc}") from exc
