"""``cogmap view``'s engine: a live map of a run in the browser, served on 127.0.0.1 only.

Two parts around ``evaluation.viewmodel.ViewModel`` (what the page draws, pure state):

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

import json
import logging
import queue
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import Any

from evaluation.viewmodel import PARTS, ViewModel
from runtime.bus import Bus, Closeable
from schemas.base import Message
from schemas.belief import (
    BeliefState,
    GridRequest,
    MapSnapshot,
    MapSnapshotRequest,
    MapUpdate,
    OccupancyGrid,
)
from schemas.errors import ConfigError
from schemas.planner import Decision
from schemas.simulator import TruthState
from worlds.maps import World

log = logging.getLogger(__name__)

HOST = "127.0.0.1"
LOCAL_NAMES = frozenset({"127.0.0.1", "localhost", "[::1]"})  # Host headers served (an SSH tunnel's too)
# minimum seconds between two sends of a part to one client
PERIOD_S: dict[str, float] = {"world": 0.0, "map": 0.5, "grid": 1.0, "pose": 0.1, "decisions": 0.5}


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
