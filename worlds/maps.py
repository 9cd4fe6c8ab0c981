"""Worlds from ROS ``map_server`` maps: occupancy grids, object labels, static geometry, start poses.

A world is two height bands on one grid (see ``worlds/SOURCES.md``): the low band (robot body and
lidar) and the tall band (what a camera at 0.25 m sees), plus one label per tall solid cell so that
each object gets its own look. Everything that is not free is solid. Grids are stored in image
orientation: row 0 is the top of the image, the largest world y.

This module reads files (yaml, images, json, toml) and builds plain arrays; it knows nothing of
physics or the bus.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
import yaml

from worlds.errors import WorldError
from worlds.looks import Appearance, label_objects

WORLDS_DIR = Path(__file__).resolve().parent / "data"
WORLD_NAMES = ("warehouse_mini", "warehouse_small", "warehouse_large", "aws_small_warehouse_slam", "bookstore",
               "depot")
STARTS_FILE = WORLDS_DIR / "starts.toml"
STARTS_NAME = "starts.toml"
# The mini and small warehouses are windows of the large one, in the same world frame.
_OBJECT_FILES = {
    "warehouse_mini": "warehouse_large_objects.json",
    "warehouse_small": "warehouse_large_objects.json",
    "warehouse_large": "warehouse_large_objects.json",
}
# SOURCES.md: the SLAM map's stated origin is off by about (+0.10, +0.15) m; this aligns it with the
# geometry maps' world frame.
_ORIGIN_FIXES = {"aws_small_warehouse_slam": (-6.90, -10.35)}
START_CLEARANCE_M = 0.5
MAX_MAP_CELLS = 25_000_000
"""Largest map image accepted, cells (5,000 x 5,000: 250 m square at 0.05 m). Everything built from a map
(distance fields, coverage, ray casting) grows with it: a 20,000 x 20,000 image took 13 GB and failed."""

BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int32]
FloatArray = npt.NDArray[np.float64]
Pose = tuple[float, float, float]


@dataclass(frozen=True)
class MapInfo:
    """The fields of a map_server yaml (missing optional fields take ROS defaults)."""

    image: Path
    resolution_m: float
    origin_x_m: float
    origin_y_m: float
    negate: bool = False
    occupied_thresh: float = 0.65
    free_thresh: float = 0.196


@dataclass(frozen=True)
class World:
    """One world: grids, geometry-independent facts and helpers. Arrays are read-only.

    Attributes:
        name: World name (a shipped name or the yaml's stem).
        resolution_m: Cell size, metres.
        origin_x_m: World x of the image's left edge.
        origin_y_m: World y of the image's bottom edge.
        solid: Low band, shape (rows, cols), True where the robot and lidar are blocked.
        tall_solid: Tall band (camera), same shape; contains ``solid``.
        labels: Object label of each tall solid cell (0 on free cells), same shape, int32.
        appearances: Look of each label; index 0 (free) is unused.
        starts: Start poses of ``starts.toml`` for this world (may be empty).
        clearance: Distance of each free cell centre to the nearest solid cell (m), 0 on solid.
    """

    name: str
    resolution_m: float
    origin_x_m: float
    origin_y_m: float
    solid: BoolArray
    tall_solid: BoolArray
    labels: IntArray
    appearances: tuple[Appearance, ...]
    starts: tuple[Pose, ...] = ()
    clearance: FloatArray = field(default_factory=lambda: np.zeros((0, 0)))

    @property
    def shape(self) -> tuple[int, int]:
        """Grid shape ``(rows, cols)``."""
        return (int(self.solid.shape[0]), int(self.solid.shape[1]))

    @property
    def free(self) -> BoolArray:
        """Free cells of the low band, shape (rows, cols)."""
        return ~self.solid

    @property
    def free_area_m2(self) -> float:
        """Free area of the low band, m²."""
        return float(np.count_nonzero(~self.solid)) * self.resolution_m**2

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(x_min, y_min, x_max, y_max)`` of the grid, metres."""
        rows, cols = self.shape
        return (self.origin_x_m, self.origin_y_m, self.origin_x_m + cols * self.resolution_m,
                self.origin_y_m + rows * self.resolution_m)

    def cell_of(self, x_m: float, y_m: float) -> tuple[int, int]:
        """The ``(row, col)`` of the cell holding a world point (may lie outside the grid)."""
        col = math.floor((x_m - self.origin_x_m) / self.resolution_m)
        row = self.shape[0] - 1 - math.floor((y_m - self.origin_y_m) / self.resolution_m)
        return row, col

    def cell_center(self, row: int, col: int) -> tuple[float, float]:
        """World ``(x, y)`` of the centre of cell ``(row, col)``, metres."""
        x = self.origin_x_m + (col + 0.5) * self.resolution_m
        y = self.origin_y_m + (self.shape[0] - row - 0.5) * self.resolution_m
        return x, y

    def in_bounds(self, row: int, col: int) -> bool:
        """Whether ``(row, col)`` is a cell of the grid."""
        return 0 <= row < self.shape[0] and 0 <= col < self.shape[1]

    def is_free(self, x_m: float, y_m: float) -> bool:
        """Whether the world point lies in a free low-band cell (outside the grid is not free)."""
        row, col = self.cell_of(x_m, y_m)
        return self.in_bounds(row, col) and not bool(self.solid[row, col])

    def clearance_m(self, x_m: float, y_m: float) -> float:
        """Distance from the cell of a world point to the nearest solid cell, metres (0 if solid)."""
        row, col = self.cell_of(x_m, y_m)
        if not self.in_bounds(row, col):
            return 0.0
        return float(self.clearance[row, col])


def _number(path: Path, fields: dict[Any, Any], key: str, default: float | None = None) -> float:
    """``fields[key]`` as a finite float (``default`` when absent), or a ``WorldError`` naming the key.

    A quoted number (``resolution: "0.05"``) is accepted, as the ROS loader's ``as<double>`` does.
    """
    value = fields.get(key, default)
    if value is None:
        raise WorldError(f"{path}: a map yaml needs {key!r} (found {sorted(map(str, fields))})")
    number = float("nan")
    if isinstance(value, int | float) and not isinstance(value, bool):
        number = float(value)
    elif isinstance(value, str):
        try:
            number = float(value)
        except ValueError:
            pass
    if not math.isfinite(number):
        raise WorldError(f"{path}: {key} must be a number, got {value!r}")
    return number


def read_map_yaml(path: Path) -> MapInfo:
    """Parse a ROS map_server yaml with ``yaml.safe_load``; missing optional fields take ROS defaults.

    Fields: ``image`` and ``resolution`` (required), ``origin`` ``[x, y]`` or ``[x, y, yaw]`` (default
    ``[0, 0, 0]``; a non-zero yaw is not supported), ``negate`` (0), ``occupied_thresh`` (0.65),
    ``free_thresh`` (0.196) and ``mode`` (``trinary`` or ``scale``; ``raw`` is not supported).

    Raises:
        WorldError: the file is missing or not yaml, not a mapping, or a field is missing or malformed
            (the message is one line naming the file and the field).
    """
    try:
        fields = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise WorldError(f"cannot read map yaml {path}: {exc.strerror or exc}") from exc
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or type(exc).__name__
        raise WorldError(f"{path}: not valid yaml{where}: {problem}") from exc
    if not isinstance(fields, dict):
        raise WorldError(f"{path}: a map yaml is a mapping of fields (image, resolution, origin, ...), "
                         f"got {type(fields).__name__}")
    image_name = fields.get("image")
    if image_name is None:
        raise WorldError(f"{path}: a map yaml needs 'image' (found {sorted(map(str, fields))})")
    if not isinstance(image_name, str) or not image_name.strip():
        raise WorldError(f"{path}: image must be a file name, got {image_name!r}")
    resolution = _number(path, fields, "resolution")
    if resolution <= 0:
        raise WorldError(f"{path}: resolution must be > 0 metres per cell, got {resolution}")
    origin = fields.get("origin", [0.0, 0.0, 0.0])
    if not isinstance(origin, list) or len(origin) not in (2, 3) or \
            any(isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) for v in origin):
        raise WorldError(f"{path}: origin must be a list of 2 or 3 numbers [x, y, yaw], got {origin!r}")
    if len(origin) == 3 and abs(origin[2]) > 1e-9:
        raise WorldError(f"{path}: rotated map origins (yaw {origin[2]}) are not supported")
    negate = fields.get("negate", 0)
    if negate not in (0, 1):  # True and False compare equal to 1 and 0
        raise WorldError(f"{path}: negate must be 0 or 1, got {negate!r}")
    occupied = _number(path, fields, "occupied_thresh", 0.65)
    free = _number(path, fields, "free_thresh", 0.196)
    if not 0.0 <= free <= occupied <= 1.0:
        raise WorldError(f"{path}: need 0 <= free_thresh <= occupied_thresh <= 1, got {free} and {occupied}")
    mode = fields.get("mode", "trinary")
    if mode not in ("trinary", "scale"):
        raise WorldError(f"{path}: mode must be trinary or scale, got {mode!r}")
    image = Path(image_name)
    if not image.is_absolute():
        image = path.parent / image
    return MapInfo(image=image, resolution_m=resolution, origin_x_m=float(origin[0]), origin_y_m=float(origin[1]),
                   negate=bool(negate), occupied_thresh=occupied, free_thresh=free)


def read_solid(info: MapInfo) -> BoolArray:
    """The solid mask of a map image: every cell that is not free (ROS thresholds), shape (rows, cols).

    Occupancy probability is ``(255 - v) / 255`` (``v / 255`` if ``negate``); a cell is free when it is
    below ``free_thresh``. Unknown and occupied cells are both solid.
    """
    if not info.image.is_file():
        raise WorldError(f"map image {info.image} does not exist")
    size = image_size(info.image)
    if size is not None:
        _check_size(info.image, *size)
    grey = cv2.imread(str(info.image), cv2.IMREAD_GRAYSCALE)
    if grey is None:
        raise WorldError(f"map image {info.image} is not a readable image (PGM, PNG, ...)")
    _check_size(info.image, int(grey.shape[1]), int(grey.shape[0]))
    value = grey.astype(np.float64) / 255.0
    occupancy = value if info.negate else 1.0 - value
    return occupancy >= info.free_thresh


def _check_size(path: Path, width: int, height: int) -> None:
    if width * height > MAX_MAP_CELLS:
        raise WorldError(f"map image {path} is {width} x {height} px ({width * height / 1e6:.0f} M cells), over the "
                         f"limit of {MAX_MAP_CELLS / 1e6:.0f} M cells: crop it or use a coarser resolution")
    if width == 0 or height == 0:
        raise WorldError(f"map image {path} is empty ({width} x {height} px)")


def image_size(path: Path) -> tuple[int, int] | None:
    """``(width, height)`` of a PGM or PNG from its header, without decoding it; None for other formats.

    Raises:
        WorldError: the file says it is a PGM or PNG but its header is malformed.
    """
    with open(path, "rb") as f:
        head = f.read(512)
    if head.startswith(b"\x89PNG\r\n\x1a\n"):
        if len(head) < 24 or head[12:16] != b"IHDR":
            raise WorldError(f"map image {path}: malformed PNG header")
        return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
    if head[:2] in (b"P2", b"P5"):
        fields: list[bytes] = []
        for line in head[2:].split(b"\n"):
            fields += line.split(b"#", 1)[0].split()
            if len(fields) >= 2:
                break
        try:
            return int(fields[0]), int(fields[1])
        except (IndexError, ValueError):
            raise WorldError(f"map image {path}: malformed PGM header") from None
    return None


def resolve_yaml(world: str) -> Path:
    """The yaml path of a shipped world name, a map yaml path, or a folder holding one map.

    A folder (e.g. one written by ``cogmap world generate``) must hold exactly one map yaml besides
    its ``*_tall.yaml`` tall band.

    Raises:
        WorldError: neither a shipped name, an existing yaml, nor a folder with exactly one map.
    """
    if world in WORLD_NAMES or (WORLDS_DIR / f"{world}.yaml").exists():
        return WORLDS_DIR / f"{world}.yaml"
    path = Path(world)
    if path.suffix in (".yaml", ".yml") and path.is_file():
        return path
    if path.is_dir():
        maps = sorted(p for p in [*path.glob("*.yaml"), *path.glob("*.yml")] if not p.stem.endswith("_tall"))
        if len(maps) == 1:
            return maps[0]
        found = ", ".join(p.name for p in maps) if maps else "none"
        raise WorldError(f"folder {world} must hold exactly one map yaml (found {found})")
    raise WorldError(f"unknown world {world!r}: give one of {', '.join(WORLD_NAMES)}, a map yaml path or a folder "
                     "holding one")


def start_poses(world_name: str, starts_file: Path = STARTS_FILE) -> list[Pose]:
    """The start poses of ``starts_file`` (the shipped one by default) for ``world_name`` (may be empty).

    Returns:
        ``(x_m, y_m, yaw_rad)`` tuples in the map frame.

    Raises:
        WorldError: the file cannot be read or parsed, or an entry is not ``[x, y, yaw]``.
    """
    try:
        table = tomllib.loads(starts_file.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise WorldError(f"cannot read {starts_file}: {exc}") from exc
    entry = table.get(world_name, {})
    try:
        return [(float(s[0]), float(s[1]), float(s[2])) for s in entry.get("starts", [])]
    except (TypeError, ValueError, IndexError, AttributeError) as exc:
        raise WorldError(f"{starts_file}: [{world_name}] starts must be [[x_m, y_m, yaw_rad], ...]: {exc}") from exc


def default_start(world: World) -> Pose:
    """The first ``starts.toml`` pose, else a free cell with clearance >= 0.5 m nearest the map centre.

    Falls back to the cell with the largest clearance when no cell has 0.5 m. Yaw is 0.

    Raises:
        WorldError: the map has no free cell at all.
    """
    if world.starts:
        return world.starts[0]
    clearance = world.clearance
    if not np.any(clearance > 0):
        raise WorldError(f"world {world.name} has no free cell")
    ok = clearance >= START_CLEARANCE_M
    if not np.any(ok):
        ok = clearance >= clearance.max()
    rows, cols = np.nonzero(ok)
    centre_r, centre_c = (world.shape[0] - 1) / 2.0, (world.shape[1] - 1) / 2.0
    best = int(np.argmin((rows - centre_r) ** 2 + (cols - centre_c) ** 2))
    x, y = world.cell_center(int(rows[best]), int(cols[best]))
    return (x, y, 0.0)


def load_world(world: str) -> World:
    """Load a world by shipped name, yaml path or folder, with its tall band, object labels and starts.

    ``NAME_tall.yaml`` next to the yaml is the tall band (the low band is used otherwise, so cameras
    render the low band); objects come from ``NAME_objects.json`` (the large warehouse's list for its
    mini and small windows); start poses from the ``[NAME]`` entry of ``starts.toml`` next to the yaml
    (the shipped ``starts.toml`` for shipped worlds; none if there is no such file).

    Raises:
        WorldError: files missing or inconsistent (the tall band must share the grid).
    """
    yaml_path = resolve_yaml(world)
    name = yaml_path.stem
    info = read_map_yaml(yaml_path)
    solid = read_solid(info)
    tall_yaml = yaml_path.with_name(f"{name}_tall.yaml")
    tall = solid
    if tall_yaml.exists():
        tall_info = read_map_yaml(tall_yaml)
        tall = read_solid(tall_info)
        if tall.shape != solid.shape or abs(tall_info.resolution_m - info.resolution_m) > 1e-12:
            raise WorldError(f"{tall_yaml}: tall band grid {tall.shape} differs from {solid.shape}")
        tall = tall | solid
    objects_file = yaml_path.with_name(f"{name}_objects.json")
    if not objects_file.exists() and name in _OBJECT_FILES:
        objects_file = WORLDS_DIR / _OBJECT_FILES[name]
    objects: list[dict[str, Any]] = []
    if objects_file.exists():
        try:
            objects = list(json.loads(objects_file.read_text()).get("objects", []))
        except (OSError, json.JSONDecodeError) as exc:
            raise WorldError(f"cannot read {objects_file}: {exc}") from exc
    shipped = yaml_path.resolve().parent == WORLDS_DIR
    starts_file = STARTS_FILE if shipped else yaml_path.with_name(STARTS_NAME)
    starts = tuple(start_poses(name, starts_file)) if starts_file.exists() else ()
    origin = _ORIGIN_FIXES.get(name, (info.origin_x_m, info.origin_y_m)) if shipped else (info.origin_x_m,
                                                                                          info.origin_y_m)
    return world_from_grid(solid, resolution_m=info.resolution_m, origin=origin,
                           tall_solid=tall, objects=objects, starts=starts, name=name)


def world_from_grid(solid: BoolArray, *, resolution_m: float = 0.05, origin: tuple[float, float] = (0.0, 0.0),
                    tall_solid: BoolArray | None = None, objects: list[dict[str, Any]] | None = None,
                    starts: tuple[Pose, ...] = (), name: str = "grid") -> World:
    """Build a ``World`` from in-memory grids (tests, generated worlds); no files are read.

    Args:
        solid: Low-band solid mask, shape (rows, cols), row 0 at the top (largest y).
        resolution_m: Cell size, metres.
        origin: World ``(x, y)`` of the grid's lower-left corner, metres.
        tall_solid: Tall-band mask (the low band if None); the low band is added to it.
        objects: Object list as in ``*_objects.json`` (labels by connected component if None).
        starts: Start poses.
        name: World name.
    """
    solid = np.array(solid, dtype=bool)
    tall = solid.copy() if tall_solid is None else (np.array(tall_solid, dtype=bool) | solid)
    if tall.shape != solid.shape:
        raise WorldError(f"tall band shape {tall.shape} differs from {solid.shape}")
    labels, looks = label_objects(tall, objects or [], origin=origin, res=resolution_m)
    free_u8 = np.pad((~solid).astype(np.uint8), 1)
    clearance = cv2.distanceTransform(free_u8, cv2.DIST_L2, 5)[1:-1, 1:-1].astype(np.float64) * resolution_m
    for arr in (solid, tall, labels, clearance):
        arr.setflags(write=False)
    return World(name=name, resolution_m=resolution_m, origin_x_m=origin[0], origin_y_m=origin[1],
                 solid=solid, tall_solid=tall, labels=labels, appearances=looks, starts=starts,
                 clearance=clearance)


def boundary_segments(solid: BoolArray, *, res: float, origin: tuple[float, float],
                      labels: IntArray | None = None, border_label: int = 1) -> tuple[FloatArray, IntArray]:
    """Exact cell-edge boundary of a solid mask as few segments: maximal runs of solid/free edges.

    The grid is treated as surrounded by solid cells, so the border is closed. Runs split where the
    label of the solid side changes, so each segment belongs to one object.

    Args:
        solid: Solid mask, shape (rows, cols), row 0 at the top.
        res: Cell size, metres.
        origin: World ``(x, y)`` of the lower-left corner of the grid, metres.
        labels: Optional label of each cell (solid side's label is given to the segment).
        border_label: Label of the solid frame assumed around the grid.

    Returns:
        ``(segments, segment_labels)``: shape (n, 4) ``x0, y0, x1, y1`` in metres and shape (n,).
    """
    padded = np.pad(solid, 1, constant_values=True)
    lab = np.pad(labels if labels is not None else np.ones(solid.shape, np.int32), 1, constant_values=border_label)
    lab = np.where(padded, np.maximum(lab, 1), 0).astype(np.int64)
    rows = solid.shape[0]
    ox, oy = origin
    out_segments: list[FloatArray] = []
    out_labels: list[IntArray] = []
    # Vertical edges between padded columns j and j+1; horizontal ones between padded rows i and i+1.
    for axis in (1, 0):
        a = padded[:, :-1] if axis == 1 else padded[:-1, :]
        b = padded[:, 1:] if axis == 1 else padded[1:, :]
        la = lab[:, :-1] if axis == 1 else lab[:-1, :]
        lb = lab[:, 1:] if axis == 1 else lab[1:, :]
        edge = a != b
        key = np.where(edge, np.where(a, la * 2, lb * 2 + 1), 0)
        # Runs go along the edge direction: rows for vertical edges, columns for horizontal ones.
        k = key.T if axis == 1 else key
        kp = np.pad(k, ((0, 0), (1, 1)))
        starts = (kp[:, 1:-1] != 0) & (kp[:, 1:-1] != kp[:, :-2])
        ends = (kp[:, 1:-1] != 0) & (kp[:, 1:-1] != kp[:, 2:])
        line_s, pos_s = np.nonzero(starts)
        line_e, pos_e = np.nonzero(ends)
        if line_s.size == 0:
            continue
        run_key = k[line_s, pos_s]
        if axis == 1:
            # line = padded column index j (edge at x of padded column j+1), pos = padded row.
            x = ox + (line_s + 1 - 1) * res
            y_top = oy + (rows - (pos_s - 1)) * res
            y_bot = oy + (rows - (pos_e - 1) - 1) * res
            seg = np.stack([x, y_bot, x, y_top], axis=1)
        else:
            # line = padded row index i (edge below padded row i), pos = padded column.
            y = oy + (rows - (line_s + 1 - 1)) * res
            x0 = ox + (pos_s - 1) * res
            x1 = ox + (pos_e - 1 + 1) * res
            seg = np.stack([x0, y, x1, y], axis=1)
        out_segments.append(seg.astype(np.float64))
        out_labels.append((run_key // 2).astype(np.int32))
    if not out_segments:
        return np.zeros((0, 4)), np.zeros(0, np.int32)
    return np.concatenate(out_segments), np.concatenate(out_labels)


