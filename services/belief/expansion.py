"""Map expansion: hypothetical places and predicted transitions where the lidar shows free space.

Pure: edits a ``MapEditor`` in place, no I/O. A sector's free distance (perception's robot-wide
corridor) decides whether a move along it is predicted to work (``corridor_clear``); free sectors
grow chains of hypothetical places, never beyond the measured free distance minus the robot radius.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable

import numpy as np

from schemas.geometry import TWO_PI, reverse_action, sector_mid, sector_of, sector_width
from services.belief.config import BeliefConfig
from services.belief.graph import BLOCKED, BoolArray, FloatArray, MapEditor
from services.belief.passage import Passage


def rotate_sectors(free_m: Iterable[float], offset_rad: float) -> FloatArray:
    """Free distances of sectors re-expressed in a frame rotated by ``offset_rad`` (conservative).

    Sector k of the new frame covers new-frame yaw ``[k, k+1) * w``, i.e. old-frame yaw shifted by
    ``-offset_rad``; it gets the minimum of the old sectors it overlaps.

    Args:
        free_m: Free distance per sector in the old frame, shape (n,), metres.
        offset_rad: New-frame yaw minus old-frame yaw of the same direction.

    Returns:
        Free distance per sector in the new frame, shape (n,).
    """
    old = np.asarray(list(free_m), dtype=np.float64)
    n = len(old)
    width = sector_width(n)
    shift = -offset_rad / width
    whole = math.floor(shift + 1e-9)
    if abs(shift - round(shift)) < 1e-9:
        return np.roll(old, -round(shift))
    first = np.roll(old, -whole)
    second = np.roll(old, -(whole + 1))
    return np.minimum(first, second)


def corridor_clear(target_dx: float, target_dy: float, free_m: FloatArray, *, radius_m: float) -> bool:
    """Whether a disc of ``radius_m`` can slide from the origin to (dx, dy) given sector free distances.

    Sector k says there is no obstacle closer than ``free_m[k]`` within its yaw range
    ``[k, k+1) * 2*pi/n``. The nearest point of that obstacle region to the segment is on the arc of
    radius ``free_m[k]``, at the sector angle closest to the segment's bearing, so the test is exact
    for that model: every such point must be at least ``radius_m`` from the segment. In the
    segment's own sector this is ``distance <= free - radius``: never beyond the measured free space.

    Args:
        target_dx: Target x relative to the robot, metres (same frame as the sectors).
        target_dy: Target y relative to the robot, metres.
        free_m: Free distance per sector, shape (n,), metres.
        radius_m: Robot radius, metres.

    Returns:
        True when the corridor is free.
    """
    return bool(corridor_clear_many(np.array([[target_dx, target_dy]]), free_m, radius_m=radius_m)[0])


def corridor_clear_many(targets: FloatArray, free_m: FloatArray, *, radius_m: float) -> BoolArray:
    """``corridor_clear`` for many targets at once.

    Args:
        targets: Target offsets from the robot, shape (M, 2), metres.
        free_m: Free distance per sector, shape (n,), metres.
        radius_m: Robot radius, metres.

    Returns:
        Shape (M,): True where the corridor to the target is free.
    """
    n = len(free_m)
    width = sector_width(n)
    length = np.hypot(targets[:, 0], targets[:, 1])[:, None]
    bearing = (np.arctan2(targets[:, 1], targets[:, 0]) % TWO_PI)[:, None]
    rel = (bearing - np.arange(n)[None, :] * width) % TWO_PI
    delta = np.where(rel < width, 0.0, np.minimum(rel - width, TWO_PI - rel))
    delta = np.minimum(delta, math.pi)
    free = np.asarray(free_m, dtype=np.float64)[None, :]
    along = free * np.cos(delta)
    perp = free * np.sin(delta)
    dist = np.where(along < 0, free, np.where(along > length, np.hypot(along - length, perp), perp))
    ok = np.all(dist >= radius_m - 1e-9, axis=1)
    return ok | (length[:, 0] < 1e-9)


def expand_sectors(editor: MapEditor, place: int, bx: float, by: float, free: FloatArray, weight: float,
                   config: BeliefConfig, passable: Passage | None = None, looked: BoolArray | None = None) -> None:
    """Predicted transitions and hypothetical places along free sectors, from the robot's position.

    For each sector k: the target is the nearest existing place in the sector within
    ``sector_reach_m``, else a point ``step_m`` along the mid-angle (merged with a place within the
    influence radius, else created as a hypothetical place). If the way there is free for the
    robot's body, the row n[place, k] gains ``predicted_forward`` (reverse: ``predicted_reverse``);
    otherwise the target loses ``predicted_blocked_*`` and BLOCKED gains as much. Free sectors
    continue as a chain of up to ``expansion_depth`` places, each checked from the robot.

    "Free for the body" is decided by the visibility grid when there is one (``passable``: every
    point of the segment on a seen free cell with the robot's clearance, the first radius excepted:
    a door seen at an angle is open, though no 30-degree sector sees through it), else by the
    sector distances (``corridor_clear``: never beyond free distance minus robot radius,
    neighbouring sectors included).

    Args:
        editor: The map being edited.
        place: The place the robot is at (most probable).
        bx: Robot x, believed frame, metres.
        by: Robot y, metres.
        free: Free distance per sector in the believed frame, shape (n,), metres.
        weight: qs(place), scales every update.
        config: Model parameters.
        passable: Where the body fits on this step's grid (``passage.passage``), or None.
        looked: Shape (n,): the sectors the sweep covered (``sweep.looked_sectors``); the others are
            left alone (no place, no evidence). None: every sector.
    """
    n = config.body.sector_count
    rates = config.learning
    kw = {"max_targets": config.max_targets, "count_cap": config.count_cap}
    radius = config.body.radius_m
    nearest: dict[int, int] = {}
    for p in editor.near(bx, by, config.sector_reach_m):
        if p == place:
            continue
        ox, oy = editor.xy[p, 0] - bx, editor.xy[p, 1] - by
        if math.hypot(ox, oy) < 1e-6:
            continue
        nearest.setdefault(sector_of(math.atan2(oy, ox), n), p)
    depth = max(1, config.expansion_depth)
    mids = np.array([sector_mid(k, n) for k in range(n)])
    steps = np.arange(1, depth + 1) * config.body.step_m
    points = np.stack([np.outer(steps, np.cos(mids)), np.outer(steps, np.sin(mids))], axis=-1).astype(np.float64)

    def clear_to(offsets: FloatArray) -> BoolArray:
        if passable is not None:
            return passable.clear_many(bx, by, offsets, skip_m=radius)
        return corridor_clear_many(offsets, free, radius_m=radius)

    clear = clear_to(points.reshape(-1, 2)).reshape(depth, n)
    existing_ids = sorted(set(nearest.values()))
    existing_clear: dict[int, bool] = {}
    if existing_ids:
        ok = clear_to(editor.xy[np.array(existing_ids)] - (bx, by))
        existing_clear = {p: bool(c) for p, c in zip(existing_ids, ok, strict=True)}

    for k in range(n):
        if looked is not None and not looked[k]:
            continue
        target = nearest.get(k, -1)
        if target >= 0:
            is_clear = existing_clear[target]
        else:
            is_clear = bool(clear[0, k])
            if is_clear and config.expansion_depth > 0:
                target = _merge_or_create(editor, bx, by, points[0, k], clear_to, place, config)
        back = reverse_action(k, n)
        if target >= 0 and is_clear:
            editor.update_row(place, k, target, rates.predicted_forward * weight, **kw)
            editor.update_row(target, back, place, rates.predicted_reverse * weight, **kw)
        elif target >= 0:
            editor.update_row(place, k, target, rates.predicted_blocked_forward * weight, **kw)
            editor.update_row(place, k, BLOCKED, -rates.predicted_blocked_forward * weight, **kw)
            editor.update_row(target, back, place, rates.predicted_blocked_reverse * weight, **kw)
            editor.update_row(target, back, BLOCKED, -rates.predicted_blocked_reverse * weight, **kw)
        elif not is_clear:
            editor.update_row(place, k, BLOCKED, -rates.predicted_blocked_forward * weight, **kw)
        if not is_clear or target < 0:
            continue
        previous = target
        for j in range(1, config.expansion_depth):
            if not clear[j, k]:
                break
            nxt = _merge_or_create(editor, bx, by, points[j, k], clear_to, place, config)
            if nxt < 0 or nxt == previous:
                continue
            vx, vy = editor.xy[nxt] - editor.xy[previous]
            act = sector_of(math.atan2(vy, vx), n)
            editor.update_row(previous, act, nxt, rates.predicted_forward * weight, **kw)
            editor.update_row(nxt, reverse_action(act, n), previous, rates.predicted_reverse * weight, **kw)
            previous = nxt


def _merge_or_create(editor: MapEditor, bx: float, by: float, offset: FloatArray,
                     clear_to: Callable[[FloatArray], BoolArray], place: int, config: BeliefConfig) -> int:
    """The place for a free point: an existing one within the influence radius, or a new one; -1 if none.

    An existing place is used only if the corridor to it is free too; the robot's own place is never
    a target.
    """
    x, y = bx + float(offset[0]), by + float(offset[1])
    close = editor.near(x, y, config.influence_radius_m)
    if close:
        existing = close[0]
        if existing == place:
            return -1
        return existing if bool(clear_to((editor.xy[existing] - (bx, by)).reshape(1, 2))[0]) else -1
    return editor.add_place(x, y, visited=False)
