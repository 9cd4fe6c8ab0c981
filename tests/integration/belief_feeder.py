"""A belief process for the kill test: restore from a checkpoint folder, then handle recorded observations.

``python -m tests.integration.belief_feeder OBSERVATIONS DIR COMPACT_EVERY``: the observations file
holds length-prefixed msgpack payloads (``schemas.codec``); each one newer than the restored step
goes to ``BeliefHandler.handle`` (the service's handler, checkpoint and all), and the step is printed
once it returned, so the test knows how far the process got before it was killed.
"""

from __future__ import annotations

import struct
import sys
from pathlib import Path

from schemas.codec import decode_body
from schemas.perception import Observation
from services.belief.adapter import BeliefHandler
from services.belief.config import BeliefServiceConfig


def read_observations(path: Path) -> list[Observation]:
    """The observations of a file written by ``write_observations``."""
    data = path.read_bytes()
    out, pos = [], 0
    while pos < len(data):
        (size,) = struct.unpack_from("<I", data, pos)
        out.append(decode_body(data[pos + 4: pos + 4 + size], Observation))
        pos += 4 + size
    return out


def main() -> int:
    observations = read_observations(Path(sys.argv[1]))
    handler = BeliefHandler(BeliefServiceConfig(checkpoint_dir=sys.argv[2], checkpoint_compact_every=int(sys.argv[3])))
    print(f"restored {handler.belief.last_step}", flush=True)
    for obs in observations:
        if obs.step <= handler.belief.last_step:
            continue
        handler.handle(obs)
        print(f"step {obs.step}", flush=True)
    print("done", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
