"""How a world looks in the cameras: one label per tall solid cell and a colour and texture per label.

Pure: arrays in, arrays out. Listed objects (their convex hulls) get their own label, the remaining
tall solid cells one per connected component; ``Appearance`` is what the camera renders for a label.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, cast

import cv2
import numpy as np
import numpy.typing as npt

BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int32]


@dataclass(frozen=True)
class Appearance:
    """How one label looks in the cameras: a BGR colour in [0, 255] and a texture pattern.

    Attributes:
        name: Object name (``wall``, a model name, or ``component 7``).
        colour_bgr: Base colour, shape (3,).
        pattern: Texture kind: 0 plain panels, 1 vertical stripes, 2 horizontal bands, 3 checks.
        period_m: Spatial period of the texture, metres.
    """

    name: str
    colour_bgr: tuple[float, float, float]
    pattern: int
    period_m: float


_LABEL_PROPAGATION_M = 0.3


def _appearance(label: int, name: str, *, wall: bool) -> Appearance:
    """A deterministic, distinct look for a label (golden-ratio hues, pattern by label)."""
    if wall:
        return Appearance(name=name, colour_bgr=(150.0, 160.0, 170.0), pattern=0, period_m=1.0)
    hue = (label * 0.618033988749895) % 1.0
    hsv = np.array([[[hue * 180.0, 150 + 80 * ((label * 7) % 3) / 2, 210]]], dtype=np.float32)
    bgr = cv2.cvtColor(hsv.astype(np.uint8), cv2.COLOR_HSV2BGR)[0, 0].astype(float)
    return Appearance(name=name, colour_bgr=(bgr[0], bgr[1], bgr[2]), pattern=1 + label % 3,
                      period_m=0.15 + 0.1 * (label % 4))


def _hull_pixels(hull: list[list[float]], *, origin: tuple[float, float], res: float, rows: int) -> np.ndarray:
    pts = np.asarray(hull, dtype=np.float64)
    cols = (pts[:, 0] - origin[0]) / res
    rws = rows - (pts[:, 1] - origin[1]) / res
    return np.round(np.stack([cols, rws], axis=1) - 0.5).astype(np.int32)


def label_objects(tall_solid: BoolArray, objects: list[dict[str, Any]], *, origin: tuple[float, float],
                  res: float) -> tuple[IntArray, tuple[Appearance, ...]]:
    """Label tall solid cells: one label per listed object (by hull), the rest by connected component.

    Cells within 0.3 m of an object's hull (its upper parts, e.g. rack boards) take its label, unless
    the object is marked ``exact`` (generated worlds: the hull is the whole object, and the wall next
    to a desk stays wall).

    Args:
        tall_solid: Tall-band solid mask, shape (rows, cols).
        objects: Entries of a ``*_objects.json`` (``name``, ``in_band``, ``wall``, ``hull`` in metres,
            optional ``exact``).
        origin: World ``(x, y)`` of the grid's lower-left corner, metres.
        res: Cell size, metres.

    Returns:
        ``(labels, appearances)``: int32 labels (0 on free cells) and one ``Appearance`` per label.
    """
    rows = tall_solid.shape[0]
    labels = np.zeros(tall_solid.shape, dtype=np.int32)
    looks: list[Appearance] = [Appearance("free", (0.0, 0.0, 0.0), 0, 1.0)]
    exact: set[int] = set()
    for obj in objects:
        hull = obj.get("hull")
        if not obj.get("in_band") or obj.get("wall") or not hull or len(hull) < 3:
            continue
        # Fill the hull in its bounding window only: generated worlds list thousands of objects.
        pixels = _hull_pixels(hull, origin=origin, res=res, rows=rows)
        c0, r0 = np.maximum(pixels.min(axis=0), 0)
        c1, r1 = np.minimum(pixels.max(axis=0) + 1, (tall_solid.shape[1], tall_solid.shape[0]))
        if c0 >= c1 or r0 >= r1:
            continue
        mask = np.zeros((r1 - r0, c1 - c0), dtype=np.uint8)
        cv2.fillPoly(mask, [pixels - np.array([c0, r0], dtype=np.int32)], 1)
        window = (slice(r0, r1), slice(c0, c1))
        cells = (mask > 0) & tall_solid[window] & (labels[window] == 0)
        if not np.any(cells):
            continue
        label = len(looks)
        labels[window][cells] = label
        if obj.get("exact"):
            exact.add(label)
        looks.append(_appearance(label, str(obj.get("name", f"object {label}")), wall=False))
    growing = [k for k in range(1, len(looks)) if k not in exact]
    if growing:
        from scipy import ndimage  # only for worlds with object labels: keeps `cogmap` quick to start

        sources = np.isin(labels, growing)
        distance, (near_r, near_c) = cast(tuple[np.ndarray, np.ndarray],
                                          ndimage.distance_transform_edt(~sources, return_indices=True))
        grow = tall_solid & (labels == 0) & (distance * res <= _LABEL_PROPAGATION_M)
        labels[grow] = labels[near_r[grow], near_c[grow]]
    count, components = cv2.connectedComponents((tall_solid & (labels == 0)).astype(np.uint8), connectivity=8)
    sizes = np.bincount(components.ravel(), minlength=count)
    biggest = int(np.argmax(sizes[1:]) + 1) if count > 1 else 0
    for comp in range(1, count):
        label = len(looks)
        labels[components == comp] = label
        wall = comp == biggest
        looks.append(_appearance(label, "wall" if wall else f"component {comp}", wall=wall))
    return labels, tuple(looks)
