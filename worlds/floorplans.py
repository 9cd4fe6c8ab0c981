"""Floor plans of offices and houses: corridors, rows of rooms, open areas and doors, then furniture.

``plan_sliced(kind, width_m, height_m, structure_rng=..., furniture_rng=...)`` lays out one
building whose exterior walls' centre lines enclose ``width_m`` x ``height_m`` and returns a
``Plan``: the drawn ``Canvas`` (low and tall bands), the spaces (rooms, corridors, open areas) and
the furniture pieces. A root topology (a spine corridor, a cross, or a ring that makes a loop) cuts
the floor into regions that touch a corridor; a region shallow enough is lined with one or two rows
of rooms whose doors open onto the corridor (some rooms also open into their neighbour, closing a
loop), a deeper one is cut again by corridors perpendicular to the one it touches (ending at the
exterior wall they are dead ends, reaching another corridor they close a loop), and some office
regions stay open plan, merged with their corridors. Rooms then get a kind (office, meeting room,
kitchen, store; living room, bedroom, kitchen, bathroom, dining room, study) and furniture
(``worlds.furniture``).

Pure: no files; all randomness comes from the two generators passed in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from worlds.canvas import Box, Canvas
from worlds.furnishing import furnish_house_room, furnish_office_room, furnish_open_area
from worlds.furniture import (
    Furnisher,
    Piece,
    Rng,
    door_zone,
)
from worlds.rooms import Room, assign_house_kinds, assign_office_kinds, draw_rooms

MARGIN_M = 0.5
_OPEN_MAX_M2 = 320.0


@dataclass(frozen=True, slots=True)
class Space:
    """A room, corridor, open area or hall: its kind and interior (floor between walls), metres."""

    kind: str
    box: Box


@dataclass
class Plan:
    """A drawn building: canvas (1 = solid), spaces and furniture pieces.

    Attributes:
        canvas: Low and tall bands, before unreachable pockets are filled.
        spaces: Every room, corridor, open area and hall.
        pieces: Every piece of furniture, rack, pillar and pallet drawn.
        loops: Number of extra connections that close a loop (ring corridors, second doors).
    """

    canvas: Canvas
    spaces: list[Space]
    pieces: list[Piece]
    loops: int = 0


@dataclass(frozen=True, slots=True)
class BuildingSpec:
    """Dimensions of one kind of sliced building (offices, houses), metres."""

    main_corridor_m: tuple[float, float]
    branch_corridor_m: tuple[float, float]
    depth_m: tuple[float, float]
    width_m: tuple[float, float]
    room_area_m2: tuple[float, float]
    door_m: tuple[float, float]
    wall_m: tuple[float, float]
    exterior_m: float
    open_prob: float
    second_door_prob: float


OFFICE = BuildingSpec(main_corridor_m=(1.5, 2.4), branch_corridor_m=(1.2, 1.8), depth_m=(2.6, 6.0),
                      width_m=(2.4, 5.0), room_area_m2=(6.0, 40.0), door_m=(0.8, 1.0), wall_m=(0.1, 0.15),
                      exterior_m=0.2, open_prob=0.35, second_door_prob=0.12)
HOUSE = BuildingSpec(main_corridor_m=(1.1, 1.6), branch_corridor_m=(1.0, 1.3), depth_m=(2.8, 5.0),
                     width_m=(2.5, 7.0), room_area_m2=(8.0, 25.0), door_m=(0.8, 0.8), wall_m=(0.1, 0.15),
                     exterior_m=0.25, open_prob=0.0, second_door_prob=0.15)


def _uniform(rng: Rng, lo_hi: tuple[float, float]) -> float:
    return float(rng.uniform(lo_hi[0], lo_hi[1])) if lo_hi[1] > lo_hi[0] else float(lo_hi[0])


def _side_span(box: Box, side: str) -> tuple[float, float]:
    """``(start, end)`` of a side along its own direction (x for S/N, y for W/E)."""
    return (box.x0, box.x1) if side in "SN" else (box.y0, box.y1)


def _depth(box: Box, side: str) -> float:
    """Extent of the box away from ``side``."""
    return box.height if side in "SN" else box.width


def _opening(box: Box, side: str, start: float, end: float, thickness_m: float) -> Box:
    """The opening through the wall on ``side`` of ``box`` between ``start`` and ``end``."""
    h = thickness_m / 2.0 + 0.03
    match side:
        case "S":
            return Box(start, box.y0 - h, end, box.y0 + h)
        case "N":
            return Box(start, box.y1 - h, end, box.y1 + h)
        case "W":
            return Box(box.x0 - h, start, box.x0 + h, end)
        case _:
            return Box(box.x1 - h, start, box.x1 + h, end)


class SlicedBuilding:
    """Lays out an office or a house: corridors, rows of rooms, open areas and doors.

    Args:
        rng: Random generator for the structure.
        spec: Dimensions of the kind.
        outer: Exterior walls' centre lines.
        kind: ``office`` or ``house``.
    """

    def __init__(self, rng: Rng, spec: BuildingSpec, outer: Box, kind: str):
        self.rng = rng
        self.spec = spec
        self.outer = outer
        self.kind = kind
        self.wall_m = _uniform(rng, spec.wall_m)
        self.rooms: list[Room] = []
        self.corridors: list[Box] = []
        self.loops = 0

    # --- layout -----------------------------------------------------------------------------------

    def layout(self) -> None:
        """Choose a root topology and fill every region it leaves."""
        o, spec, rng = self.outer, self.spec, self.rng
        horizontal = o.width >= o.height
        long_m, short_m = (o.width, o.height) if horizontal else (o.height, o.width)
        dmin = spec.depth_m[0]
        wc = min(_uniform(rng, spec.main_corridor_m), max(spec.branch_corridor_m[0], short_m - dmin))
        choices = ["spine"]
        weights = [1.0]
        wx = _uniform(rng, spec.branch_corridor_m)
        if long_m >= 2 * dmin + wx + 4.5 and short_m >= dmin + wc:
            choices.append("cross")
            weights.append(0.7)
        if short_m >= 2 * wc + 4 * dmin and long_m >= 2 * wc + 2 * dmin + 4.0:
            choices.append("ring")
            weights.append(1.2)
        topology = str(rng.choice(choices, p=np.asarray(weights) / sum(weights)))
        regions: list[tuple[Box, frozenset[str]]] = []

        def strip(a: float, b: float, lo: float, hi: float) -> Box:
            """A box from ``a`` to ``b`` along the short axis and ``lo`` to ``hi`` along the long one."""
            return Box(lo, a, hi, b) if horizontal else Box(a, lo, b, hi)

        near, far = ("S", "N") if horizontal else ("W", "E")
        start, end = ("W", "E") if horizontal else ("S", "N")
        s0 = o.y0 if horizontal else o.x0
        l0 = o.x0 if horizontal else o.y0
        if topology == "ring":
            core = short_m - 2 * wc
            d1 = self._side_depth(core - 2 * dmin - 0.01)
            d2 = self._side_depth(core - d1 - 2 * dmin)
            e1 = self._side_depth((long_m - 2 * wc - 2 * dmin) / 2.0)
            e2 = self._side_depth((long_m - 2 * wc - 2 * dmin - e1) / 2.0)
            a, b = s0 + d1, s0 + short_m - d2
            c1 = strip(a, a + wc, l0, l0 + long_m)
            c2 = strip(b - wc, b, l0, l0 + long_m)
            x1 = strip(a + wc, b - wc, l0 + e1, l0 + e1 + wc)
            x2 = strip(a + wc, b - wc, l0 + long_m - e2 - wc, l0 + long_m - e2)
            self.corridors += [c1, c2, x1, x2]
            self.loops += 1
            if d1 > 0:
                regions.append((strip(s0, a, l0, l0 + long_m), frozenset({far})))
            if d2 > 0:
                regions.append((strip(b, s0 + short_m, l0, l0 + long_m), frozenset({near})))
            regions.append((strip(a + wc, b - wc, l0 + e1 + wc, l0 + long_m - e2 - wc),
                            frozenset({near, far, start, end})))
            if e1 > 0:
                regions.append((strip(a + wc, b - wc, l0, l0 + e1), frozenset({near, far, end})))
            if e2 > 0:
                regions.append((strip(a + wc, b - wc, l0 + long_m - e2, l0 + long_m), frozenset({near, far, start})))
        else:
            d1 = self._side_depth(short_m - wc)
            a = s0 + d1
            spine = strip(a, a + wc, l0, l0 + long_m)
            self.corridors.append(spine)
            cuts = [(l0, l0 + long_m)]
            if topology == "cross":
                p = l0 + float(rng.uniform(dmin + 2.0, long_m - dmin - 2.0 - wx))
                self.corridors.append(strip(s0, s0 + short_m, p, p + wx))
                cuts = [(l0, p), (p + wx, l0 + long_m)]
            for k, (lo, hi) in enumerate(cuts):
                extra: set[str] = set()
                if topology == "cross":
                    extra = {end} if k == 0 else {start}
                if d1 > 0:
                    regions.append((strip(s0, a, lo, hi), frozenset({far} | extra)))
                if s0 + short_m - (a + wc) > 0.01:
                    regions.append((strip(a + wc, s0 + short_m, lo, hi), frozenset({near} | extra)))
        for box, access in regions:
            self.fill(box, access, depth=0)

    def _side_depth(self, available_m: float) -> float:
        """Depth of the region beside a corridor: 0 (the corridor runs along the wall) or >= dmin."""
        dmin = self.spec.depth_m[0]
        if available_m < dmin:
            return 0.0
        if available_m < 2 * dmin or self.rng.random() < 0.15:
            return available_m if self.rng.random() < 0.5 else 0.0
        return float(self.rng.uniform(dmin, available_m - dmin)) if self.rng.random() < 0.8 else available_m

    def fill(self, box: Box, access: frozenset[str], *, depth: int) -> None:
        """Fill one region (touching corridors on its ``access`` sides) with rooms, an open area or corridors."""
        spec, rng = self.spec, self.rng
        dmin, dmax = spec.depth_m
        if box.width < 1.5 or box.height < 1.5:
            self.corridors.append(box)
            return
        if (spec.open_prob > 0 and 30.0 <= box.area <= _OPEN_MAX_M2 and min(box.width, box.height) >= 6.0
                and max(box.width, box.height) <= 25.0 and depth < 4
                and rng.random() < spec.open_prob * min(1.0, box.area / 60.0)):
            self.open_area(box, access)
            return
        options: list[tuple[str, ...]] = []
        weights: list[float] = []
        for a, b in (("S", "N"), ("W", "E")):
            d = _depth(box, a)
            if a in access and b in access and 2 * dmin <= d <= 2 * dmax:
                options.append(("two", a, b))
                weights.append(2.0)
        for s in sorted(access):
            if dmin <= _depth(box, s) <= dmax:
                options.append(("one", s))
                weights.append(1.0 + (box.width if s in "SN" else box.height) / 10.0)
        if options:
            choice = options[int(rng.choice(len(options), p=np.asarray(weights) / sum(weights)))]
            if choice[0] == "two":
                a, b = choice[1], choice[2]
                d = _depth(box, a)
                d1 = float(rng.uniform(max(dmin, d - dmax), min(dmax, d - dmin)))
                first, second = self._cut(box, a, d1)
                self.row(first, a, access)
                self.row(second, b, access)
            else:
                self.row(box, choice[1], access)
            return
        if all(_depth(box, s) < dmin for s in access) or depth >= 6:
            self.small_room(box, access)
            return
        self.split(box, access, depth=depth)

    def _cut(self, box: Box, side: str, d: float) -> tuple[Box, Box]:
        """Cut ``box`` at distance ``d`` from ``side``: the part on ``side`` and the rest."""
        match side:
            case "S":
                return Box(box.x0, box.y0, box.x1, box.y0 + d), Box(box.x0, box.y0 + d, box.x1, box.y1)
            case "N":
                return Box(box.x0, box.y1 - d, box.x1, box.y1), Box(box.x0, box.y0, box.x1, box.y1 - d)
            case "W":
                return Box(box.x0, box.y0, box.x0 + d, box.y1), Box(box.x0 + d, box.y0, box.x1, box.y1)
            case _:
                return Box(box.x1 - d, box.y0, box.x1, box.y1), Box(box.x0, box.y0, box.x1 - d, box.y1)

    def split(self, box: Box, access: frozenset[str], *, depth: int) -> None:
        """Cut a deep region by corridors perpendicular to one of its access sides."""
        spec, rng = self.spec, self.rng
        dmin, dmax = spec.depth_m
        sides = sorted(access, key=lambda s: -(box.width if s in "SN" else box.height))
        if len(sides) > 1 and rng.random() >= 0.7:
            sides = [sides[1], sides[0], *sides[2:]]
        wc = _uniform(rng, spec.branch_corridor_m)
        for side in sides:
            lo, hi = _side_span(box, side)
            length = hi - lo
            feasible = [k for k in range(1, int(length / wc) + 1) if dmin <= (length - k * wc) / (k + 1) <= 2 * dmax]
            if feasible:
                break
        else:
            # No corridor fits: deeper rooms along the longest access side.
            self.row(box, sides[0], access)
            return
        k = int(feasible[0] if rng.random() < 0.6 else rng.choice(feasible[: max(1, min(3, len(feasible)))]))
        child = (length - k * wc) / (k + 1)
        widths = np.full(k + 1, child) * rng.uniform(0.8, 1.2, size=k + 1)
        widths *= (length - k * wc) / widths.sum()
        widths = np.maximum(widths, dmin)
        widths *= (length - k * wc) / widths.sum()
        perp = ("W", "E") if side in "SN" else ("S", "N")
        far = {"S": "N", "N": "S", "W": "E", "E": "W"}[side]
        if far in access:
            self.loops += k
        pos = lo
        for i, w in enumerate(widths.tolist()):
            child_access = set(access) - set(perp)
            if i > 0 or perp[0] in access:
                child_access.add(perp[0])
            if i < k or perp[1] in access:
                child_access.add(perp[1])
            a, b = pos, pos + w
            sub = Box(a, box.y0, b, box.y1) if side in "SN" else Box(box.x0, a, box.x1, b)
            self.fill(sub, frozenset(child_access), depth=depth + 1)
            if i < k:
                corridor = Box(b, box.y0, b + wc, box.y1) if side in "SN" else Box(box.x0, b, box.x1, b + wc)
                self.corridors.append(corridor)
            pos = b + wc

    def row(self, box: Box, side: str, access: frozenset[str]) -> None:
        """A row of rooms filling ``box``, each with a door on ``side``."""
        spec, rng = self.spec, self.rng
        lo, hi = _side_span(box, side)
        length = hi - lo
        d = _depth(box, side)
        wlo = max(spec.width_m[0], spec.room_area_m2[0] / d)
        whi = max(wlo, min(spec.width_m[1], spec.room_area_m2[1] / d))
        count = max(1, int(round(length / float(rng.uniform(wlo, whi)))))
        while count > 1 and length / count < wlo * 0.95:
            count -= 1
        while length / count > whi * 1.05 and length / (count + 1) >= wlo * 0.95:
            count += 1
        widths = rng.uniform(wlo, whi, size=count)
        widths *= length / widths.sum()
        edges = np.concatenate([[lo], lo + np.cumsum(widths)])
        edges[-1] = hi
        perp = ("W", "E") if side in "SN" else ("S", "N")
        rooms: list[Room] = []
        for i in range(count):
            a, b = float(edges[i]), float(edges[i + 1])
            rbox = (Box(a, box.y0, b, box.y1) if side in "SN" else Box(box.x0, a, box.x1, b))
            room = Room(kind="room", box=rbox)
            door_side = side
            end_side = perp[0] if i == 0 else perp[1] if i == count - 1 else None
            if end_side is not None and end_side in access and rng.random() < 0.3:
                door_side = end_side
            self.add_door(room, door_side)
            if end_side is not None and end_side in access and door_side == side and rng.random() < 0.1:
                self.add_door(room, end_side)
                self.loops += 1
            rooms.append(room)
        for left, right in zip(rooms[:-1], rooms[1:], strict=True):
            if rng.random() < spec.second_door_prob:
                shared = perp[1]
                self.add_door(left, shared, partner=right)
                self.loops += 1
        self.rooms += rooms

    def small_room(self, box: Box, access: frozenset[str]) -> None:
        """A region too small to divide: one room (a store, a bathroom) or an alcove of the corridor."""
        if box.width >= 1.8 and box.height >= 1.8 and access:
            room = Room(kind="room", box=box)
            side = max(sorted(access), key=lambda s: box.width if s in "SN" else box.height)
            self.add_door(room, side)
            self.rooms.append(room)
        else:
            self.corridors.append(box)

    def open_area(self, box: Box, access: frozenset[str]) -> None:
        """An open-plan area merged with its corridors, sometimes with a row of rooms along one wall."""
        rng, dmin = self.rng, self.spec.depth_m[0]
        closed = [s for s in ("S", "N", "W", "E") if s not in access]
        if closed and rng.random() < 0.5:
            side = closed[int(rng.integers(len(closed)))]
            if _depth(box, side) >= dmin + 5.0 and (box.width if side in "SN" else box.height) >= 5.0:
                d = float(rng.uniform(dmin, min(4.5, _depth(box, side) - 5.0)))
                strip_box, box = self._cut(box, side, d)
                facing = {"S": "N", "N": "S", "W": "E", "E": "W"}[side]
                self.row(strip_box, facing, frozenset({facing}))
        self.rooms.append(Room(kind="open", box=box, walled=False))

    def add_door(self, room: Room, side: str, *, partner: Room | None = None) -> None:
        """Open a door in ``room``'s wall on ``side`` (shared with ``partner`` if given)."""
        spec, rng = self.spec, self.rng
        width = _uniform(rng, spec.door_m)
        lo, hi = _side_span(room.box, side)
        if partner is not None:
            plo, phi = _side_span(partner.box, "W" if side in "WE" else "S")
            lo, hi = max(lo, plo), min(hi, phi)
        margin = self.wall_m / 2 + 0.25
        if hi - lo - 2 * margin >= width:
            start = float(rng.uniform(lo + margin, hi - margin - width))
        else:
            start = (lo + hi - width) / 2.0
        door = _opening(room.box, side, start, start + width, max(self.wall_m, self.spec.exterior_m))
        room.doors.append(door)
        room.zones.append(door_zone(door))
        if partner is not None:
            partner.doors.append(door)
            partner.zones.append(door_zone(door))

    # --- drawing ----------------------------------------------------------------------------------

    def interior(self, box: Box, *, walled: bool = True) -> Box:
        """The floor inside a box's walls (exterior walls are thicker)."""
        o, t, e = self.outer, self.wall_m / 2.0, self.spec.exterior_m / 2.0
        inner = t if walled else 0.0
        return Box(box.x0 + (e if abs(box.x0 - o.x0) < 1e-6 else inner),
                   box.y0 + (e if abs(box.y0 - o.y0) < 1e-6 else inner),
                   box.x1 - (e if abs(box.x1 - o.x1) < 1e-6 else inner),
                   box.y1 - (e if abs(box.y1 - o.y1) < 1e-6 else inner))

    def draw(self, canvas: Canvas) -> None:
        """Draw the exterior walls, room walls and doors on a solid canvas."""
        canvas.draw(self.outer.inset(self.spec.exterior_m / 2.0), 0)
        draw_rooms(canvas, self.rooms, self.wall_m)


def plan_sliced(kind: str, width_m: float, height_m: float, *, structure_rng: Rng, furniture_rng: Rng,
                resolution_m: float, furnish: bool = True) -> Plan:
    """An office or a house whose exterior walls' centre lines are ``width_m`` x ``height_m``."""
    spec = OFFICE if kind == "office" else HOUSE
    outer = Box(MARGIN_M, MARGIN_M, MARGIN_M + width_m, MARGIN_M + height_m)
    building = SlicedBuilding(structure_rng, spec, outer, kind)
    building.layout()
    (assign_office_kinds if kind == "office" else assign_house_kinds)(building.rooms, structure_rng)
    canvas = Canvas(width_m + 2 * MARGIN_M, height_m + 2 * MARGIN_M, resolution_m=resolution_m)
    building.draw(canvas)
    spaces = [Space("corridor", building.interior(c, walled=False)) for c in building.corridors]
    pieces: list[Piece] = []
    for room in building.rooms:
        interior = building.interior(room.box, walled=room.walled)
        if interior.width <= 0.3 or interior.height <= 0.3:
            continue
        spaces.append(Space(room.kind, interior))
        if not furnish:
            continue
        if room.walled:
            f = Furnisher(canvas, interior, zones=room.zones, doors=room.doors, rng=furniture_rng)
            if kind == "office":
                furnish_office_room(f, room.kind)
            else:
                furnish_house_room(f, room.kind)
        else:
            open_sides = _open_sides(interior, building)
            f = Furnisher(canvas, interior, zones=[], doors=[], rng=furniture_rng, open_sides=open_sides)
            furnish_open_area(f)
        pieces += f.pieces
    return Plan(canvas=canvas, spaces=spaces, pieces=pieces, loops=building.loops)


def _open_sides(interior: Box, building: SlicedBuilding) -> list[Box]:
    """Strips of an open area along the corridors it merges with (kept clear of furniture)."""
    strips = []
    # A corridor (shrunk by 0.1 m) meets a side when it overlaps a 0.25 m band outside that side.
    edges = {"S": Box(interior.x0, interior.y0 - 0.25, interior.x1, interior.y0),
             "N": Box(interior.x0, interior.y1, interior.x1, interior.y1 + 0.25),
             "W": Box(interior.x0 - 0.25, interior.y0, interior.x0, interior.y1),
             "E": Box(interior.x1, interior.y0, interior.x1 + 0.25, interior.y1)}
    bands = {"S": Box(interior.x0, interior.y0, interior.x1, interior.y0 + 1.0),
             "N": Box(interior.x0, interior.y1 - 1.0, interior.x1, interior.y1),
             "W": Box(interior.x0, interior.y0, interior.x0 + 1.0, interior.y1),
             "E": Box(interior.x1 - 1.0, interior.y0, interior.x1, interior.y1)}
    for side, edge in edges.items():
        if any(edge.overlaps(c.inset(0.1)) for c in building.corridors):
            strips.append(bands[side])
    for room in building.rooms:
        for door in room.doors:
            if door.overlaps(interior, 0.05):
                strips.append(door_zone(door, 1.0))
    return strips
