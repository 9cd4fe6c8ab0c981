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

from runtime.files import DamagedFile, read_verified, write_verified
from services.simulator.errors import CheckpointError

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
