"""Furniture of generated buildings, and the check that keeps every room passable while it is placed.

Pieces are drawn in two bands (``worlds.canvas``): ``low`` shapes are solid from the floor up (legs,
chair bases, cabinets, beds), ``tall`` shapes only above the robot (desk tops, chair seats, rack
shelves). A ``Furnisher`` places the items of one room: against a wall (``against_wall``, in the
wall's own ``Frame``), near the centre (``near_centre``) or anywhere (``free_spot``), and commits an
item only if the room stays passable: for a 0.26 m disc (the robot's 0.22 m with 4 cm to spare) the
floor inside the room stays one piece joined to every door, apart from pockets of at most
``POCKET_MAX_M2`` (the knee space of a desk behind its chair), and a 0.30 m disc still fits through
every door. The check looks only at the item's neighbourhood, so a big open-plan floor stays cheap.

Pure: no files; randomness only from the generator passed in.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from worlds.canvas import Bar, Box, Canvas, Disc, Shape, U8Array, bounds, clear_cells, draw_shape

CHECK_RADIUS_M = 0.26
DOOR_RADIUS_M = 0.30
POCKET_MAX_M2 = 0.5
_LOCAL_MARGIN_M = 1.5
DOOR_ZONE_M = 0.9
Rng = np.random.Generator


@dataclass(frozen=True, slots=True)
class Piece:
    """One object: shapes solid in both bands (``low``) and in the tall band only (``tall``).

    Attributes:
        kind: Object kind (``desk``, ``chair``, ``rack``, ``wardrobe``, ...).
        low: Shapes solid from 0.05 m to 2.0 m (legs, bases, solid furniture).
        tall: Shapes solid above 0.30 m only (desk tops, chair seats, rack shelves).
    """

    kind: str
    low: tuple[Shape, ...]
    tall: tuple[Shape, ...] = ()

    @property
    def footprint(self) -> Box:
        """Bounding box of all the piece's shapes, m."""
        return bounds(list(self.low) + list(self.tall))


def door_zone(door: Box, depth_m: float = DOOR_ZONE_M) -> Box:
    """The floor in front of and behind a door that furniture must leave clear."""
    if door.width < door.height:
        return Box(door.x0 - depth_m, door.y0 - 0.1, door.x1 + depth_m, door.y1 + 0.1)
    return Box(door.x0 - 0.1, door.y0 - depth_m, door.x1 + 0.1, door.y1 + depth_m)


@dataclass(frozen=True, slots=True)
class Frame:
    """Coordinates along one wall of a room: ``u`` along the wall, ``v`` away from it into the room."""

    side: str
    interior: Box

    @property
    def length(self) -> float:
        """Length of the wall, m."""
        return self.interior.width if self.side in "SN" else self.interior.height

    @property
    def reach(self) -> float:
        """Depth of the room away from this wall, m."""
        return self.interior.height if self.side in "SN" else self.interior.width

    def point(self, u: float, v: float) -> tuple[float, float]:
        """World ``(x, y)`` of a point ``u`` along the wall, ``v`` into the room."""
        b = self.interior
        match self.side:
            case "S":
                return (b.x0 + u, b.y0 + v)
            case "N":
                return (b.x0 + u, b.y1 - v)
            case "W":
                return (b.x0 + v, b.y0 + u)
            case _:
                return (b.x1 - v, b.y0 + u)

    def box(self, u0: float, v0: float, u1: float, v1: float) -> Box:
        """World box of the local rectangle ``[u0, u1] x [v0, v1]``."""
        xa, ya = self.point(u0, v0)
        xb, yb = self.point(u1, v1)
        return Box(min(xa, xb), min(ya, yb), max(xa, xb), max(ya, yb))

    def angle(self) -> float:
        """World direction of ``+v`` (into the room), radians."""
        return {"S": math.pi / 2, "N": -math.pi / 2, "W": 0.0, "E": math.pi}[self.side]


def legs(top: Box, *, leg_m: float = 0.05, inset_m: float = 0.03) -> tuple[Box, ...]:
    """Four legs under the corners of a table or desk top."""
    a, b = inset_m, inset_m + leg_m
    return (Box(top.x0 + a, top.y0 + a, top.x0 + b, top.y0 + b), Box(top.x1 - b, top.y0 + a, top.x1 - a, top.y0 + b),
            Box(top.x0 + a, top.y1 - b, top.x0 + b, top.y1 - a), Box(top.x1 - b, top.y1 - b, top.x1 - a, top.y1 - a))


def star_chair(x: float, y: float, rng: Rng) -> Piece:
    """An office chair: a five-arm star base (low band) under a round seat (tall band)."""
    turn = float(rng.uniform(0.0, 2 * math.pi / 5))
    angles = [turn + k * 2 * math.pi / 5 for k in range(5)]
    arms = tuple(Bar(x, y, x + 0.3 * math.cos(a), y + 0.3 * math.sin(a), 0.05) for a in angles)
    return Piece("chair", (Disc(x, y, 0.05), *arms), (Disc(x, y, 0.27),))


def leg_chair(x: float, y: float) -> Piece:
    """A four-legged chair: legs in the low band, the seat in the tall band."""
    seat = Box(x - 0.22, y - 0.22, x + 0.22, y + 0.22)
    return Piece("chair", legs(seat, leg_m=0.04, inset_m=0.02), (seat,))


def table(top: Box, kind: str = "table") -> Piece:
    """A table or desk on four legs: only the legs block a low robot."""
    return Piece(kind, legs(top), (top,))


def solid(kind: str, box: Box) -> Piece:
    """Furniture that is solid down to the floor (cabinets, sofas, beds, counters, box stacks)."""
    return Piece(kind, (box,))


Item = list[Piece]


class Furnisher:
    """Places furniture in one room and commits each item only if the room stays passable.

    Args:
        canvas: The building's canvas (walls and doors drawn).
        interior: The room's floor, m.
        zones: Floor to leave clear (in front of doors), m.
        doors: The room's door openings (the passability check joins them), m.
        rng: Random generator for furniture.
        window_box: The part of the canvas the check looks at (the room and its doors if None).
        open_sides: For rooms without walls, the boxes where the room meets corridors (kept clear and
            joined like doors).
    """

    def __init__(self, canvas: Canvas, interior: Box, *, zones: Sequence[Box], doors: Sequence[Box], rng: Rng,
                 open_sides: Sequence[Box] = ()):
        self.canvas = canvas
        self.resolution_m = canvas.resolution_m
        self.interior = interior
        self.rng = rng
        self.taken: list[Box] = list(zones) + list(open_sides)
        self.open_sides = list(open_sides)
        self.pieces: list[Piece] = []
        res = canvas.resolution_m
        outward = [door_zone(d, 0.35) for d in doors] + list(open_sides)
        roi_box = bounds([interior, *outward])
        self.rows, self.cols = canvas.window(roi_box.inset(-(DOOR_RADIUS_M + 0.45)))
        self.offset = (self.rows.start, self.cols.start)
        shape = (self.rows.stop - self.rows.start, self.cols.stop - self.cols.start)
        self.roi = np.zeros(shape, np.uint8)
        for box in (interior, *outward):
            draw_shape(self.roi, box, 1, resolution_m=res, offset_px=self.offset, full_rows=canvas.rows)
        self.roi &= (canvas.low[self.rows, self.cols] == 0).astype(np.uint8)
        self.seeds = []
        for box in outward:
            seed = np.zeros(shape, np.uint8)
            draw_shape(seed, box, 1, resolution_m=res, offset_px=self.offset, full_rows=canvas.rows)
            self.seeds.append(seed.astype(bool))
        self.usable = self.passable(canvas.low[self.rows, self.cols])

    def fits(self, box: Box, gap_m: float = 0.05) -> bool:
        """Whether ``box`` lies in the room and clear of door zones and placed furniture."""
        return self.interior.contains(box) and not any(box.overlaps(t, gap_m) for t in self.taken)

    def passable(self, low: U8Array) -> bool:
        """Whether the whole room is passable with ``low`` as its window of the low band (see the module)."""
        res = self.resolution_m
        roi = self.roi > 0
        ok = clear_cells(low, CHECK_RADIUS_M, resolution_m=res) & roi
        count, labels, stats, _ = cv2.connectedComponentsWithStats(ok.astype(np.uint8), connectivity=8)
        touched = [set(np.unique(labels[ok & seed]).tolist()) for seed in self.seeds]
        if not touched or not all(touched):
            return False
        common = set.intersection(*touched)
        if not common:
            return False
        main = max(common, key=lambda k: stats[k, cv2.CC_STAT_AREA])
        others = np.delete(stats[1:, cv2.CC_STAT_AREA], main - 1)
        if others.size and float(others.max()) * res * res > POCKET_MAX_M2:
            return False
        door_ok = clear_cells(low, DOOR_RADIUS_M, resolution_m=res) & roi
        return all(bool(np.any(door_ok & seed)) for seed in self.seeds)

    def still_passable(self, base: U8Array, trial: U8Array, near: Box) -> bool:
        """Whether adding what differs between ``base`` and ``trial`` (all inside ``near``) keeps the room passable.

        The check looks only at ``near`` grown by ``_LOCAL_MARGIN_M``: the disc's floor there must not
        split (cells of the window's border and of the doors connected before stay connected), no
        pocket larger than ``POCKET_MAX_M2`` may appear, and every door must still let the door disc
        through. Since the room was passable before, it stays passable.
        """
        res = self.resolution_m
        box = near.inset(-_LOCAL_MARGIN_M)
        full = self.canvas.window(box)
        r0 = max(full[0].start - self.offset[0], 0)
        c0 = max(full[1].start - self.offset[1], 0)
        r1 = min(full[0].stop - self.offset[0], base.shape[0])
        c1 = min(full[1].stop - self.offset[1], base.shape[1])
        if r1 <= r0 or c1 <= c0:
            return True
        win = (slice(r0, r1), slice(c0, c1))
        roi = self.roi[win] > 0
        exits = np.zeros(roi.shape, bool)
        exits[[0, -1], :] = True
        exits[:, [0, -1]] = True
        for seed in self.seeds:
            exits |= seed[win]
        exits &= roi
        before = clear_cells(base[win], CHECK_RADIUS_M, resolution_m=res) & roi
        after = clear_cells(trial[win], CHECK_RADIUS_M, resolution_m=res) & roi
        lab_before = np.asarray(cv2.connectedComponents(before.astype(np.uint8), connectivity=8)[1], np.int64)
        count, found, stats, _ = cv2.connectedComponentsWithStats(after.astype(np.uint8), connectivity=8)
        lab_after = np.asarray(found, np.int64)
        both = exits & before & after
        pairs = np.unique(np.stack([lab_before[both], lab_after[both]]), axis=1)
        if pairs.shape[1] and np.unique(pairs[0]).size != pairs.shape[1]:
            return False
        touching = np.zeros(count, bool)
        touching[np.unique(lab_after[exits & after])] = True
        sizes = stats[:, cv2.CC_STAT_AREA].astype(np.float64) * res * res
        if np.any(~touching[1:] & (sizes[1:] > POCKET_MAX_M2)):
            return False
        door_ok = clear_cells(trial[win], DOOR_RADIUS_M, resolution_m=res) & roi
        return all(bool(np.any(door_ok & seed[win])) or not np.any(seed[win]) for seed in self.seeds)

    def commit(self, item: Item, reserve: Box | None = None) -> bool:
        """Draw ``item`` if the room stays passable; record ``reserve`` (its footprint) as taken."""
        if not self.usable or not item:
            return False
        window = self.canvas.low[self.rows, self.cols]
        trial = window.copy()
        res, full = self.canvas.resolution_m, self.canvas.rows
        for piece in item:
            for shape in piece.low:
                draw_shape(trial, shape, 1, resolution_m=res, offset_px=self.offset, full_rows=full)
        near = bounds([p.footprint for p in item])
        if not self.still_passable(window, trial, near):
            return False
        window[...] = trial
        tall = self.canvas.tall[self.rows, self.cols]
        for piece in item:
            for shape in (*piece.low, *piece.tall):
                draw_shape(tall, shape, 1, resolution_m=res, offset_px=self.offset, full_rows=full)
        self.pieces += item
        self.taken.append(reserve if reserve is not None else near)
        return True

    def frames(self, min_length_m: float = 0.0) -> list[Frame]:
        """The room's walls long enough for an item, in random order."""
        frames = [Frame(s, self.interior) for s in ("S", "N", "W", "E")]
        order = self.rng.permutation(len(frames))
        return [frames[i] for i in order if frames[i].length >= min_length_m]

    def against_wall(self, length_m: float, depth_m: float, build: Callable[[Frame, float], tuple[Item, Box]], *,
                     tries: int = 8, reserve_m: float | None = None, frames: Sequence[Frame] | None = None) -> bool:
        """Place an item with its back on a wall: ``build(frame, u)`` makes it at ``u`` along the wall.

        Args:
            length_m: Extent along the wall, m.
            depth_m: Extent into the room, m (``reserve_m`` is what it needs clear, e.g. with a chair).
            build: Returns ``(pieces, footprint)`` for a frame and a position.
            tries: Positions tried before giving up.
            reserve_m: Depth to keep clear in front of the wall (``depth_m`` if None).
            frames: Walls to try (all, in random order, if None).
        """
        reserve = depth_m if reserve_m is None else reserve_m
        walls = list(frames) if frames is not None else self.frames(length_m)
        if not walls:
            return False
        for k in range(tries):
            frame = walls[k % len(walls)]
            room_left = frame.length - length_m
            if room_left < 0 or frame.reach < reserve + 0.6:
                continue
            pick = self.rng.random()
            u = 0.0 if pick < 0.3 else room_left if pick < 0.6 else float(self.rng.uniform(0.0, room_left))
            box = frame.box(u, 0.0, u + length_m, reserve)
            if not self.fits(box):
                continue
            item, _ = build(frame, u)
            if self.commit(item, box):
                return True
        return False

    def near_centre(self, width_m: float, height_m: float, build: Callable[[Box], Item], *, reserve_m: float) -> bool:
        """Place an item (a meeting or dining table with its chairs) as near the room's centre as it fits.

        ``reserve_m`` is the clear floor the item needs around its ``width_m`` x ``height_m`` top.
        """
        cx, cy = self.interior.centre
        steps = [0.0, 0.3, -0.3, 0.6, -0.6, 0.9, -0.9]
        offsets = sorted(((dx, dy) for dx in steps for dy in steps), key=lambda d: math.hypot(*d))
        sizes = [(width_m, height_m)]
        if abs(width_m - height_m) > 1e-6:
            long_x = self.interior.width >= self.interior.height
            sizes = sorted([(width_m, height_m), (height_m, width_m)], key=lambda s: (s[0] >= s[1]) != long_x)
        for w, h in sizes:
            for dx, dy in offsets:
                top = Box(cx + dx - w / 2, cy + dy - h / 2, cx + dx + w / 2, cy + dy + h / 2)
                reserve = top.inset(-reserve_m)
                if self.fits(reserve, 0.0) and self.commit(build(top), reserve):
                    return True
        return False

    def free_spot(self, width_m: float, height_m: float, build: Callable[[Box], Item], *, margin_m: float = 0.7,
                  tries: int = 8) -> bool:
        """Place an item away from the walls (a table, a box stack) somewhere in the room."""
        area = self.interior.inset(margin_m)
        for _ in range(tries):
            w, h = (width_m, height_m) if self.rng.random() < 0.5 else (height_m, width_m)
            if area.width < w or area.height < h:
                continue
            x = float(self.rng.uniform(area.x0, area.x1 - w))
            y = float(self.rng.uniform(area.y0, area.y1 - h))
            box = Box(x, y, x + w, y + h)
            if self.fits(box, 0.3) and self.commit(build(box), box):
                return True
        return False


