"""Furnishing rooms: desks and chairs in offices, furniture in houses, desk clusters in open plans.

Pure: places ``Piece``s through a ``Furnisher`` (``furniture``), which keeps every room passable.
"""

from __future__ import annotations

import numpy as np

from worlds.canvas import Box, Disc, Shape
from worlds.furniture import Frame, Furnisher, Item, Piece, Rng, leg_chair, legs, solid, star_chair, table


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
