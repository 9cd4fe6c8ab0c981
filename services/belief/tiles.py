"""The 8-connected components ``frontiers.frontier_regions`` needs, kept per tile of the grid between sweeps.

Pure: numpy, OpenCV and numba. ``frontier_regions`` wants the passable cells 8-connected to the
robot's (*reachable*) and the 8-connected clusters of the reachable cells of the frontier band. A
flood fill and a labelling of the whole seen window did that every step: ~10 ms at 10,000 places,
for a sweep that changes a few tiles. Here the grid is cut into square tiles of ``TILE_CELLS`` a
side; each tile keeps the components of the passable cells inside it (``labels``: dense) and those
of the passable band cells (sparse: their cells and labels), and two tiles side by side (or corner
to corner) keep the pairs of their components that touch across the border (``_links``). A sweep
re-labels only the tiles where the masks changed (``update_tiles``); the components of the whole
grid are then the tiles' components joined along those pairs (a union-find over a few thousand
nodes, ``_roots``).

Why the clusters of the reachable band cells are the clusters of the passable band cells that hold
one reachable cell: a cluster of 8-connected passable cells lies wholly inside one 8-connected
component of the passable cells, so it is either all reachable or not at all; and the reachable band
cells' clusters are exactly those of the band cells of the reachable component.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
from numba import njit

from services.belief.graph import BoolArray, IntArray

TILE_CELLS = 128
"""Side of a tile, cells (at most 256: a tile's labels fit 16 bits)."""

Box = tuple[int, int, int, int]
"""``(row0, row1, col0, col1)``, half-open, grid cells."""

_DIRECTIONS = ((0, 1), (1, 0), (1, 1), (1, -1))
"""The neighbour tiles a tile keeps the links to: east, south, south-east, south-west."""

U16 = npt.NDArray[np.uint16]


@dataclass(frozen=True, slots=True)
class Tile:
    """The components of one mask inside one tile (never mutated).

    Attributes:
        count: Components, labelled 1 to ``count`` (0: not in the mask).
        top: Labels of the tile's first row.
        bottom: Of its last row.
        left: Of its first column.
        right: Of its last column.
        dense: Shape of the tile: every cell's label (the passable cells' tiles), else None.
        cells: Tile-local flat index of every cell of the mask, raster order (the band's tiles).
        labels: Label of each of ``cells``.
        sizes: Shape (count + 1,): cells per label (``sizes[0]`` unused).
        parent: Shape (count + 1,): the label, in the passable cells' tile, of the component each
            band component lies in (the band's tiles).
    """

    count: int
    top: U16
    bottom: U16
    left: U16
    right: U16
    dense: U16 | None = None
    cells: npt.NDArray[np.int32] | None = None
    labels: U16 | None = None
    sizes: IntArray | None = None
    parent: IntArray | None = None


@dataclass(frozen=True, slots=True)
class FrontierTiles:
    """The per-tile components of the passable cells (``ok``) and of the passable band cells (``band``).

    Attributes:
        shape: The grid's shape.
        side: Tile side, cells.
        ok: Per tile (row-major over the tiles), its ``Tile`` of the passable cells, None when none.
        band: Per tile, its ``Tile`` of the passable band cells, None when none.
        ok_links: Per tile and direction (``_DIRECTIONS``), shape (k, 2): the label pairs (this
            tile's, the neighbour's) that touch, None when none.
        band_links: Likewise for the band.
    """

    shape: tuple[int, int]
    side: int
    ok: tuple[Tile | None, ...]
    band: tuple[Tile | None, ...]
    ok_links: tuple[IntArray | None, ...]
    band_links: tuple[IntArray | None, ...]

    @property
    def tile_cols(self) -> int:
        """Tiles per row of tiles."""
        return -(-self.shape[1] // self.side)

    def box_of(self, t: int) -> Box:
        """The grid box of tile ``t``."""
        ti, tj = divmod(t, self.tile_cols)
        s = self.side
        return ti * s, min(self.shape[0], (ti + 1) * s), tj * s, min(self.shape[1], (tj + 1) * s)


def _label(mask: BoolArray) -> tuple[int, U16]:
    """``(components, labels)`` of the 8-connected components of ``mask``."""
    n, labels = cv2.connectedComponents(np.ascontiguousarray(mask).view(np.uint8), connectivity=8, ltype=cv2.CV_16U)
    return int(n) - 1, np.asarray(labels, dtype=np.uint16)


def _ok_tile(passable: BoolArray, box: Box) -> Tile | None:
    r0, r1, c0, c1 = box
    sub = passable[r0:r1, c0:c1]
    if not sub.any():
        return None
    n, lab = _label(sub)
    lab.setflags(write=False)
    return Tile(n, lab[0], lab[-1], lab[:, 0], lab[:, -1], dense=lab)


def _band_tile(passable: BoolArray, band: BoolArray, box: Box, ok: Tile | None) -> Tile | None:
    r0, r1, c0, c1 = box
    sub = passable[r0:r1, c0:c1] & band[r0:r1, c0:c1]
    if ok is None or not sub.any():
        return None
    assert ok.dense is not None
    n, lab = _label(sub)
    flat = lab.reshape(-1)
    cells = np.flatnonzero(flat)
    labels = flat[cells]
    parent = np.zeros(n + 1, dtype=np.int64)
    parent[labels] = ok.dense.reshape(-1)[cells]  # every cell of a band component lies in the same ok component
    return Tile(n, lab[0].copy(), lab[-1].copy(), lab[:, 0].copy(), lab[:, -1].copy(), cells=cells.astype(np.int32),
                labels=labels, sizes=np.bincount(labels, minlength=n + 1).astype(np.int64), parent=parent)


@njit(cache=True, nogil=True, fastmath=False)
def _touching(here: U16, there: U16) -> IntArray:  # pragma: no cover - compiled
    n = min(here.shape[0], there.shape[0])
    codes = np.empty(3 * n, dtype=np.int64)
    m = 0
    for i in range(n):
        a = np.int64(here[i])
        if a == 0:
            continue
        for j in range(max(0, i - 1), min(n, i + 2)):
            b = np.int64(there[j])
            if b != 0:
                codes[m] = a * 65536 + b
                m += 1
    codes = np.unique(codes[:m])
    out = np.empty((codes.shape[0], 2), dtype=np.int64)
    for k in range(codes.shape[0]):
        out[k, 0] = codes[k] // 65536
        out[k, 1] = codes[k] % 65536
    return out


def _pairs(here: U16, there: U16) -> IntArray | None:
    """The label pairs of two border lines that touch (8-connected: the same index or one off), compiled.

    A numpy version (three shifted comparisons, ``np.unique``) spent 50 us a pair of tiles, 4 ms a sweep.
    """
    pairs = _touching(np.ascontiguousarray(here), np.ascontiguousarray(there))
    return pairs if len(pairs) else None


def _link(a: Tile | None, b: Tile | None, direction: int) -> IntArray | None:
    """The pairs of ``a``'s and its neighbour ``b``'s labels that touch (``direction`` of ``_DIRECTIONS``)."""
    if a is None or b is None:
        return None
    if direction == 0:
        return _pairs(a.right, b.left)
    if direction == 1:
        return _pairs(a.bottom, b.top)
    if direction == 2:
        return _pairs(a.bottom[-1:], b.top[:1])
    return _pairs(a.bottom[:1], b.top[-1:])


def _neighbour(t: int, direction: int, rows: int, cols: int) -> int:
    """The tile ``direction`` of tile ``t`` (-1 off the grid)."""
    ti, tj = divmod(t, cols)
    dr, dc = _DIRECTIONS[direction]
    ni, nj = ti + dr, tj + dc
    return ni * cols + nj if 0 <= ni < rows and 0 <= nj < cols else -1


def _relinked(tiles: tuple[Tile | None, ...], links: list[IntArray | None], redo: set[int], rows: int,
              cols: int) -> None:
    """Recompute, in place, every link of a tile in ``redo`` and every link into one."""
    pending: set[tuple[int, int]] = set()
    for t in redo:
        for d in range(4):
            pending.add((t, d))
            ti, tj = divmod(t, cols)
            dr, dc = _DIRECTIONS[d]
            si, sj = ti - dr, tj - dc  # the tile whose link in direction d points at t
            if 0 <= si < rows and 0 <= sj < cols:
                pending.add((si * cols + sj, d))
    for t, d in pending:
        nb = _neighbour(t, d, rows, cols)
        links[t * 4 + d] = _link(tiles[t], tiles[nb], d) if nb >= 0 else None


def _tiles_of(box: Box, side: int, shape: tuple[int, int]) -> set[int]:
    """The tiles a box touches."""
    r0, r1, c0, c1 = box
    if r0 >= r1 or c0 >= c1:
        return set()
    cols = -(-shape[1] // side)
    return {ti * cols + tj for ti in range(r0 // side, (r1 - 1) // side + 1)
            for tj in range(c0 // side, (c1 - 1) // side + 1)}


def build_tiles(passable: BoolArray, band: BoolArray, *, side: int = TILE_CELLS) -> FrontierTiles:
    """The tiles of the whole grid (``passable`` and ``band`` of the grid's shape).

    Raises:
        ValueError: ``side`` is not in 1-256 (a tile's labels must fit 16 bits).
    """
    if not 1 <= side <= 256:
        raise ValueError(f"tile side {side} cells, expected 1 to 256")
    shape = (int(passable.shape[0]), int(passable.shape[1]))
    rows, cols = -(-shape[0] // side), -(-shape[1] // side)
    empty = FrontierTiles(shape, side, (None,) * (rows * cols), (None,) * (rows * cols), (None,) * (rows * cols * 4),
                          (None,) * (rows * cols * 4))
    return update_tiles(empty, passable, band, ok_box=(0, shape[0], 0, shape[1]), band_box=(0, 0, 0, 0))


def update_tiles(old: FrontierTiles, passable: BoolArray, band: BoolArray, *, ok_box: Box, band_box: Box,
                 was: tuple[BoolArray, BoolArray] | None = None) -> FrontierTiles:
    """``old`` with the tiles redone where ``passable`` may differ (``ok_box``) or ``band`` may (``band_box``).

    The band's tiles are redone in both boxes (they hold passable band cells), and where the
    passable cells' tile was redone (its labels are the band components' parents). ``was``: the
    ``(passable, band)`` ``old`` describes; a tile of the boxes whose cells are the same there is kept
    (a sweep's boxes are its reach grown by the masks' reach: most of their tiles keep their cells).
    """
    shape, side = old.shape, old.side
    rows, cols = -(-shape[0] // side), -(-shape[1] // side)
    ok, bands = list(old.ok), list(old.band)
    redo_ok: set[int] = set()
    for t in _tiles_of(ok_box, side, shape):
        r0, r1, c0, c1 = old.box_of(t)
        if was is None or not np.array_equal(was[0][r0:r1, c0:c1], passable[r0:r1, c0:c1]):
            redo_ok.add(t)
            ok[t] = _ok_tile(passable, (r0, r1, c0, c1))
    redo_band: set[int] = set()
    for t in redo_ok | _tiles_of(band_box, side, shape):
        r0, r1, c0, c1 = old.box_of(t)
        if (was is None or t in redo_ok
                or not np.array_equal(was[1][r0:r1, c0:c1] & was[0][r0:r1, c0:c1],
                                      band[r0:r1, c0:c1] & passable[r0:r1, c0:c1])):
            redo_band.add(t)
            bands[t] = _band_tile(passable, band, (r0, r1, c0, c1), ok[t])
    ok_t, band_t = tuple(ok), tuple(bands)
    ok_links, band_links = list(old.ok_links), list(old.band_links)
    _relinked(ok_t, ok_links, redo_ok, rows, cols)
    _relinked(band_t, band_links, redo_band, rows, cols)
    return FrontierTiles(shape, side, ok_t, band_t, tuple(ok_links), tuple(band_links))


@njit(cache=True, nogil=True, fastmath=False)
def _roots(n: int, a: IntArray, b: IntArray) -> IntArray:  # pragma: no cover - compiled
    """The least node of the component of every node of the graph of ``n`` nodes and edges ``a[k]``-``b[k]``."""
    parent = np.arange(n)
    for k in range(a.shape[0]):
        x = a[k]
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        y = b[k]
        while parent[y] != y:
            parent[y] = parent[parent[y]]
            y = parent[y]
        if x < y:
            parent[y] = x
        elif y < x:
            parent[x] = y
    for i in range(n):  # a parent is never after its child: one pass in order flattens
        parent[i] = parent[parent[i]]
    return parent


def warm_up() -> None:
    """Compile the kernels now, or load them from numba's cache (14 ms).

    A fresh machine spent 3-5 s compiling them at the step the grid first reached
    ``gridstate.TILED_FROM_CELLS``, in the middle of an exploration.
    """
    _touching(np.zeros(1, dtype=np.uint16), np.zeros(1, dtype=np.uint16))
    _roots(1, np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))


@dataclass(frozen=True, slots=True)
class Joined:
    """The components of one mask over the whole grid: the tiles' components joined.

    Attributes:
        offsets: Shape (tiles + 1,): the node of label 1 of each tile (a tile's labels are
            consecutive nodes; ``offsets[-1]`` nodes in all).
        roots: Per node, the least node of its component (the component's identity).
    """

    offsets: IntArray
    roots: IntArray

    def node(self, t: int, label: int) -> int:
        """The node of ``label`` of tile ``t``."""
        return int(self.offsets[t]) + label - 1


def join(tiles: tuple[Tile | None, ...], links: tuple[IntArray | None, ...], cols: int) -> Joined:
    """The components of the whole grid: the tiles' components joined along their links (``cols`` tiles a row)."""
    counts = np.array([0 if t is None else t.count for t in tiles], dtype=np.int64)
    offsets = np.zeros(len(tiles) + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    kept = [k for k, lk in enumerate(links) if lk is not None]
    n = int(offsets[-1])
    if not kept:
        return Joined(offsets, np.arange(n, dtype=np.int64))
    pairs = np.concatenate([links[k] for k in kept])  # type: ignore[misc]
    lengths = np.array([len(links[k]) for k in kept], dtype=np.int64)  # type: ignore[arg-type]
    index = np.repeat(np.array(kept, dtype=np.int64), lengths)
    here, direction = np.divmod(index, 4)
    step = np.array([dr * cols + dc for dr, dc in _DIRECTIONS], dtype=np.int64)
    there = here + step[direction]
    a = offsets[here] + pairs[:, 0] - 1
    b = offsets[there] + pairs[:, 1] - 1
    return Joined(offsets, _roots(n, a, b))


class TiledReach:
    """A window of the reachable cells (``frontiers.Frontiers.reachable``), made from the tiles when asked for.

    Indexed like the boolean array it stands for (``[r, c]``, or slices of step 1: a copy), with
    that array's ``shape``; ``np.asarray`` makes the whole window.
    """

    def __init__(self, tiles: FrontierTiles, ok: Joined, root: int, window: Box) -> None:
        self._tiles, self._ok, self._root = tiles, ok, root
        self._window = window
        self._luts: dict[int, BoolArray] = {}

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) of the window."""
        r0, r1, c0, c1 = self._window
        return r1 - r0, c1 - c0

    def _lut(self, t: int) -> BoolArray:
        lut = self._luts.get(t)
        if lut is None:
            tile = self._tiles.ok[t]
            count = 0 if tile is None else tile.count
            lut = np.zeros(count + 1, dtype=bool)
            start = int(self._ok.offsets[t])
            lut[1:] = self._ok.roots[start:start + count] == self._root
            self._luts[t] = lut
        return lut

    def box(self, r0: int, r1: int, c0: int, c1: int) -> BoolArray:
        """The reachable cells of the grid box ``[r0, r1) x [c0, c1)`` (inside the window)."""
        out = np.zeros((max(0, r1 - r0), max(0, c1 - c0)), dtype=bool)
        tiles = self._tiles
        for t in sorted(_tiles_of((r0, r1, c0, c1), tiles.side, tiles.shape)):
            tile = tiles.ok[t]
            if tile is None:
                continue
            assert tile.dense is not None
            b0, b1, a0, a1 = tiles.box_of(t)
            i0, i1, j0, j1 = max(r0, b0), min(r1, b1), max(c0, a0), min(c1, a1)
            lut = self._lut(t)
            labels = tile.dense[i0 - b0:i1 - b0, j0 - a0:j1 - a0]
            if lut[1:].all():  # the common tile: all its components reachable (or none)
                out[i0 - r0:i1 - r0, j0 - c0:j1 - c0] = labels != 0
            elif lut.any():
                out[i0 - r0:i1 - r0, j0 - c0:j1 - c0] = lut[labels]
        return out

    def __getitem__(self, key: tuple[Any, Any]) -> Any:
        rows, cols = key
        h, w = self.shape
        wr, _, wc, _ = self._window
        if isinstance(rows, slice) and isinstance(cols, slice):
            i0, i1, si = rows.indices(h)
            j0, j1, sj = cols.indices(w)
            if si != 1 or sj != 1:
                raise IndexError("only slices of step 1")
            return self.box(wr + i0, wr + max(i0, i1), wc + j0, wc + max(j0, j1))
        r, c = int(rows), int(cols)  # type: ignore[arg-type]  # a cell, not a slice
        if not (0 <= r < h and 0 <= c < w):
            raise IndexError(f"cell {(r, c)} outside the window {self.shape}")
        tiles = self._tiles
        side = tiles.side
        t = ((wr + r) // side) * tiles.tile_cols + (wc + c) // side
        tile = tiles.ok[t]
        if tile is None:
            return False
        assert tile.dense is not None
        return bool(self._lut(t)[tile.dense[(wr + r) % side, (wc + c) % side]])

    def __array__(self, dtype: Any = None, copy: Any = None) -> BoolArray:
        r0, r1, c0, c1 = self._window
        whole = self.box(r0, r1, c0, c1)
        return whole if dtype is None else whole.astype(dtype)


def reachable_clusters(tiles: FrontierTiles, row: int, col: int, window: Box, *, min_cells: int,
                       most: int | None) -> tuple[TiledReach, list[IntArray]]:
    """The reachable cells (from the passable cell ``(row, col)``) and the clusters ``frontier_regions`` keeps.

    Args:
        tiles: The grid's tiles.
        row: Grid row of the robot's passable cell.
        col: Its column.
        window: The grid box the clusters' cells are numbered in (flat, raster order); it holds
            every passable cell.
        min_cells: Smallest cluster kept.
        most: At most this many clusters (None: all).

    Returns:
        The reachable cells of the window, and the kept clusters of reachable band cells, largest
        first (clusters of one size in the order of their first cell), as ``frontiers._clusters_by_size``
        gives them: each one's window-flat cells, but not in raster order (the caller's use does not
        depend on the order).
    """
    cols = tiles.tile_cols
    side = tiles.side
    ok = join(tiles.ok, tiles.ok_links, cols)
    t = (row // side) * cols + col // side
    own = tiles.ok[t]
    assert own is not None and own.dense is not None
    b0, _, a0, _ = tiles.box_of(t)
    root = int(ok.roots[ok.node(t, int(own.dense[row - b0, col - a0]))])
    reach = TiledReach(tiles, ok, root, window)
    band = join(tiles.band, tiles.band_links, cols)
    n = int(band.offsets[-1])
    if n == 0:
        return reach, []
    present = [k for k, tile in enumerate(tiles.band) if tile is not None]
    counts = np.diff(band.offsets)
    tile_of = np.repeat(np.arange(len(tiles.band), dtype=np.int64), counts)
    parent = np.concatenate([tiles.band[k].parent[1:] for k in present])  # type: ignore[union-attr, index]
    sizes = np.concatenate([tiles.band[k].sizes[1:] for k in present])  # type: ignore[union-attr, index]
    reachable = ok.roots[ok.offsets[tile_of] + parent - 1] == root
    total = np.bincount(band.roots[reachable], weights=sizes[reachable], minlength=n).astype(np.int64)
    clusters = np.flatnonzero(total >= max(1, min_cells))
    if clusters.size == 0:
        return reach, []
    if most is not None and clusters.size > most:
        cut = np.sort(total[clusters])[::-1][most - 1] if most > 0 else np.iinfo(np.int64).max
        clusters = clusters[total[clusters] >= cut]
    if clusters.size == 0:
        return reach, []
    which = np.full(n, -1, dtype=np.int64)
    which[clusters] = np.arange(clusters.size)
    node_cluster = np.where(reachable, which[band.roots], -1)
    wr0, wr1, wc0, wc1 = window
    width = wc1 - wc0
    ids, cells = [], []
    for k in np.unique(tile_of[node_cluster >= 0]).tolist():
        tile = tiles.band[k]
        assert tile is not None and tile.cells is not None and tile.labels is not None
        start = int(band.offsets[k])
        lut = np.concatenate([[-1], node_cluster[start:start + tile.count]])
        of = lut[tile.labels]
        sel = of >= 0
        b0, b1, a0, a1 = tiles.box_of(k)
        lr, lc = np.divmod(tile.cells[sel].astype(np.int64), a1 - a0)
        ids.append(of[sel])
        cells.append((lr + b0 - wr0) * width + (lc + a0 - wc0))
    cid, flat = np.concatenate(ids), np.concatenate(cells)
    key = cid.astype(np.int16) if clusters.size < 2**15 else cid
    order = np.argsort(key, kind="stable")  # grouped by cluster (a radix sort), not sorted within
    cid, flat = cid[order], flat[order]
    starts = np.searchsorted(cid, np.arange(clusters.size + 1))
    members = [flat[starts[i]:starts[i + 1]] for i in range(clusters.size)]
    firsts = np.array([m.min() for m in members], dtype=np.int64)
    ranked = np.lexsort((firsts, -total[clusters]))
    if most is not None:
        ranked = ranked[:most]
    return reach, [members[i] for i in ranked.tolist()]
