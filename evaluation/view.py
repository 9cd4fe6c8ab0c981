"""``cogmap view``'s engine: a live map of a run in the browser, served on 127.0.0.1 only.

Three parts, each small:

- ``ViewModel`` folds bus messages into what the page draws: the place graph (``MapUpdate`` deltas on
  top of a ``MapSnapshot``), the belief's occupancy grid, the believed and true poses with their
  trails, coverage, and the last decisions with their expected-free-energy terms. It holds no bus,
  socket or clock; each part carries a version so a client is sent only what changed.
- ``BusFeed`` subscribes the model to a ``Bus`` and, from one worker thread, asks the belief for a
  snapshot of the map and its grid when it starts (a viewer may join mid-run) or misses a delta.
- ``ViewServer`` is a stdlib ``http.server`` on ``127.0.0.1``: ``/`` is one HTML page with a canvas
  and its script (``evaluation/static/view.html``, no build step), ``/events`` streams the parts as
  server-sent events, throttled per part (poses 10 Hz, map and decisions 2 Hz, grid 1 Hz), and
  ``/state.json`` returns everything at once. A request whose Host is not a loopback name is
  refused, so a web page elsewhere cannot read the run through DNS rebinding.

Frames: the page draws in the world frame. The believed frame began at the true start pose, which
``TruthState`` carries, so believed points are placed by ``start ∘ believed`` (as
``evaluation.report.believed_to_world``); without truth (a real robot) the page draws the believed
frame as it is.
"""

from __future__ import annotations

import base64
import json
import logging
import math
import queue
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import Any

import numpy as np

from runtime.bus import Bus, Closeable
from schemas.base import Message
from schemas.belief import (
    BeliefState,
    EdgeInfo,
    GridRequest,
    MapSnapshot,
    MapSnapshotRequest,
    MapUpdate,
    OccupancyGrid,
    PlaceInfo,
)
from schemas.errors import ConfigError
from schemas.planner import Decision
from schemas.simulator import TruthState
from worlds.maps import World

log = logging.getLogger(__name__)

HOST = "127.0.0.1"
LOCAL_NAMES = frozenset({"127.0.0.1", "localhost", "[::1]"})  # Host headers served (an SSH tunnel's too)
PARTS = ("world", "map", "grid", "pose", "decisions")
# minimum seconds between two sends of a part to one client
PERIOD_S: dict[str, float] = {"world": 0.0, "map": 0.5, "grid": 1.0, "pose": 0.1, "decisions": 0.5}
MAX_WORLD_PX = 1500  # a larger world map is reduced by block maximum before it is sent


def world_part(world: World) -> dict[str, Any]:
    """The world map as the page draws it: one byte per cell, 0 free, 1 solid, 2 solid above the lidar.

    Rows run from the highest y down (image order, as ``World.solid``); a map larger than
    ``MAX_WORLD_PX`` on a side is reduced by an integer factor, keeping every solid cell.
    """
    cells = np.where(world.solid, 1, np.where(world.tall_solid, 2, 0)).astype(np.uint8)
    factor = max(1, math.ceil(max(cells.shape) / MAX_WORLD_PX))
    if factor > 1:
        rows, cols = (math.ceil(n / factor) * factor for n in cells.shape)
        padded = np.zeros((rows, cols), np.uint8)
        padded[: cells.shape[0], : cells.shape[1]] = cells
        blocks = padded.reshape(rows // factor, factor, cols // factor, factor)
        solid = (blocks == 1).any(axis=(1, 3))
        tall = (blocks == 2).any(axis=(1, 3))
        cells = np.where(solid, 1, np.where(tall, 2, 0)).astype(np.uint8)
        # the padding was added at the bottom: the origin stays the lower-left corner of the padded map
        origin_y = world.origin_y_m - (rows - world.shape[0]) * world.resolution_m
    else:
        origin_y = world.origin_y_m
    return {"name": world.name, "origin": [world.origin_x_m, origin_y], "cell_m": world.resolution_m * factor,
            "width": int(cells.shape[1]), "height": int(cells.shape[0]),
            "data": base64.b64encode(np.ascontiguousarray(cells).tobytes()).decode()}


def grid_part(grid: OccupancyGrid) -> dict[str, Any]:
    """The belief's occupancy grid for the page (bytes as sent: 255 unknown, 0 free, 100 occupied)."""
    return {"step": grid.step, "origin": [grid.origin_x_m, grid.origin_y_m], "cell_m": grid.cell_m,
            "width": grid.width_cells, "height": grid.height_cells, "data": base64.b64encode(grid.data).decode()}


def _place_row(p: PlaceInfo) -> list[Any]:
    return [p.place_id, round(p.x_m, 3), round(p.y_m, 3), p.visited, p.view_id,
            None if p.novelty_m2 is None else round(p.novelty_m2, 2)]


@dataclass
class _Trail:
    """A polyline that grows by a point each time the pose moved at least ``step_m``."""

    step_m: float
    points: list[tuple[float, float]] = field(default_factory=list)

    def add(self, x_m: float, y_m: float) -> None:
        if not self.points or math.hypot(x_m - self.points[-1][0], y_m - self.points[-1][1]) >= self.step_m:
            self.points.append((round(x_m, 3), round(y_m, 3)))


class ViewModel:
    """What the page shows, folded from bus messages. Thread-safe; no bus, socket or clock.

    Args:
        world: The world map to draw under everything, or None (the belief's grid is drawn instead).
        decisions_kept: How many of the last decisions are shown.
        candidates_kept: How many candidates of each decision are shown (best value first).
        trail_step_m: Spacing of trail points, metres.
    """

    def __init__(self, world: World | None = None, *, decisions_kept: int = 8, candidates_kept: int = 6,
                 trail_step_m: float = 0.05):
        self.lock = threading.Lock()
        self.versions: dict[str, int] = dict.fromkeys(PARTS, 0)
        self.world = world_part(world) if world is not None else None
        if self.world is not None:
            self.versions["world"] = 1
        self.decisions_kept = decisions_kept
        self.candidates_kept = candidates_kept
        self.places: dict[int, PlaceInfo] = {}
        self.rows: dict[tuple[int, int], list[EdgeInfo]] = {}
        self.map_seq: int | None = None
        self.grid: dict[str, Any] | None = None
        self.truth: TruthState | None = None
        self.belief: BeliefState | None = None
        self.decisions: list[Decision] = []
        self.true_trail = _Trail(trail_step_m)
        self.believed_trail = _Trail(trail_step_m)
        self.run = 0  # bumped when a new run starts in the same key space (trails are cleared)

    def _bump(self, *names: str) -> None:
        for name in names:
            self.versions[name] += 1

    def on_message(self, msg: Message) -> bool:
        """Fold one message in; True when the map needs a snapshot (a missed or out-of-order delta)."""
        with self.lock:
            match msg:
                case TruthState():
                    self._on_truth(msg)
                case BeliefState():
                    self.belief = msg
                    self.believed_trail.add(msg.believed.x_m, msg.believed.y_m)
                    self._bump("pose")
                    return self.map_seq is not None and msg.map_seq > self.map_seq
                case MapUpdate():
                    return self._on_map_update(msg)
                case MapSnapshot():
                    self._on_snapshot(msg)
                case OccupancyGrid():
                    self.grid = grid_part(msg)
                    self._bump("grid")
                case Decision():
                    self.decisions = [*self.decisions[-(self.decisions_kept - 1):], msg]
                    self._bump("decisions")
        return False

    def _on_truth(self, t: TruthState) -> None:
        old = self.truth
        if old is not None and ((t.start_x_m, t.start_y_m, t.start_yaw_rad) !=
                                (old.start_x_m, old.start_y_m, old.start_yaw_rad) or t.tick + 100 < old.tick):
            self.true_trail.points.clear()
            self.believed_trail.points.clear()
            self.run += 1
        self.truth = t
        self.true_trail.add(t.true_x_m, t.true_y_m)
        self._bump("pose")

    def _on_map_update(self, m: MapUpdate) -> bool:
        if m.seq == 1 and self.map_seq is not None and self.map_seq > 1:  # the belief started afresh
            self.places.clear()
            self.rows.clear()
        elif self.map_seq is not None and m.seq <= self.map_seq:
            return False  # a repeat, or older than the snapshot we hold
        gap = self.map_seq is not None and m.seq not in (1, self.map_seq + 1)
        self._apply(m.places, m.edges)
        self.map_seq = m.seq
        return gap

    def _on_snapshot(self, s: MapSnapshot) -> None:
        """Replace the map (deltas after ``s.seq`` apply on top; a missing one asks again)."""
        self.places.clear()
        self.rows.clear()
        self._apply(s.places, s.edges)
        self.map_seq = s.seq

    def _apply(self, places: list[PlaceInfo], edges: list[EdgeInfo]) -> None:
        for p in places:
            self.places[p.place_id] = p
        changed: dict[tuple[int, int], list[EdgeInfo]] = {}
        for e in edges:
            changed.setdefault((e.from_place_id, e.action), []).append(e)
        self.rows.update(changed)
        self._bump("map")

    def part(self, name: str) -> dict[str, Any] | None:
        """The current content of one part (None while it has none)."""
        with self.lock:
            if name == "world":
                return self.world
            if name == "grid":
                return self.grid
            if name == "map":
                return self._map_part()
            if name == "pose":
                return self._pose_part()
            if name == "decisions":
                return {"decisions": [self._decision_row(d) for d in self.decisions]}
        raise KeyError(name)

    def trails(self, true_from: int, believed_from: int) -> dict[str, Any]:
        """Trail points from the given indices on (a client keeps what it was sent)."""
        with self.lock:
            return {"run": self.run, "true_from": true_from, "true": self.true_trail.points[true_from:],
                    "believed_from": believed_from, "believed": self.believed_trail.points[believed_from:]}

    def trail_lengths(self) -> tuple[int, int, int]:
        """``(run, true points, believed points)``."""
        with self.lock:
            return self.run, len(self.true_trail.points), len(self.believed_trail.points)

    def _map_part(self) -> dict[str, Any]:
        best: dict[tuple[int, int], float] = {}
        for row in self.rows.values():
            for e in row:
                if e.to_place_id >= 0 and e.to_place_id != e.from_place_id:
                    pair = (min(e.from_place_id, e.to_place_id), max(e.from_place_id, e.to_place_id))
                    best[pair] = max(best.get(pair, 0.0), e.probability)
        edges = [[a, b, round(p, 3)] for (a, b), p in sorted(best.items())
                 if p > 0.05 and a in self.places and b in self.places]
        return {"seq": self.map_seq, "places": [_place_row(p) for p in self.places.values()], "edges": edges}

    def _pose_part(self) -> dict[str, Any]:
        t, b = self.truth, self.belief
        out: dict[str, Any] = {"run": self.run, "truth": None, "belief": None}
        if t is not None:
            out["truth"] = {"tick": t.tick, "sim_time_s": round(t.sim_time_s, 2), "distance_m": round(t.distance_m, 2),
                            "coverage": round(t.coverage_fraction, 4), "contacts": t.contacts,
                            "pose": [round(t.true_x_m, 3), round(t.true_y_m, 3), round(t.true_yaw_rad, 3)],
                            "start": [t.start_x_m, t.start_y_m, t.start_yaw_rad]}
        if b is not None:
            out["belief"] = {"step": b.step, "place_id": b.current_place_id, "localised": b.localised,
                             "confidence": round(b.confidence, 3), "places": b.place_count, "views": b.view_count,
                             "pose": [round(b.believed.x_m, 3), round(b.believed.y_m, 3),
                                      round(b.believed.yaw_rad, 3)]}
        return out

    def _decision_row(self, d: Decision) -> dict[str, Any]:
        best = sorted(d.candidates, key=lambda c: c.value, reverse=True)[: self.candidates_kept]
        return {"step": d.step, "mode": d.mode.value, "action": d.action, "target": d.target_place_id,
                "done": d.done, "reason": d.reason, "latency_ms": round(d.latency_ms, 1),
                "candidates": [{"action": c.action, "target": c.target_place_id, "info_gain": round(c.info_gain, 3),
                                "utility": round(c.utility, 3), "collision_cost": round(c.collision_cost, 3),
                                "value": round(c.value, 3), "visits": c.visits, "probability": round(c.probability, 3)}
                               for c in best]}

    def state(self) -> dict[str, Any]:
        """Every part at once (``/state.json``), trails included."""
        out: dict[str, Any] = {name: self.part(name) for name in PARTS}
        out["trails"] = self.trails(0, 0)
        return out


class BusFeed:
    """Feeds a ``ViewModel`` from a bus; asks the belief for its map and grid at start and after a gap.

    Subscriptions deliver into a queue; one worker thread folds messages in and runs the queries, so a
    zenoh callback never blocks on a query.
    """

    SUBSCRIBED: tuple[type[Message], ...] = (TruthState, BeliefState, MapUpdate, OccupancyGrid, Decision)

    def __init__(self, bus: Bus, model: ViewModel, *, query_timeout_s: float = 2.0, retry_s: float = 1.0):
        self.bus = bus
        self.model = model
        self.query_timeout_s = query_timeout_s
        self.retry_s = retry_s
        self.inbox: queue.Queue[Message] = queue.Queue(maxsize=10_000)
        self.stop = threading.Event()
        self.rejected = 0
        self._subs: list[Closeable] = [bus.subscribe(cls, self._put, self._reject) for cls in self.SUBSCRIBED]
        self._worker = threading.Thread(target=self._run, name="view-feed", daemon=True)
        self._worker.start()

    def _put(self, msg: Message) -> None:
        try:
            self.inbox.put_nowait(msg)
        except queue.Full:  # the page is a view: dropping a pose under overload is fine
            pass

    def _reject(self, key: str, exc: Exception) -> None:
        self.rejected += 1
        log.debug("view ignored a bad payload on %s: %s", key, exc)

    def _snapshot(self) -> bool:
        snap = self.bus.query(MapSnapshotRequest(), MapSnapshot, timeout_s=self.query_timeout_s)
        if snap is not None:
            self.model.on_message(snap)
        return snap is not None

    def _run(self) -> None:
        need_map = not self._snapshot()
        grid = self.bus.query(GridRequest(), OccupancyGrid, timeout_s=self.query_timeout_s)
        if grid is not None:
            self.model.on_message(grid)
        next_try = time.monotonic() + self.retry_s
        while not self.stop.is_set():
            try:
                msg = self.inbox.get(timeout=0.1)
            except queue.Empty:
                msg = None
            if msg is not None:
                need_map |= self.model.on_message(msg)
            if need_map and time.monotonic() >= next_try:
                need_map = not self._snapshot()
                next_try = time.monotonic() + self.retry_s

    def close(self) -> None:
        """Undeclare the subscriptions and stop the worker."""
        self.stop.set()
        for sub in self._subs:
            sub.undeclare()
        self._worker.join(self.query_timeout_s + 1.0)


def host_name(header: str) -> str:
    """The name part of an HTTP Host header: ``127.0.0.1:8765`` -> ``127.0.0.1``, ``[::1]:80`` -> ``[::1]``."""
    if header.startswith("["):
        return header.split("]", 1)[0] + "]"
    return header.rsplit(":", 1)[0]


def page_html() -> bytes:
    """The page (package data ``evaluation/static/view.html``)."""
    return resources.files("evaluation").joinpath("static/view.html").read_bytes()


class _Handler(BaseHTTPRequestHandler):
    server: _Server
    protocol_version = "HTTP/1.1"

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 (the stdlib's name)
        log.debug("view http: " + format, *args)

    def _send(self, body: bytes, content_type: str, status: int = 200) -> None:
        self.send_response(status)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.wfile.write(body)

    def do_GET(self) -> None:  # noqa: N802 (the stdlib's name)
        """``/`` the page, ``/events`` the stream, ``/state.json`` everything now."""
        path = self.path.split("?", 1)[0]
        if host_name(self.headers.get("Host") or "") not in LOCAL_NAMES:  # another site's page, by DNS rebinding
            self._send(b"forbidden: open the view as http://127.0.0.1:PORT/\n", "text/plain", 403)
        elif path in ("/", "/index.html"):
            self._send(self.server.page, "text/html; charset=utf-8")
        elif path == "/state.json":
            self._send(json.dumps(self.server.model.state()).encode(), "application/json")
        elif path == "/events":
            self._stream()
        elif path == "/favicon.ico":
            self._send(b"", "image/x-icon", 204)
        else:
            self._send(b"not found\n", "text/plain", 404)

    def _stream(self) -> None:
        self.close_connection = True
        self.send_response(200)
        self.send_header("Content-Type", "text/event-stream")
        self.send_header("Cache-Control", "no-store")
        self.send_header("Connection", "close")
        self.end_headers()
        model, stop = self.server.model, self.server.stop
        sent: dict[str, int] = dict.fromkeys(PARTS, 0)
        last: dict[str, float] = dict.fromkeys(PARTS, 0.0)
        run, true_n, believed_n = -1, 0, 0
        last_write = time.monotonic()
        try:
            self._event("hello", {"robot_id": self.server.robot_id, "periods_s": PERIOD_S})
            while not stop.is_set():
                now = time.monotonic()
                for name in PARTS:
                    version = model.versions[name]
                    if version != sent[name] and now - last[name] >= PERIOD_S[name]:
                        content = model.part(name)
                        if content is not None:
                            if name == "pose":
                                cur_run, _, _ = model.trail_lengths()
                                if cur_run != run:
                                    run, true_n, believed_n = cur_run, 0, 0
                                content = {**content, "trails": model.trails(true_n, believed_n)}
                                true_n += len(content["trails"]["true"])
                                believed_n += len(content["trails"]["believed"])
                            self._event(name, content)
                            last_write = now
                        sent[name], last[name] = version, now
                if now - last_write > 5.0:
                    self.wfile.write(b": keep-alive\n\n")
                    self.wfile.flush()
                    last_write = now
                stop.wait(0.05)
        except (BrokenPipeError, ConnectionResetError, ConnectionAbortedError):
            log.debug("view: a page went away")

    def _event(self, name: str, data: dict[str, Any]) -> None:
        self.wfile.write(f"event: {name}\ndata: {json.dumps(data, separators=(',', ':'))}\n\n".encode())
        self.wfile.flush()


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    block_on_close = False

    def __init__(self, port: int, model: ViewModel, *, robot_id: str):
        self.model = model
        self.robot_id = robot_id
        self.stop = threading.Event()
        self.page = page_html()
        super().__init__((HOST, port), _Handler)


class ViewServer:
    """The page and its event stream on ``http://127.0.0.1:PORT/`` (never another interface).

    Args:
        model: What to show.
        port: TCP port; 0 picks a free one (see ``url``).
        robot_id: Shown in the page's title.

    Raises:
        OSError: the port cannot be bound (in use).
    """

    def __init__(self, model: ViewModel, *, port: int = 0, robot_id: str = ""):
        self._server = _Server(port, model, robot_id=robot_id)
        self._thread = threading.Thread(target=self._server.serve_forever, kwargs={"poll_interval": 0.2},
                                        name="view-http", daemon=True)

    @property
    def url(self) -> str:
        """Where the page is."""
        return f"http://{HOST}:{self._server.server_address[1]}/"

    def start(self) -> ViewServer:
        """Serve from a background thread."""
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop serving: open event streams end within 0.1 s."""
        self._server.stop.set()
        if self._thread.is_alive():
            self._server.shutdown()
            self._thread.join(2.0)
        self._server.server_close()


@contextmanager
def attached_view(bus: Bus, world: World | None, *, port: int | None) -> Iterator[ViewServer | None]:
    """Serve the view of ``bus`` for the duration of a block (nothing when ``port`` is None).

    The page's address is written to stderr.

    Raises:
        ConfigError: the port cannot be bound.
    """
    if port is None:
        yield None
        return
    model = ViewModel(world)
    try:
        server = ViewServer(model, port=port, robot_id=bus.robot_id).start()
    except OSError as exc:
        raise ConfigError(f"--view-port {port}: cannot serve on {HOST}:{port}: {exc.strerror or exc}") from exc
    feed = BusFeed(bus, model)
    sys.stderr.write(f"cogmap view: {server.url}\n")
    sys.stderr.flush()
    try:
        yield server
    finally:
        feed.close()
        server.close()
