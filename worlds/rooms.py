"""Rooms of a floor plan: the rectangle, its doors and what it is used for (office, kitchen, bedroom...).

Pure: drawing on a ``Canvas`` and seeded choices only.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from worlds.canvas import Box, Canvas
from worlds.furniture import Rng


@dataclass
class Room:
    """A rectangle of the floor plan on wall centre lines, with its doors (openings through walls)."""

    kind: str
    box: Box
    walled: bool = True
    doors: list[Box] = field(default_factory=list)
    zones: list[Box] = field(default_factory=list)


def draw_rooms(canvas: Canvas, rooms: Sequence[Room], wall_m: float) -> None:
    """Draw the walls of walled rooms (centred on their boxes' edges), then open their doors."""
    t = wall_m / 2.0
    for room in rooms:
        if not room.walled:
            continue
        b = room.box
        for wall in (Box(b.x0 - t, b.y0 - t, b.x1 + t, b.y0 + t), Box(b.x0 - t, b.y1 - t, b.x1 + t, b.y1 + t),
                     Box(b.x0 - t, b.y0 - t, b.x0 + t, b.y1 + t), Box(b.x1 - t, b.y0 - t, b.x1 + t, b.y1 + t)):
            canvas.draw(wall, 1)
    for room in rooms:
        for door in room.doors:
            canvas.draw(door, 0)


def assign_office_kinds(rooms: list[Room], rng: Rng) -> None:
    """Make each walled room an office, meeting room, kitchen or store, by its size (in place)."""
    kitchens = 0
    for room in rooms:
        if room.kind == "open":
            continue
        area = room.box.area
        if area < 5.0:
            room.kind = "storage"
        elif area >= 13.0 and rng.random() < 0.3:
            room.kind = "meeting"
        elif kitchens * 15 < len(rooms) and 7.0 <= area <= 20.0 and rng.random() < 0.15:
            room.kind = "kitchen"
            kitchens += 1
        else:
            room.kind = "office"


def assign_house_kinds(rooms: list[Room], rng: Rng) -> None:
    """Make the rooms of a house a living room, bathrooms, a kitchen, bedrooms... by size (in place)."""
    """The largest room is the living room, the smallest are bathrooms, then a kitchen; the rest sleep."""
    order = sorted(range(len(rooms)), key=lambda i: -rooms[i].box.area)
    kinds = ["bedroom"] * len(rooms)
    if not order:
        return
    kinds[order[0]] = "living"
    rest = order[1:]
    baths = max(1, len(rooms) // 5) if len(rest) >= 2 else 0
    for i in rest[len(rest) - baths:]:
        kinds[i] = "bathroom"
    middle = rest[: len(rest) - baths]
    if middle:
        picks = [int(i) for i in rng.permutation(middle)]
        extra = ["kitchen"] + ["dining", "study", "storage"] * (len(rooms) // 10)
        for i, kind in zip(picks, extra, strict=False):
            kinds[i] = kind
    for room, kind in zip(rooms, kinds, strict=True):
        room.kind = kind
