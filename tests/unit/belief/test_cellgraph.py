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
