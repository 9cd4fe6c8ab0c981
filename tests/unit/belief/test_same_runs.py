"""The same observations give the same map and the same decisions as before issue 14's rewrites.

``tests/unit/golden_runs.py`` digests, step by step, everything the belief and the planner published
(``MapUpdate``, ``BeliefState``, ``Decision``) in in-process explorations with real lidar sweeps;
``data/golden_runs.json`` holds the digests of the code before the journal, the compiled ray
casting and the incremental updates (main at 892ace0), then regenerated for issue 12's changes of
behaviour (0.05 m grid, passage, novelty's opaque disc, local mass) by ``python -m
tests.unit.golden_runs``. Today's code must give the same digests at every
step; a change meant to alter behaviour regenerates them and says so in its commit. The runs are
made in a fresh interpreter without NumPy's and OpenCV's AVX-512 paths, so that the digests are the
same on every x86-64 CPU (``golden_runs.PORTABLE_FLOATS``).
"""

from __future__ import annotations

import json

import pytest

from tests.unit.golden_runs import GOLDEN, portable_digests


@pytest.mark.timeout(900)
@pytest.mark.parametrize("world", ["warehouse_large", "office"])
def test_explorations_publish_what_they_did_before(world: str) -> None:
    golden = json.loads(GOLDEN.read_text())[world]
    now = portable_digests(world, len(golden))
    first = next((k for k, (a, b) in enumerate(zip(now, golden, strict=False)) if a != b), None)
    assert first is None, f"{world}: step {first} differs"
    assert len(now) == len(golden)
