"""Simulator checkpoints: the robot's tick, poses and counters (JSON) and the coverage mask (npy).

Both files are written with ``runtime.files.write_verified``: atomically, behind a SHA-256 header,
the file replaced kept as ``NAME.prev``. On load a damaged file is set aside (``NAME.damaged``, one
clear log line) and the previous generation is used, so a restarted simulator (supervisor restart,
``cogmap explore --resume``) goes on from the last good state instead of teleporting the robot back
to its start, which would be a kidnapping the agent never asked for. Only when no intact generation
is left is it an error (``CheckpointError``): the service then stops and says so.
"""

from __future__ import annotations

import io
import json
import logging
from pathlib import Path

import numpy as np

from runtime.files import DamagedFile, read_verified, write_atomic, write_verified
from services.simulator.config import SimulatorConfig
from services.simulator.coverage import Coverage, ceiling_key
from services.simulator.errors import CheckpointError
from services.simulator.lidar import Lidar
from worlds.maps import World
from worlds.visibility import CeilingBuilder

log = logging.getLogger(__name__)

STATE_FILE = "simulator.json"
COVERAGE_FILE = "coverage.npy"


def save(state: dict[str, object], directory: Path, *, with_coverage: bool) -> None:
    """Write ``state`` (from ``Simulator.state()``); the coverage mask only if ``with_coverage``.

    Raises:
        OSError: The folder cannot be written (a full or read-only disk).
    """
    directory.mkdir(parents=True, exist_ok=True)
    scalars = {k: v for k, v in state.items() if k != "coverage_seen"}
    seen = state.get("coverage_seen")
    if with_coverage and isinstance(seen, np.ndarray):
        write_verified(directory / COVERAGE_FILE, lambda f: np.save(f, np.packbits(seen != 0)))
        scalars["coverage_shape"] = list(seen.shape)
    else:
        try:
            previous = read_verified(directory / STATE_FILE)
            if previous is not None:
                scalars["coverage_shape"] = json.loads(previous).get("coverage_shape")
        except (DamagedFile, ValueError):
            pass
    write_verified(directory / STATE_FILE, json.dumps(scalars).encode())


def load(directory: Path) -> dict[str, object] | None:
    """The saved state, or None if there is none.

    Raises:
        CheckpointError: No intact generation of a checkpoint file is left, or it does not parse.
    """
    try:
        payload = read_verified(directory / STATE_FILE)
        if payload is None:
            return None
        state: dict[str, object] = json.loads(payload)
        shape = state.pop("coverage_shape", None)
        bits = read_verified(directory / COVERAGE_FILE) if isinstance(shape, list) else None
        if isinstance(shape, list) and bits is not None:
            dims = tuple(int(n) for n in shape)
            count = int(np.prod(dims))
            state["coverage_seen"] = np.unpackbits(np.load(io.BytesIO(bits)))[:count].reshape(dims).astype(np.uint8)
        return state
    except (DamagedFile, OSError, ValueError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"the simulator checkpoint in {directory} cannot be read: {exc}") from exc


def ceiling_path(directory: Path, key: str) -> Path:
    """Where the ceiling named ``key`` is kept in ``directory``."""
    return directory / f"ceiling-{key}.npy"


def save_ceiling(directory: Path, key: str, mask: np.ndarray) -> None:
    """Keep a coverage ceiling (bit-packed, with its shape) as ``ceiling-<key>.npy`` in ``directory``."""
    directory.mkdir(parents=True, exist_ok=True)
    packed = np.concatenate([np.asarray(mask.shape, dtype=np.uint32).view(np.uint8),
                             np.packbits(np.asarray(mask, dtype=bool))])
    write_atomic(ceiling_path(directory, key), lambda f: np.save(f, packed))


def load_ceiling(directory: Path, key: str, shape: tuple[int, int]) -> np.ndarray | None:
    """The ceiling named ``key`` in ``directory`` if it is there, readable and of ``shape``; else None."""
    path = ceiling_path(directory, key)
    if not path.is_file():
        return None
    try:
        packed = np.load(path)
        dims = tuple(int(n) for n in packed[:8].view(np.uint32))
        if dims != tuple(shape):
            return None
        return np.unpackbits(packed[8:])[:dims[0] * dims[1]].reshape(dims).astype(bool)
    except (OSError, ValueError) as exc:
        log.warning("coverage ceiling %s is unreadable (%s): computing it again", path, exc)
        return None


def ensure_ceiling(world: World, start_xy_m: tuple[float, float], config: SimulatorConfig, directory: Path
                   ) -> tuple[str, float]:
    """The coverage ceiling of one world and start in ``directory``: loaded if there, else computed and kept.

    What a simulator with ``config`` started at ``start_xy_m`` would compute in the background, done
    now (benchmarks run it before their runs, so every run reports the ceiling from its first tick).

    Returns:
        ``(key, ceiling)``: the cache name and the ceiling as a fraction of the reachable area.
    """
    lidar = config.lidar
    beams = Lidar(lidar).full_circle_beams
    coverage = Coverage(world, lidar.range_max_m, start_xy_m=start_xy_m, radius_m=config.body.radius_m)
    key = ceiling_key(world, coverage.reach, spacing_m=config.ceiling_spacing_m, beam_count=beams,
                      range_max_m=lidar.range_max_m)
    mask = load_ceiling(directory, key, world.shape)
    if mask is None:
        builder = CeilingBuilder(world, coverage.reach, spacing_m=config.ceiling_spacing_m,
                                 beam_count=beams, range_max_m=lidar.range_max_m)
        builder.advance()
        mask = builder.mask()
        save_ceiling(directory, key, mask)
    coverage.set_ceiling(mask)
    return key, coverage.ceiling_fraction or 0.0
