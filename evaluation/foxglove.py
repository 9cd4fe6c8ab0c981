"""cogmap messages as Foxglove messages: what a viewer shows of a run.

Pure: turns decoded wire messages into JSON-able dictionaries of the Foxglove schemas
(``foxglove.LaserScan``, ``foxglove.FrameTransform``, ``foxglove.PoseInFrame``, ``foxglove.Grid``,
``foxglove.SceneUpdate``, ``foxglove.Log``) and holds their JSON Schemas, written here from the
Foxglove schema reference. No I/O, no clock: the caller gives every message its time
(``stamp_ns``, the simulated time the recorder tracks). ``evaluation/record.py`` writes the result
to MCAP as ``json`` messages with ``jsonschema`` schemas.

Frames (REP-103, z up):

- ``world``: the simulator's truth.
- ``odom``: wheel odometry; it starts at the robot's true start pose, so ``world -> odom`` is that
  pose (found from the first ground truth and odometry of one tick: ``truth ∘ odom⁻¹``).
- ``believed``: the belief's own frame; it equals the odometry frame at the first observation, so
  ``odom -> believed`` is the identity and ``world -> believed`` the true start pose too (see
  ``evaluation/report.py`` ``believed_to_world``). Without ground truth (a real robot, a replay
  without ``--with-truth``) ``odom`` is the root and the rest hangs from it.
- ``base_link`` (child of ``odom``, from ``Odometry``): where odometry puts the robot; the laser
  scans are drawn in it, so a drifting odometry shows as scans that slide off the map.
- ``base_true`` (child of ``world``, from ``TruthState``) and ``base_believed`` (child of
  ``believed``, from ``BeliefState``): where the robot really is and where the belief thinks it is.
"""

from __future__ import annotations

import base64
import colorsys
import json
import math
import struct
from dataclasses import dataclass, field
from typing import Any

from schemas.base import Message
from schemas.belief import BeliefState, EdgeInfo, MapUpdate, OccupancyGrid, PlaceInfo
from schemas.geometry import wrap_angle
from schemas.planner import Decision
from schemas.simulator import LaserScan, Odometry, TruthState

WORLD, ODOM, BELIEVED = "world", "odom", "believed"
BASE_ODOM, BASE_TRUE, BASE_BELIEVED = "base_link", "base_true", "base_believed"

TOPIC_SCAN = "/scan"
TOPIC_TF = "/tf"
TOPIC_POSE_TRUE = "/pose/true"
TOPIC_POSE_ODOM = "/pose/odom"
TOPIC_POSE_BELIEVED = "/pose/believed"
TOPIC_GRID = "/belief/grid"
TOPIC_PLACES = "/belief/places"
TOPIC_DECISIONS = "/planner/decisions"

EDGE_MIN_PROBABILITY = 0.05
"""Edges (undirected, best row) less likely than this are not drawn, as in ``map.png``."""

LOG_INFO = 2
INT8 = 2
LINE_LIST = 2

Json = dict[str, Any]
Pose = tuple[float, float, float]


# --- JSON Schemas -----------------------------------------------------------------------------
# Written from the Foxglove schema reference (field names, types, enums); "contentEncoding":
# "base64" tells Foxglove which strings are bytes.

def _number(description: str) -> Json:
    return {"type": "number", "description": description}


def _time(description: str) -> Json:
    return {"type": "object", "title": "time", "description": description,
            "properties": {"sec": {"type": "integer", "minimum": 0},
                           "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}}


def _duration(description: str) -> Json:
    return {"type": "object", "title": "duration", "description": description,
            "properties": {"sec": {"type": "integer"},
                           "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}}


def _xyz(title: str, description: str) -> Json:
    return {"type": "object", "title": title, "description": description,
            "properties": {axis: _number(f"{axis} coordinate") for axis in "xyz"}}


def _quaternion(description: str) -> Json:
    return {"type": "object", "title": "foxglove.Quaternion", "description": description,
            "properties": {axis: _number(f"{axis} value") for axis in "xyzw"}}


def _pose(description: str) -> Json:
    return {"type": "object", "title": "foxglove.Pose", "description": description,
            "properties": {"position": _xyz("foxglove.Vector3", "Position"),
                           "orientation": _quaternion("Orientation")}}


def _color(description: str) -> Json:
    return {"type": "object", "title": "foxglove.Color", "description": description,
            "properties": {c: _number(f"{name} between 0 and 1")
                           for c, name in (("r", "Red"), ("g", "Green"), ("b", "Blue"), ("a", "Alpha"))}}


def _enum(title: str, description: str, values: dict[str, int]) -> Json:
    return {"title": title, "description": description,
            "oneOf": [{"title": name, "const": value} for name, value in values.items()]}


def _schema(name: str, description: str, properties: Json) -> Json:
    return {"title": name, "description": description, "type": "object", "properties": properties}


_SPHERE = {"type": "object", "title": "foxglove.SpherePrimitive", "description": "A sphere or ellipsoid",
           "properties": {"pose": _pose("Centre and orientation"),
                          "size": _xyz("foxglove.Vector3", "Diameter along each axis"),
                          "color": _color("Colour of the sphere")}}
_LINE = {"type": "object", "title": "foxglove.LinePrimitive", "description": "Points connected by lines",
         "properties": {
             "type": _enum("foxglove.LineType", "Drawing primitive",
                           {"LINE_STRIP": 0, "LINE_LOOP": 1, "LINE_LIST": 2}),
             "pose": _pose("Origin of the lines in the frame"),
             "thickness": _number("Line thickness"),
             "scale_invariant": {"type": "boolean", "description": "Thickness in pixels (true) or metres (false)"},
             "points": {"type": "array", "items": _xyz("foxglove.Point3", "A point"), "description": "Points"},
             "color": _color("Colour of the whole line"),
             "colors": {"type": "array", "items": _color("A colour"), "description": "Per-point colours"},
             "indices": {"type": "array", "items": {"type": "integer", "minimum": 0},
                         "description": "Indices into points and colors"}}}
_OTHER_PRIMITIVES = ("arrows", "cubes", "cylinders", "triangles", "texts", "models")

SCHEMAS: dict[str, Json] = {
    "foxglove.LaserScan": _schema("foxglove.LaserScan", "A single scan from a planar laser range-finder", {
        "timestamp": _time("Timestamp of the scan"),
        "frame_id": {"type": "string", "description": "Frame of reference"},
        "pose": _pose("Origin of the scan in the frame; angles turn counter-clockwise about z from +x"),
        "start_angle": _number("Bearing of the first point, radians"),
        "end_angle": _number("Bearing of the last point, radians"),
        "ranges": {"type": "array", "items": {"type": "number"}, "description": "Distances, equally spaced in angle"},
        "intensities": {"type": "array", "items": {"type": "number"}, "description": "Intensities"},
    }),
    "foxglove.FrameTransform": _schema("foxglove.FrameTransform", "A transform between two frames", {
        "timestamp": _time("Timestamp of the transform"),
        "parent_frame_id": {"type": "string", "description": "Parent frame"},
        "child_frame_id": {"type": "string", "description": "Child frame"},
        "translation": _xyz("foxglove.Vector3", "Translation of the child in the parent"),
        "rotation": _quaternion("Rotation of the child in the parent"),
    }),
    "foxglove.PoseInFrame": _schema("foxglove.PoseInFrame", "A timestamped pose in a frame", {
        "timestamp": _time("Timestamp of the pose"),
        "frame_id": {"type": "string", "description": "Frame of the pose"},
        "pose": _pose("Pose in the frame"),
    }),
    "foxglove.Grid": _schema("foxglove.Grid", "A 2D grid of data", {
        "timestamp": _time("Timestamp of the grid"),
        "frame_id": {"type": "string", "description": "Frame of reference"},
        "pose": _pose("Origin of the grid's corner in the frame; the grid lies in its x-y plane"),
        "column_count": {"type": "integer", "minimum": 0, "description": "Number of columns"},
        "cell_size": {"type": "object", "title": "foxglove.Vector2", "description": "Cell size along x and y",
                      "properties": {"x": _number("x length"), "y": _number("y length")}},
        "row_stride": {"type": "integer", "minimum": 0, "description": "Bytes between rows"},
        "cell_stride": {"type": "integer", "minimum": 0, "description": "Bytes between cells of a row"},
        "fields": {"type": "array", "description": "Fields of each cell", "items": {
            "type": "object", "title": "foxglove.PackedElementField", "description": "A field of a cell",
            "properties": {
                "name": {"type": "string", "description": "Name of the field"},
                "offset": {"type": "integer", "minimum": 0, "description": "Byte offset in the cell"},
                "type": _enum("foxglove.NumericType", "Type of the field (little-endian)",
                              {"UNKNOWN": 0, "UINT8": 1, "INT8": 2, "UINT16": 3, "INT16": 4, "UINT32": 5,
                               "INT32": 6, "FLOAT32": 7, "FLOAT64": 8})}}},
        "data": {"type": "string", "contentEncoding": "base64",
                 "description": "Cells, row-major from the origin corner (lowest row first)"},
    }),
    "foxglove.SceneUpdate": _schema("foxglove.SceneUpdate", "An update to the entities of a 3D scene", {
        "deletions": {"type": "array", "description": "Entities to delete", "items": {
            "type": "object", "title": "foxglove.SceneEntityDeletion", "description": "A deletion",
            "properties": {"timestamp": _time("Entities older than this are deleted"),
                           "type": _enum("foxglove.SceneEntityDeletionType", "What to delete",
                                         {"MATCHING_ID": 0, "ALL": 1}),
                           "id": {"type": "string", "description": "Id to delete (MATCHING_ID)"}}}},
        "entities": {"type": "array", "description": "Entities to add or replace", "items": {
            "type": "object", "title": "foxglove.SceneEntity", "description": "A visual element of a scene",
            "properties": {
                "timestamp": _time("Timestamp of the entity"),
                "frame_id": {"type": "string", "description": "Frame of reference"},
                "id": {"type": "string", "description": "Identifier; replaces an entity with the same id"},
                "lifetime": _duration("How long the entity stays; zero: until replaced"),
                "frame_locked": {"type": "boolean", "description": "Follow the frame as it moves"},
                "metadata": {"type": "array", "description": "Key-value metadata", "items": {
                    "type": "object", "title": "foxglove.KeyValuePair", "description": "A key and its value",
                    "properties": {"key": {"type": "string", "description": "Key"},
                                   "value": {"type": "string", "description": "Value"}}}},
                "spheres": {"type": "array", "items": _SPHERE, "description": "Sphere primitives"},
                "lines": {"type": "array", "items": _LINE, "description": "Line primitives"},
                **{name: {"type": "array", "items": {"type": "object"},
                          "description": f"{name.capitalize()} primitives (not used by cogmap)"}
                   for name in _OTHER_PRIMITIVES},
            }}},
    }),
    "foxglove.Log": _schema("foxglove.Log", "A log message", {
        "timestamp": _time("Timestamp of the message"),
        "level": _enum("foxglove.LogLevel", "Log level",
                       {"UNKNOWN": 0, "DEBUG": 1, "INFO": 2, "WARNING": 3, "ERROR": 4, "FATAL": 5}),
        "message": {"type": "string", "description": "Log message"},
        "name": {"type": "string", "description": "Process or node name"},
        "file": {"type": "string", "description": "Filename"},
        "line": {"type": "integer", "minimum": 0, "description": "Line number"},
    }),
}
"""JSON Schema of every Foxglove schema cogmap writes, by schema name."""


def schema_bytes(name: str) -> bytes:
    """The JSON Schema of ``name`` as bytes, for an MCAP ``jsonschema`` schema record."""
    return json.dumps(SCHEMAS[name], separators=(",", ":")).encode()


def encode_json(payload: Json) -> bytes:
    """A Foxglove message as compact JSON bytes (NaN is refused: JSON has none)."""
    return json.dumps(payload, separators=(",", ":"), allow_nan=False).encode()


# --- small geometry ---------------------------------------------------------------------------

def timestamp(stamp_ns: int) -> Json:
    """A Foxglove ``time`` from nanoseconds."""
    sec, nsec = divmod(max(0, int(stamp_ns)), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def quaternion(yaw_rad: float) -> Json:
    """The rotation by ``yaw_rad`` about z."""
    return {"x": 0.0, "y": 0.0, "z": math.sin(yaw_rad / 2.0), "w": math.cos(yaw_rad / 2.0)}


def pose_json(x_m: float, y_m: float, yaw_rad: float = 0.0, z_m: float = 0.0) -> Json:
    """A Foxglove ``Pose`` in the plane."""
    return {"position": {"x": x_m, "y": y_m, "z": z_m}, "orientation": quaternion(yaw_rad)}


def compose(a: Pose, b: Pose) -> Pose:
    """``a ∘ b``: pose ``b`` (given in frame ``a``) in ``a``'s parent frame."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], wrap_angle(a[2] + b[2]))


def invert(a: Pose) -> Pose:
    """The inverse transform of ``a``."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (-(c * a[0] + s * a[1]), s * a[0] - c * a[1], wrap_angle(-a[2]))


def view_rgb(view_id: int) -> tuple[float, float, float]:
    """A distinct colour per view id (golden-ratio hues), components in [0, 1]."""
    return colorsys.hsv_to_rgb((view_id * 0.618_033_988_75) % 1.0, 0.65, 0.95)


# --- messages ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class FoxgloveMessage:
    """One message for a Foxglove channel: its topic, its schema name and its JSON-able body."""

    topic: str
    schema: str
    payload: Json


def laser_scan(scan: LaserScan, *, stamp_ns: int, frame_id: str = BASE_ODOM) -> Json:
    """A ``foxglove.LaserScan`` of ``scan`` (robot frame; ranges rounded to the millimetre).

    Beams without a return read ``range_max_m`` and dropped-out beams 0.0, as on the wire.
    """
    ranges = struct.unpack(f"<{scan.beam_count}f", scan.ranges_m)
    return {"timestamp": timestamp(stamp_ns), "frame_id": frame_id, "pose": pose_json(0.0, 0.0),
            "start_angle": scan.angle_min_rad,
            "end_angle": scan.angle_min_rad + (scan.beam_count - 1) * scan.angle_increment_rad,
            "ranges": [round(r, 3) for r in ranges], "intensities": []}


def frame_transform(parent: str, child: str, pose: Pose, *, stamp_ns: int) -> Json:
    """A ``foxglove.FrameTransform``: ``child``'s pose in ``parent``."""
    return {"timestamp": timestamp(stamp_ns), "parent_frame_id": parent, "child_frame_id": child,
            "translation": {"x": pose[0], "y": pose[1], "z": 0.0}, "rotation": quaternion(pose[2])}


def pose_in_frame(frame_id: str, pose: Pose, *, stamp_ns: int) -> Json:
    """A ``foxglove.PoseInFrame``."""
    return {"timestamp": timestamp(stamp_ns), "frame_id": frame_id, "pose": pose_json(*pose)}


def grid(msg: OccupancyGrid, *, stamp_ns: int, frame_id: str = BELIEVED) -> Json:
    """A ``foxglove.Grid`` of the belief's visibility grid: one int8 field, -1 unknown, 0 free, 100 occupied."""
    return {"timestamp": timestamp(stamp_ns), "frame_id": frame_id,
            "pose": pose_json(msg.origin_x_m, msg.origin_y_m), "column_count": msg.width_cells,
            "cell_size": {"x": msg.cell_m, "y": msg.cell_m}, "row_stride": msg.width_cells, "cell_stride": 1,
            "fields": [{"name": "occupancy", "offset": 0, "type": INT8}],
            "data": base64.b64encode(msg.data).decode("ascii")}


def decision_log(msg: Decision, *, stamp_ns: int) -> Json:
    """A ``foxglove.Log`` line of one decision with the expected-free-energy terms of its candidates."""
    head = f"step {msg.step} {msg.mode.value}: action {msg.action} -> place {msg.target_place_id}"
    if msg.goal_id >= 0:
        head += f" (goal {msg.goal_id})"
    if msg.done:
        head += " (done)"
    if msg.reason:
        head += f"; {msg.reason}"
    # value is the tree search's value of the whole path; the terms are the first move's alone
    terms = [f"a{c.action}->{c.target_place_id}: value {c.value:.3f}, first move: info {c.info_gain:.3f}, utility "
             f"{c.utility:.3f}, collision {c.collision_cost:.3f} (p {c.probability:.2f}, {c.visits} visits)"
             for c in sorted(msg.candidates, key=lambda c: -c.value)]
    text = head + ("\n" + "\n".join(terms) if terms else "") + f"\n{msg.latency_ms:.1f} ms"
    return {"timestamp": timestamp(stamp_ns), "level": LOG_INFO, "message": text, "name": "planner",
            "file": "", "line": 0}


@dataclass
class PlaceGraph:
    """The place graph built up from ``MapUpdate`` deltas: places by id, rows by (place, action).

    A delta carries every changed place and the complete distribution of every changed row, so
    applying them in order gives the belief's map (``MapSnapshot``).
    """

    places: dict[int, PlaceInfo] = field(default_factory=dict)
    rows: dict[tuple[int, int], list[EdgeInfo]] = field(default_factory=dict)
    seq: int = 0

    def apply(self, update: MapUpdate) -> None:
        """Apply one delta."""
        for place in update.places:
            self.places[place.place_id] = place
        changed: dict[tuple[int, int], list[EdgeInfo]] = {}
        for edge in update.edges:
            changed.setdefault((edge.from_place_id, edge.action), []).append(edge)
        self.rows.update(changed)
        self.seq = update.seq

    def edges(self) -> list[EdgeInfo]:
        """Every edge, sorted by (from place, action, to place)."""
        return sorted((e for row in self.rows.values() for e in row),
                      key=lambda e: (e.from_place_id, e.action, e.to_place_id))

    def links(self) -> dict[tuple[int, int], float]:
        """Undirected place pairs and the best probability of a move between them (BLOCKED and loops left out)."""
        best: dict[tuple[int, int], float] = {}
        for row in self.rows.values():
            for e in row:
                if e.to_place_id >= 0 and e.to_place_id != e.from_place_id:
                    pair = (min(e.from_place_id, e.to_place_id), max(e.from_place_id, e.to_place_id))
                    best[pair] = max(best.get(pair, 0.0), e.probability)
        return best


def place_scene(graph: PlaceGraph, *, stamp_ns: int, frame_id: str = BELIEVED) -> Json:
    """A ``foxglove.SceneUpdate`` of the whole place graph (one entity that replaces the previous one).

    Visited places are spheres coloured by their view id; hypothetical ones small grey spheres;
    edges a line list whose segments are darker and more opaque the likelier the move between them.
    """
    spheres = []
    for place in sorted(graph.places.values(), key=lambda p: p.place_id):
        if place.visited and place.view_id >= 0:
            r, g, b = view_rgb(place.view_id)
            size, colour = 0.25, {"r": r, "g": g, "b": b, "a": 1.0}
        else:
            size, colour = 0.14, {"r": 0.6, "g": 0.6, "b": 0.6, "a": 0.6}
        spheres.append({"pose": pose_json(place.x_m, place.y_m, z_m=0.1),
                        "size": {"x": size, "y": size, "z": size}, "color": colour})
    points: list[Json] = []
    colours: list[Json] = []
    for (a, b), p in sorted(graph.links().items()):
        if p <= EDGE_MIN_PROBABILITY or a not in graph.places or b not in graph.places:
            continue
        shade = 0.75 - 0.6 * p
        for place_id in (a, b):
            where = graph.places[place_id]
            points.append({"x": where.x_m, "y": where.y_m, "z": 0.1})
            colours.append({"r": shade, "g": shade, "b": shade, "a": 0.35 + 0.65 * p})
    lines = [{"type": LINE_LIST, "pose": pose_json(0.0, 0.0), "thickness": 0.03, "scale_invariant": False,
              "points": points, "color": {"r": 0.4, "g": 0.4, "b": 0.4, "a": 1.0}, "colors": colours,
              "indices": []}] if points else []
    entity = {"timestamp": timestamp(stamp_ns), "frame_id": frame_id, "id": "place_graph",
              "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False,
              "metadata": [{"key": "map_seq", "value": str(graph.seq)},
                           {"key": "places", "value": str(len(graph.places))}],
              "spheres": spheres, "lines": lines, **{name: [] for name in _OTHER_PRIMITIVES}}
    return {"deletions": [], "entities": [entity]}


class FoxgloveConverter:
    """Turns the stream of a run's messages into Foxglove messages, in order.

    It keeps what a frame tree needs across messages: the robot's true start pose (the ``world ->
    odom`` transform, from the first ground truth that has the odometry of its tick) and the place
    graph (from the map deltas). Pure: no I/O, no clock.
    """

    def __init__(self) -> None:
        self.start: Pose | None = None
        self.graph = PlaceGraph()
        self._odom_by_tick: tuple[int, Pose] | None = None

    def convert(self, msg: Message, *, stamp_ns: int) -> list[FoxgloveMessage]:
        """The Foxglove messages ``msg`` gives (none for messages a viewer does not show).

        Args:
            msg: A decoded cogmap message.
            stamp_ns: The time to give them (the recording's simulated time), nanoseconds.
        """
        match msg:
            case LaserScan():
                return [FoxgloveMessage(TOPIC_SCAN, "foxglove.LaserScan", laser_scan(msg, stamp_ns=stamp_ns))]
            case Odometry():
                pose = (msg.odom_x_m, msg.odom_y_m, msg.odom_yaw_rad)
                self._odom_by_tick = (msg.tick, pose)
                return [self._tf(ODOM, BASE_ODOM, pose, stamp_ns),
                        FoxgloveMessage(TOPIC_POSE_ODOM, "foxglove.PoseInFrame",
                                        pose_in_frame(ODOM, pose, stamp_ns=stamp_ns))]
            case TruthState():
                return self._truth(msg, stamp_ns)
            case BeliefState():
                pose = (msg.believed.x_m, msg.believed.y_m, msg.believed.yaw_rad)
                return [*self._static_frames(stamp_ns), self._tf(BELIEVED, BASE_BELIEVED, pose, stamp_ns),
                        FoxgloveMessage(TOPIC_POSE_BELIEVED, "foxglove.PoseInFrame",
                                        pose_in_frame(BELIEVED, pose, stamp_ns=stamp_ns))]
            case OccupancyGrid():
                return [FoxgloveMessage(TOPIC_GRID, "foxglove.Grid", grid(msg, stamp_ns=stamp_ns))]
            case MapUpdate():
                self.graph.apply(msg)
                return [FoxgloveMessage(TOPIC_PLACES, "foxglove.SceneUpdate",
                                        place_scene(self.graph, stamp_ns=stamp_ns))]
            case Decision():
                return [FoxgloveMessage(TOPIC_DECISIONS, "foxglove.Log", decision_log(msg, stamp_ns=stamp_ns))]
        return []

    def _truth(self, msg: TruthState, stamp_ns: int) -> list[FoxgloveMessage]:
        pose = (msg.true_x_m, msg.true_y_m, msg.true_yaw_rad)
        out: list[FoxgloveMessage] = []
        if self.start is None and self._odom_by_tick is not None and self._odom_by_tick[0] == msg.tick:
            self.start = compose(pose, invert(self._odom_by_tick[1]))
            out.extend(self._static_frames(stamp_ns))
        out.append(self._tf(WORLD, BASE_TRUE, pose, stamp_ns))
        out.append(FoxgloveMessage(TOPIC_POSE_TRUE, "foxglove.PoseInFrame",
                                   pose_in_frame(WORLD, pose, stamp_ns=stamp_ns)))
        return out

    def _static_frames(self, stamp_ns: int) -> list[FoxgloveMessage]:
        """``odom -> believed`` (the identity) and ``world -> odom`` (the true start pose) once it is known.

        Sent again with every belief state so that a viewer that seeks into the middle has them.
        """
        out = [self._tf(ODOM, BELIEVED, (0.0, 0.0, 0.0), stamp_ns)]
        if self.start is not None:
            out.insert(0, self._tf(WORLD, ODOM, self.start, stamp_ns))
        return out

    @staticmethod
    def _tf(parent: str, child: str, pose: Pose, stamp_ns: int) -> FoxgloveMessage:
        return FoxgloveMessage(TOPIC_TF, "foxglove.FrameTransform",
                               frame_transform(parent, child, pose, stamp_ns=stamp_ns))


CONVERTED: tuple[type[Message], ...] = (LaserScan, Odometry, TruthState, BeliefState, OccupancyGrid, MapUpdate,
                                        Decision)
"""The message classes ``FoxgloveConverter`` turns into Foxglove messages."""

TOPIC_SCHEMAS: dict[str, str] = {
    TOPIC_SCAN: "foxglove.LaserScan", TOPIC_TF: "foxglove.FrameTransform", TOPIC_POSE_TRUE: "foxglove.PoseInFrame",
    TOPIC_POSE_ODOM: "foxglove.PoseInFrame", TOPIC_POSE_BELIEVED: "foxglove.PoseInFrame", TOPIC_GRID: "foxglove.Grid",
    TOPIC_PLACES: "foxglove.SceneUpdate", TOPIC_DECISIONS: "foxglove.Log",
}
"""Every Foxglove channel a recording can have, and its schema."""
