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


def desk_set(frame: Frame, u: float, *, width_m: float, depth_m: float, rng: Rng) -> tuple[Item, Box]:
    """A desk with its back on the wall and an office chair in front of it, sometimes a drawer pedestal."""
    top = frame.box(u, 0.0, u + width_m, depth_m)
    low: list[Shape] = list(legs(top))
    if rng.random() < 0.5:
        end = u + width_m - 0.47 if rng.random() < 0.5 else u + 0.02
        low.append(frame.box(end, 0.05, end + 0.45, depth_m - 0.1))
    # Pushed to one side, the chair leaves the knee space open to a low robot; centred, it closes it.
    lateral = float(rng.choice([-1.0, 1.0])) * float(rng.uniform(0.0, width_m / 2 - 0.3))
    x, y = frame.point(u + width_m / 2 + lateral, depth_m + float(rng.uniform(0.05, 0.3)))
    return [Piece("desk", tuple(low), (top,)), star_chair(x, y, rng)], frame.box(u, 0.0, u + width_m, depth_m + 0.7)


def furnish_office_room(f: Furnisher, kind: str) -> None:
    """Desks and chairs, cabinets and shelves; meeting rooms get a table with chairs around it."""
    rng, area = f.rng, f.interior.area
    if kind == "meeting":
        span = max(f.interior.width, f.interior.height) - 2.2
        across = min(f.interior.width, f.interior.height) - 2.4
        if span >= 1.2 and across >= 0.8:
            length, width = min(span, 4.0), min(across, 1.2)

            def meeting(top: Box) -> Item:
                long_x = top.width >= top.height
                cx, cy = top.centre
                n = max(1, int(length / 0.75))
                chairs = []
                for k in range(n):
                    t = -length / 2 + (k + 0.5) * length / n
                    for sgn in (-1.0, 1.0):
                        off = sgn * (width / 2 + 0.25)
                        at = (cx + t, cy + off) if long_x else (cx + off, cy + t)
                        chairs.append(star_chair(*at, rng))
                return [table(top, "meeting table"), *chairs]

            f.near_centre(length, width, meeting, reserve_m=0.6)
        if rng.random() < 0.6:
            f.against_wall(1.6, 0.45, lambda fr, u: ([solid("sideboard", fr.box(u, 0.0, u + 1.6, 0.45))],
                                                      fr.box(u, 0.0, u + 1.6, 0.45)))
        return
    if kind == "kitchen":
        length = min(3.6, max(f.interior.width, f.interior.height) - 1.0)
        if length >= 1.2:
            f.against_wall(length, 0.6, lambda fr, u: ([solid("counter", fr.box(u, 0.0, u + length, 0.6))],
                                                        fr.box(u, 0.0, u + length, 0.6)), tries=12)
        f.against_wall(0.7, 0.7, lambda fr, u: ([solid("fridge", fr.box(u, 0.0, u + 0.7, 0.7))],
                                                 fr.box(u, 0.0, u + 0.7, 0.7)))
        f.near_centre(0.9, 0.9, lambda b: [table(b, "table"), leg_chair(b.x0 - 0.3, b.centre[1]),
                                           leg_chair(b.x1 + 0.3, b.centre[1])], reserve_m=0.6)
        return
    if kind == "storage":
        for _ in range(3):
            length = float(rng.uniform(0.9, 2.0))
            f.against_wall(length, 0.45, lambda fr, u, n=length: ([solid("shelf", fr.box(u, 0.0, u + n, 0.45))],
                                                                   fr.box(u, 0.0, u + n, 0.45)))
        return
    desks = int(np.clip(round(area / float(rng.uniform(5.0, 8.0))), 1, 5))
    for _ in range(desks):
        width = float(rng.choice([1.2, 1.4, 1.6]))
        depth = float(rng.choice([0.7, 0.8]))
        f.against_wall(width, depth, lambda fr, u, w=width, d=depth: desk_set(fr, u, width_m=w, depth_m=d, rng=rng),
                       reserve_m=depth + 0.7)
    if rng.random() < 0.7:
        length, depth = (0.8, 0.45) if rng.random() < 0.5 else (float(rng.uniform(0.8, 1.8)), 0.35)
        f.against_wall(length, depth, lambda fr, u: ([solid("cabinet", fr.box(u, 0.0, u + length, depth))],
                                                      fr.box(u, 0.0, u + length, depth)))
    if rng.random() < 0.3:
        f.against_wall(0.4, 0.4, lambda fr, u: ([Piece("plant", (Disc(*fr.point(u + 0.2, 0.2), 0.18),))],
                                                 fr.box(u, 0.0, u + 0.4, 0.4)))


def furnish_open_area(f: Furnisher) -> None:
    """Clusters of desks facing each other (single rows where it is shallow), and sometimes a lounge corner."""
    rng = f.rng
    inner = f.interior.inset(0.5)
    for strip_box in f.open_sides:
        # Keep the furniture off the strips along the corridors.
        if strip_box.width >= strip_box.height:
            if strip_box.y0 <= inner.y0 + 1e-6:
                inner = Box(inner.x0, max(inner.y0, strip_box.y1 + 0.2), inner.x1, inner.y1)
            elif strip_box.y1 >= inner.y1 - 1e-6:
                inner = Box(inner.x0, inner.y0, inner.x1, min(inner.y1, strip_box.y0 - 0.2))
        else:
            if strip_box.x0 <= inner.x0 + 1e-6:
                inner = Box(max(inner.x0, strip_box.x1 + 0.2), inner.y0, inner.x1, inner.y1)
            elif strip_box.x1 >= inner.x1 - 1e-6:
                inner = Box(inner.x0, inner.y0, min(inner.x1, strip_box.x0 - 0.2), inner.y1)
    if inner.width <= 1.0 or inner.height <= 1.0:
        return
    along_x = inner.width >= inner.height if rng.random() < 0.7 else inner.width < inner.height
    desk_w, desk_d = float(rng.choice([1.4, 1.6])), 0.8
    aisle = float(rng.uniform(1.0, 1.6))
    span_u, span_v = (inner.width, inner.height) if along_x else (inner.height, inner.width)
    sides = 2 if span_v >= 2 * desk_d + 1.5 else 1
    target = float(rng.uniform(3.0, 6.5))
    n_u = max(1, int(round((span_u + aisle) / (target + 0.2 + aisle))))
    per_side = int(((span_u - (n_u - 1) * aisle) / n_u - 0.2) // desk_w)
    if per_side < 1:
        n_u, per_side = 1, int((span_u - 0.2) // desk_w)
    per_side = min(per_side, 5)
    block_u = per_side * desk_w
    reserve_u, reserve_v = block_u + 0.2, sides * desk_d + sides * 0.75
    n_u = int((span_u + aisle) // (reserve_u + aisle))
    n_v = int((span_v + aisle) // (reserve_v + aisle))
    if n_u < 1 or n_v < 1:
        return
    pad_u = (span_u - n_u * reserve_u - (n_u - 1) * aisle) / 2
    pad_v = (span_v - n_v * reserve_v - (n_v - 1) * aisle) / 2
    lounge = rng.random() < 0.35 and n_u * n_v >= 3
    skip = int(rng.integers(n_u * n_v)) if lounge else -1

    def to_box(a: float, b: float, c: float, d: float) -> Box:
        return (Box(inner.x0 + a, inner.y0 + b, inner.x0 + c, inner.y0 + d) if along_x
                else Box(inner.x0 + b, inner.y0 + a, inner.x0 + d, inner.y0 + c))

    for i in range(n_u):
        for j in range(n_v):
            u0 = pad_u + i * (reserve_u + aisle)
            v0 = pad_v + j * (reserve_v + aisle)
            reserve = to_box(u0, v0, u0 + reserve_u, v0 + reserve_v)
            if not f.fits(reserve, 0.0):
                continue
            if i * n_v + j == skip and reserve_u >= 2.2 and reserve_v >= 1.5:
                cx, cy = reserve.centre
                sofa = to_box(u0 + reserve_u / 2 - 1.0, v0, u0 + reserve_u / 2 + 1.0, v0 + 0.85)
                coffee = to_box(u0 + reserve_u / 2 - 0.5, v0 + 1.15, u0 + reserve_u / 2 + 0.5, v0 + 1.6)
                if reserve.contains(coffee):
                    f.commit([solid("sofa", sofa), table(coffee, "coffee table")], reserve)
                continue
            item: Item = []
            bu, bv = u0 + 0.1, v0 + 0.75
            for k in range(per_side):
                for row in range(sides):
                    top = to_box(bu + k * desk_w, bv + row * desk_d, bu + (k + 1) * desk_w, bv + (row + 1) * desk_d)
                    item.append(table(top, "desk"))
                    if rng.random() < 0.9:
                        cu = bu + (k + 0.5) * desk_w + float(rng.uniform(-0.3, 0.3))
                        cv = bv - 0.3 if row == 0 else bv + 2 * desk_d + 0.3
                        cb = to_box(cu, cv, cu, cv)
                        item.append(star_chair(cb.x0, cb.y0, rng))
            if not f.commit(item, reserve) and len(item) > 2:
                # A cluster that closes a pocket may pass without some of its chairs.
                f.commit([p for p in item if p.kind == "desk"], reserve)
    for _ in range(int(rng.integers(0, 4))):
        length = float(rng.uniform(0.8, 1.6))
        f.against_wall(length, 0.45, lambda fr, u, n=length: ([solid("cabinet", fr.box(u, 0.0, u + n, 0.45))],
                                                               fr.box(u, 0.0, u + n, 0.45)), tries=4)


def furnish_house_room(f: Furnisher, kind: str) -> None:
    """Living rooms, bedrooms, kitchens, bathrooms, dining rooms and studies with their furniture."""
    rng = f.rng

    def against(kind_name: str, length: float, depth: float, tries: int = 8) -> bool:
        return f.against_wall(length, depth, lambda fr, u: ([solid(kind_name, fr.box(u, 0.0, u + length, depth))],
                                                             fr.box(u, 0.0, u + length, depth)), tries=tries)

    def dining(seats_each_side: int) -> None:
        length = 0.6 * seats_each_side + 0.2
        width = float(rng.uniform(0.8, 0.95))

        def build(b: Box) -> Item:
            long_x = b.width >= b.height
            cx, cy = b.centre
            chairs: list[Piece] = []
            for k in range(seats_each_side):
                t = -length / 2 + 0.1 + (k + 0.5) * 0.6
                for sgn in (-1.0, 1.0):
                    off = sgn * (width / 2 + 0.2)
                    chairs.append(leg_chair(cx + t, cy + off) if long_x else leg_chair(cx + off, cy + t))
            return [table(b, "dining table"), *chairs]

        f.near_centre(length, width, build, reserve_m=0.5)

    match kind:
        case "living":
            sofa_len = float(rng.uniform(1.8, 2.4))

            def sofa_set(fr: Frame, u: float) -> tuple[Item, Box]:
                sofa = fr.box(u, 0.0, u + sofa_len, 0.9)
                coffee = fr.box(u + sofa_len / 2 - 0.55, 1.35, u + sofa_len / 2 + 0.55, 1.95)
                return [solid("sofa", sofa), table(coffee, "coffee table")], fr.box(u, 0.0, u + sofa_len, 2.0)

            f.against_wall(sofa_len, 0.9, sofa_set, reserve_m=2.0, tries=10)
            against("tv unit", float(rng.uniform(1.2, 1.8)), 0.45)
            if rng.random() < 0.7:
                against("armchair", 0.85, 0.85)
            if rng.random() < 0.6:
                against("bookshelf", float(rng.uniform(0.8, 1.6)), 0.35)
        case "bedroom":
            bed_w = float(rng.choice([0.9, 1.4, 1.6, 1.8]))

            def bed_set(fr: Frame, u: float) -> tuple[Item, Box]:
                bed = fr.box(u + 0.5, 0.0, u + 0.5 + bed_w, 2.05)
                item = [solid("bed", bed), solid("nightstand", fr.box(u, 0.0, u + 0.45, 0.4))]
                if rng.random() < 0.7:
                    item.append(solid("nightstand", fr.box(u + 0.55 + bed_w, 0.0, u + 1.0 + bed_w, 0.4)))
                return item, fr.box(u, 0.0, u + bed_w + 1.0, 2.05)

            f.against_wall(bed_w + 1.0, 2.05, bed_set, reserve_m=2.05, tries=12)
            against("wardrobe", float(rng.uniform(1.0, 2.4)), 0.6)
            if rng.random() < 0.4:
                f.against_wall(1.2, 0.6, lambda fr, u: desk_set(fr, u, width_m=1.2, depth_m=0.6, rng=rng),
                               reserve_m=1.3)
        case "kitchen":
            for _ in range(2):
                against("counter", float(rng.uniform(1.5, max(1.6, min(4.0, f.interior.width - 0.2)))), 0.6, tries=10)
            against("fridge", 0.7, 0.7)
            if f.interior.area >= 10.0:
                dining(2)
        case "bathroom":
            against("bathtub", 1.7, 0.75, tries=10)
            against("toilet", 0.4, 0.7)
            against("washbasin", 0.6, 0.45)
        case "dining":
            dining(int(rng.integers(2, 4)))
            against("sideboard", float(rng.uniform(1.2, 1.8)), 0.45)
        case "study":
            f.against_wall(1.4, 0.7, lambda fr, u: desk_set(fr, u, width_m=1.4, depth_m=0.7, rng=rng), reserve_m=1.4)
            against("bookshelf", float(rng.uniform(0.8, 2.0)), 0.35)
            against("bookshelf", float(rng.uniform(0.8, 1.4)), 0.35)
        case _:
            against("shelf", float(rng.uniform(0.8, 1.8)), 0.45)
