"""The compiled cell graph (``cellgraph.forward_edges``) is the matrix the numpy construction built."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import csr_matrix

from services.belief import geodesic


def numpy_graph(mask: np.ndarray, cell_m: float) -> csr_matrix:
    """The 8-connected graph of ``mask``'s cells as ``geodesic._grid_graph`` built it before it was compiled."""
    h, w = mask.shape
    idx = np.full(h * w, -1, dtype=np.int64)
    flat = np.flatnonzero(mask.reshape(-1))
    idx[flat] = np.arange(flat.size)
    rr, cc = np.divmod(flat, w)
    n = rr.size
    steps = geodesic._FORWARD
    targets = np.full((n, len(steps)), -1, dtype=np.int64)
    for k, (dr, dc, _) in enumerate(steps):
        r2, c2 = rr + dr, cc + dc
        ok = (r2 < h) & (c2 >= 0) & (c2 < w)
        targets[ok, k] = idx[r2[ok] * w + c2[ok]]
    present = targets >= 0
    weights = np.broadcast_to(np.array([length * cell_m for _, _, length in steps]), targets.shape)
    indptr = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(present.sum(axis=1), out=indptr[1:])
    return csr_matrix((weights[present], targets[present].astype(np.int32), indptr), shape=(n, n))


@pytest.mark.parametrize("seed", range(10))
def test_the_compiled_graph_is_the_numpy_one(seed: int) -> None:
    rng = np.random.default_rng(seed)
    mask = rng.random((int(rng.integers(1, 80)), int(rng.integers(1, 80)))) < rng.uniform(0.0, 1.0)
    h, w = mask.shape
    idx = np.full(h * w, -1, dtype=np.int64)
    flat = np.flatnonzero(mask.reshape(-1))
    idx[flat] = np.arange(flat.size)
    rr, cc = np.divmod(flat, w)
    new = geodesic._grid_graph(idx, rr, cc, h, w, cell_m=0.15)
    old = numpy_graph(mask, 0.15)
    for name in ("indptr", "indices", "data"):
        a, b = getattr(new, name), getattr(old, name)
        assert a.dtype == b.dtype, name
        np.testing.assert_array_equal(a, b, err_msg=name)


@pytest.mark.parametrize("seed", range(16))
def test_the_compiled_components_are_ndimage_labels(seed: int) -> None:
    from scipy import ndimage

    from services.belief import cellgraph

    rng = np.random.default_rng(100 + seed)
    thin = seed % 4 == 0  # a column or two: the row above wraps
    shape = (int(rng.integers(1, 40)), 1 + seed % 3) if thin else (int(rng.integers(1, 70)), int(rng.integers(1, 70)))
    mask = rng.random(shape) < rng.uniform(0.05, 0.9)
    labels, _ = ndimage.label(mask, structure=np.ones((3, 3), dtype=bool))  # pyright: ignore[reportGeneralTypeIssues]
    count = int(labels.max())
    cells, starts = cellgraph.components8(mask)
    assert len(starts) == count + 1
    for g in range(count):
        np.testing.assert_array_equal(cells[starts[g]:starts[g + 1]], np.flatnonzero(labels.reshape(-1) == g + 1))


@pytest.mark.parametrize("seed", range(8))
def test_the_compiled_central_cell_is_the_numpy_one(seed: int) -> None:
    from services.belief import cellgraph

    rng = np.random.default_rng(200 + seed)
    w = int(rng.integers(1, 50))
    members = rng.choice(w * 40, size=int(rng.integers(1, min(200, w * 40) + 1)), replace=False).astype(np.int64)
    mr, mc = np.divmod(members, w)
    far = (mr - float(mr.sum()) / members.size) ** 2 + (mc - float(mc.sum()) / members.size) ** 2
    assert cellgraph.central_cell(members, w) == int(members[far == far.min()].min())
    assert cellgraph.central_cell(np.sort(members), w) == int(members[far == far.min()].min())
