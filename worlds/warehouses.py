"""Floor plans of warehouses: halls, rack blocks and aisles, open floor, loading docks, offices, pillars.

``plan_warehouse(width_m, height_m, structure_rng=..., furniture_rng=...)`` returns a ``Plan`` like
``worlds.floorplans.plan_sliced``. The building is one to three halls joined by wide openings (two
openings in a wall close a loop). A loading band with dock doors and staging lanes of pallets may
run along one long exterior wall, a block of small offices may stand in a corner, and the rest of
each hall is cut into bands of racks or of open floor (pallet lanes, box stacks, pallet jacks,
forklifts). Racks follow the AWS RoboMaker ones: bays of 1.8-2.8 m, single rows on walls and double
rows back to back, aisles of 0.9-3 m, cross aisles at both ends, one end (dead-end aisles) or also
in the middle; in the low band a rack is only its thin side panels or corner posts (a low robot
drives under it), in the tall band it is solid. Pillars stand on a structural grid, inside rack rows
or in the open.

Pure: no files; all randomness comes from the two generators passed in.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from worlds.canvas import Box, Canvas, Shape, bounds
from worlds.floorplans import MARGIN_M, Plan, Space
from worlds.furnishing import furnish_office_room
from worlds.furniture import Frame, Furnisher, Item, Piece, Rng, door_zone, solid
from worlds.rooms import Room, draw_rooms

_WAREHOUSE_EXTERIOR_M = 0.3
_HALL_WALL_M = 0.25
_EPS = 1e-6


def _rack_bay(box: Box, *, along_x: bool, style: str, first: bool) -> Piece:
    """One rack bay: in the low band only its side panels (or corner posts), in the tall band all of it."""
    low: list[Shape] = []
    if style == "panels":
        t = 0.05
        ends = (box.x0, box.x1 - t) if along_x else (box.y0, box.y1 - t)
        for k, a in enumerate(ends):
            if k == 0 and not first:
                continue
            low.append(Box(a, box.y0, a + t, box.y1) if along_x else Box(box.x0, a, box.x1, a + t))
    else:
        p = 0.08
        for x in (box.x0, box.x1 - p):
            for y in (box.y0, box.y1 - p):
                low.append(Box(x, y, x + p, y + p))
    return Piece("rack", tuple(low), (box,))


def _rack_zone(zone: Box, rng: Rng, keepouts: Sequence[Box], walls: dict[str, bool]) -> list[Piece]:
    """Rows of racks in a zone: single rows on walls, double rows back to back, aisles of 0.9-3 m.

    Args:
        zone: The floor given to racks, m.
        rng: Random generator.
        keepouts: Boxes no rack may overlap (openings, office fronts, docks).
        walls: For each side of the zone, whether it is a wall (racks may stand against it).
    """
    along_x = bool(rng.random() < 0.5)
    u0, u1 = (zone.x0, zone.x1) if along_x else (zone.y0, zone.y1)
    v0, v1 = (zone.y0, zone.y1) if along_x else (zone.x0, zone.x1)
    start_wall, end_wall = (walls["W"], walls["E"]) if along_x else (walls["S"], walls["N"])
    low_wall, high_wall = (walls["S"], walls["N"]) if along_x else (walls["W"], walls["E"])
    cross = min(float(rng.uniform(2.0, 3.5)), max(1.2, 0.2 * (u1 - u0)))
    style_ends = str(rng.choice(["both", "one", "middle"], p=[0.45, 0.35, 0.2]))
    a, b = u0, u1
    if style_ends in ("both", "middle") or not start_wall:
        a += cross
    if style_ends in ("both", "middle") or not end_wall or rng.random() < 0.5:
        b -= cross
    spans = [(a, b)]
    if style_ends == "middle" and b - a > 2 * 4.0 + cross:
        m = (a + b) / 2 + float(rng.uniform(-0.15, 0.15)) * (b - a)
        spans = [(a, m - cross / 2), (m + cross / 2, b)]
    depth = float(rng.uniform(0.8, 1.2))
    bay = float(rng.uniform(1.8, 2.8))
    style = str(rng.choice(["panels", "posts"]))
    aisle = float(rng.uniform(0.9, 3.0))
    rows: list[tuple[float, float]] = []

    def gap() -> float:
        return float(np.clip(aisle + rng.uniform(-0.2, 0.2), 0.9, 3.0))

    end = v0
    if low_wall and rng.random() < 0.7:
        rows.append((v0, v0 + depth))
        end = v0 + depth
    v = end + (gap() if rows else max(1.2, aisle))
    tail = 0.0 if high_wall else 1.2
    while v + 2 * depth <= v1 - tail + 1e-9:
        rows += [(v, v + depth), (v + depth, v + 2 * depth)]
        end = v + 2 * depth
        v = end + gap()
    if high_wall and v1 - depth - end >= (0.9 if rows else 1.2):
        rows.append((v1 - depth, v1))
    pieces: list[Piece] = []
    for ra, rb in rows:
        for sa, sb in spans:
            n = int((sb - sa) // bay)
            if n < 1:
                continue
            offset = sa + ((sb - sa) - n * bay) / 2
            first = True
            for k in range(n):
                p0, p1 = offset + k * bay, offset + (k + 1) * bay
                box = Box(p0, ra, p1, rb) if along_x else Box(ra, p0, rb, p1)
                if any(box.overlaps(z) for z in keepouts):
                    first = True
                    continue
                pieces.append(_rack_bay(box, along_x=along_x, style=style, first=first))
                first = False
    return pieces


def furnish_open_floor(f: Furnisher, *, loading: bool) -> None:
    """Pallets in block-stacked lanes, box stacks, pallet jacks and forklifts on open warehouse floor."""
    rng = f.rng
    area = f.interior.area
    for _ in range(int(area / float(rng.uniform(12.0, 25.0)))):
        pick = rng.random()
        if pick < 0.45:
            n = int(rng.integers(2, 6))
            length = n * 1.2

            def lane(b: Box, count: int = n) -> Item:
                long_x = b.width >= b.height
                out: Item = []
                for k in range(count):
                    if long_x:
                        cell = Box(b.x0 + k * 1.2, b.y0, b.x0 + (k + 1) * 1.2, b.y1)
                    else:
                        cell = Box(b.x0, b.y0 + k * 1.2, b.x1, b.y0 + (k + 1) * 1.2)
                    out.append(solid("pallet", cell))
                return out

            f.free_spot(length, 1.0, lane, margin_m=0.8 if not loading else 1.6, tries=6)
        elif pick < 0.8:
            w, h = float(rng.uniform(0.6, 2.4)), float(rng.uniform(0.6, 1.6))
            f.free_spot(w, h, lambda b: [solid("box stack", b)], margin_m=0.6, tries=6)
        elif pick < 0.9:
            f.free_spot(0.75, 1.6, lambda b: [solid("pallet jack", b)], margin_m=0.8, tries=4)
        else:
            f.free_spot(1.2, 2.4, lambda b: [solid("forklift", b)], margin_m=1.0, tries=4)


def furnish_loading(f: Furnisher, docks: Sequence[tuple[Frame, float]]) -> None:
    """Staging lanes of pallets in front of some dock doors, at right angles to the dock wall."""
    rng = f.rng
    for frame, u in docks:
        if rng.random() > 0.65:
            continue
        count = int(rng.integers(2, 5))
        lanes = int(rng.integers(1, 3))
        for k in range(lanes):
            a = u - 1.25 + k * 1.4 if lanes == 2 else u - 0.5
            pallets = [solid("pallet", frame.box(a, 1.3 + j * 1.2, a + 1.0, 1.3 + (j + 1) * 1.2)) for j in range(count)]
            f.commit(pallets, frame.box(a - 0.1, 1.2, a + 1.1, 1.4 + count * 1.2))


def plan_warehouse(width_m: float, height_m: float, *, structure_rng: Rng, furniture_rng: Rng,
                   resolution_m: float, furnish: bool = True) -> Plan:
    """A warehouse whose exterior walls' centre lines are ``width_m`` x ``height_m``."""
    rng = structure_rng
    outer = Box(MARGIN_M, MARGIN_M, MARGIN_M + width_m, MARGIN_M + height_m)
    canvas = Canvas(width_m + 2 * MARGIN_M, height_m + 2 * MARGIN_M, resolution_m=resolution_m)
    e = _WAREHOUSE_EXTERIOR_M / 2
    inside = outer.inset(e)
    canvas.draw(inside, 0)
    horizontal = width_m >= height_m
    long_m = inside.width if horizontal else inside.height
    short_m = inside.height if horizontal else inside.width
    area = inside.area
    n_halls = 1
    if area >= 350 and long_m >= 22:
        n_halls = int(rng.choice([1, 2, 3], p=[0.35, 0.45, 0.2]))
        n_halls = max(1, min(n_halls, int(long_m // 11)))
    l0 = inside.x0 if horizontal else inside.y0
    cuts = [l0 + long_m * (k + float(rng.uniform(-0.12, 0.12))) / n_halls for k in range(1, n_halls)]
    bounds_l = [l0, *cuts, l0 + long_m]
    keepouts: list[Box] = []
    spaces: list[Space] = []
    pieces: list[Piece] = []
    loops = 0
    t = _HALL_WALL_M / 2
    s0, s1 = (inside.y0, inside.y1) if horizontal else (inside.x0, inside.x1)
    for c in cuts:
        canvas.draw(Box(c - t, s0, c + t, s1) if horizontal else Box(s0, c - t, s1, c + t), 1)
        n_open = 1 if short_m < 12 or rng.random() < 0.4 else 2
        loops += n_open - 1
        slots = np.sort(rng.uniform(s0 + 1.0, s1 - 5.5, size=n_open))
        last = -1e9
        for a in slots.tolist():
            a = max(a, last + 1.0)
            w = float(rng.uniform(2.5, 4.5))
            if a + w > s1 - 0.5:
                continue
            last = a + w
            opening = Box(c - t - 0.03, a, c + t + 0.03, a + w) if horizontal else Box(a, c - t - 0.03, a + w,
                                                                                        c + t + 0.03)
            canvas.draw(opening, 0)
            keepouts.append(opening.inset(-2.5))
    halls = []
    for k in range(n_halls):
        lo = bounds_l[k] + (t if k > 0 else 0.0)
        hi = bounds_l[k + 1] - (t if k < n_halls - 1 else 0.0)
        halls.append(Box(lo, s0, hi, s1) if horizontal else Box(s0, lo, s1, hi))
    spaces += [Space("hall", h) for h in halls]
    # Loading band with dock doors along one long exterior wall.
    loading_side = None
    loading_band = None
    docks: list[tuple[Frame, float]] = []
    if short_m >= 12 and rng.random() < 0.75:
        near = bool(rng.random() < 0.5)
        loading_side = ("S" if near else "N") if horizontal else ("W" if near else "E")
        depth = float(rng.uniform(4.0, min(8.0, short_m / 3)))
        if horizontal:
            loading_band = Box(inside.x0, inside.y0, inside.x1, inside.y0 + depth) if near else \
                Box(inside.x0, inside.y1 - depth, inside.x1, inside.y1)
        else:
            loading_band = Box(inside.x0, inside.y0, inside.x0 + depth, inside.y1) if near else \
                Box(inside.x1 - depth, inside.y0, inside.x1, inside.y1)
        n_docks = int(long_m // float(rng.uniform(4.5, 7.0)))
        for d in range(n_docks):
            centre = l0 + (d + 0.5) * long_m / n_docks
            if any(abs(centre - c) < 2.5 for c in cuts):
                continue
            frame = Frame(loading_side, inside)
            u = centre - (inside.x0 if horizontal else inside.y0)
            canvas.draw(frame.box(u - 1.5, -0.1, u + 1.5, 0.0), 0)
            for side_u in (u - 1.75, u + 1.5):
                bumper = frame.box(side_u, 0.0, side_u + 0.25, 0.15)
                canvas.draw(bumper, 1)
                pieces.append(solid("dock bumper", bumper))
            keepouts.append(frame.box(u - 1.7, 0.0, u + 1.7, 3.0))
            docks.append((frame, u))
    # An office block in a corner of one hall.
    office_rooms: list[Room] = []
    if area >= 150 and rng.random() < 0.55:
        hall = halls[int(rng.integers(n_halls))]
        sides = [s for s in (("S", "N") if horizontal else ("W", "E")) if s != loading_side]
        side = sides[int(rng.integers(len(sides)))]
        depth = float(rng.uniform(3.0, 4.5))
        n_rooms = int(rng.integers(2, 5))
        frame = Frame(side, hall)
        widths = rng.uniform(3.0, 4.5, size=n_rooms)
        if widths.sum() > frame.length - 4.0:
            widths *= max(0.0, frame.length - 4.0) / widths.sum()
        if widths.min() >= 2.6 and frame.reach >= depth + 6.0:
            at_start = bool(rng.random() < 0.5)
            u = 0.0 if at_start else frame.length - float(widths.sum())
            wall = 0.12
            for w in widths.tolist():
                room = Room("office", frame.box(u + (wall / 2 if u == 0 else 0.0), 0.0, u + w, depth))
                lo, hi = u + 0.4, u + w - 1.3
                du = float(rng.uniform(lo, hi)) if hi > lo else u + (w - 0.9) / 2
                door = frame.box(du, depth - wall / 2 - 0.03, du + 0.9, depth + wall / 2 + 0.03)
                room.doors.append(door)
                room.zones.append(door_zone(door))
                office_rooms.append(room)
                u += w
            block = bounds([r.box for r in office_rooms])
            draw_rooms(canvas, office_rooms, wall)
            keepouts.append(block.inset(-1.6))
            for room in office_rooms:
                interior = room.box.inset(wall / 2)
                room.kind = "office" if rng.random() < 0.7 else ("meeting" if interior.area >= 12 else "storage")
                spaces.append(Space(room.kind, interior))
                if furnish:
                    f = Furnisher(canvas, interior, zones=room.zones, doors=room.doors, rng=furniture_rng)
                    furnish_office_room(f, room.kind)
                    pieces += f.pieces
    # Zones of each hall: bands of racks or open floor across the hall's long axis.
    racks: list[Piece] = []
    open_zones: list[tuple[Box, bool]] = []
    if loading_band is not None:
        for hall in halls:
            if hall.overlaps(loading_band):
                open_zones.append((Box(max(hall.x0, loading_band.x0), max(hall.y0, loading_band.y0),
                                       min(hall.x1, loading_band.x1), min(hall.y1, loading_band.y1)), True))
    for hall in halls:
        free = hall
        if loading_band is not None and hall.overlaps(loading_band):
            match loading_side:
                case "S":
                    free = Box(hall.x0, loading_band.y1, hall.x1, hall.y1)
                case "N":
                    free = Box(hall.x0, hall.y0, hall.x1, loading_band.y0)
                case "W":
                    free = Box(loading_band.x1, hall.y0, hall.x1, hall.y1)
                case _:
                    free = Box(hall.x0, hall.y0, loading_band.x0, hall.y1)
        along = "x" if free.width >= free.height else "y"
        length = free.width if along == "x" else free.height
        n_bands = int(rng.integers(1, max(1, min(3, int(length // 10.0))) + 1))
        cuts_f = (np.arange(1, n_bands) + rng.uniform(-0.15, 0.15, size=n_bands - 1)) / n_bands
        edges = np.concatenate([[0.0], cuts_f, [1.0]]) * length
        kinds = ["racks" if rng.random() < 0.65 else "open" for _ in range(n_bands)]
        if "racks" not in kinds and rng.random() < 0.7:
            kinds[int(rng.integers(n_bands))] = "racks"
        for k in range(n_bands):
            a, b = float(edges[k]), float(edges[k + 1])
            zone = (Box(free.x0 + a, free.y0, free.x0 + b, free.y1) if along == "x"
                    else Box(free.x0, free.y0 + a, free.x1, free.y0 + b))
            if kinds[k] == "racks" and zone.width >= 3.0 and zone.height >= 3.0:
                walls = {"S": abs(zone.y0 - inside.y0) < _EPS, "N": abs(zone.y1 - inside.y1) < _EPS,
                         "W": abs(zone.x0 - inside.x0) < _EPS, "E": abs(zone.x1 - inside.x1) < _EPS}
                racks += _rack_zone(zone.inset(0.05), rng, keepouts, walls)
            else:
                open_zones.append((zone, False))
    for piece in racks:
        for shape in piece.low:
            canvas.draw(shape, 1)
        for shape in piece.tall:
            canvas.draw(shape, 1, low=False)
    pieces += racks
    rack_boxes = [p.tall[0] for p in racks if p.tall and isinstance(p.tall[0], Box)]
    # Pillars on a structural grid: inside rack rows, or free-standing with room around them.
    sx, sy = float(rng.uniform(7.0, 12.0)), float(rng.uniform(7.0, 12.0))
    size = float(rng.uniform(0.3, 0.5))
    ox, oy = float(rng.uniform(2.0, 2.0 + sx)), float(rng.uniform(2.0, 2.0 + sy))
    for hall in halls:
        area_ok = hall.inset(1.5)
        x = inside.x0 + ox
        while x < inside.x1:
            y = inside.y0 + oy
            while y < inside.y1:
                pillar = Box(x - size / 2, y - size / 2, x + size / 2, y + size / 2)
                if area_ok.contains(pillar) and not any(pillar.overlaps(z) for z in keepouts):
                    in_rack = any(r.contains(pillar) for r in rack_boxes)
                    clear = not any(pillar.overlaps(r, 1.0) for r in rack_boxes)
                    if in_rack or clear:
                        canvas.draw(pillar, 1)
                        pieces.append(solid("pillar", pillar))
                y += sy
            x += sx
    for zone, loading in open_zones if furnish else []:
        # The zone's sides that are not exterior walls join it to the rest of the hall.
        sides = []
        if zone.y0 > inside.y0 + 0.01:
            sides.append(Box(zone.x0, zone.y0, zone.x1, zone.y0 + 1.0))
        if zone.y1 < inside.y1 - 0.01:
            sides.append(Box(zone.x0, zone.y1 - 1.0, zone.x1, zone.y1))
        if zone.x0 > inside.x0 + 0.01:
            sides.append(Box(zone.x0, zone.y0, zone.x0 + 1.0, zone.y1))
        if zone.x1 < inside.x1 - 0.01:
            sides.append(Box(zone.x1 - 1.0, zone.y0, zone.x1, zone.y1))
        dock_zones = [frame.box(u - 1.7, 0.0, u + 1.7, 3.0) for frame, u in docks]
        zones = [z for z in keepouts if not any(z is d or z == d for d in dock_zones)] if loading else keepouts
        f = Furnisher(canvas, zone, zones=zones, doors=[], rng=furniture_rng, open_sides=sides)
        if loading:
            here = [(frame, u) for frame, u in docks if zone.overlaps(frame.box(u - 1.5, 0.0, u + 1.5, 1.0))]
            furnish_loading(f, here)
        furnish_open_floor(f, loading=loading)
        pieces += f.pieces
    return Plan(canvas=canvas, spaces=spaces, pieces=pieces, loops=loops)
