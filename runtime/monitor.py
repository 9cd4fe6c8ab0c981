"""Watching the key space: ``cogmap monitor`` (rates, sizes, last messages) and ``cogmap graph``.

``monitor`` is what ``ros2 topic hz`` and ``ros2 topic echo`` do together: it subscribes to a key
expression (default: the robot's whole key space), and shows per key the message rate, payload size
and the last decoded message, plus each service's rejected-payload counters from its ``Health``.
On a terminal the table is redrawn in place (``rich``); when stdout is not a terminal (a pipe, a
file, CI) it is printed once, as plain text, when the monitor stops (``--duration`` or Ctrl-C).
``graph`` lists the live services from their liveliness tokens and what each publishes and
subscribes (declared in the ``Health`` each service publishes every second, and observed on the wire).
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from rich.console import Console, Group
from rich.live import Live
from rich.table import Table

from runtime.bus import ZenohBus, check_key_expr, describe_zenoh_error
from runtime.settings import add_connection_args, zenoh_settings_from_args
from schemas.codec import CodecError, decode_any
from schemas.health import Health
from schemas.keys import robot_keyspace


@dataclass
class KeyStats:
    """What the monitor knows of one key."""

    count: int = 0
    bytes_total: int = 0
    last_size: int = 0
    last: str = ""
    schema: str = ""
    errors: int = 0
    arrivals: deque[float] = field(default_factory=lambda: deque(maxlen=200))

    def rate_hz(self, now: float, window_s: float = 5.0) -> float:
        """Messages per second over the last ``window_s``."""
        recent = [t for t in self.arrivals if now - t <= window_s]
        if len(recent) < 2:
            return 0.0
        return (len(recent) - 1) / max(recent[-1] - recent[0], 1e-9)


def summarise(msg: Any, limit: int = 160) -> str:
    """A one-line text of a message, bytes fields shown by length."""
    def short(v: Any) -> Any:
        if isinstance(v, bytes):
            return f"<{len(v)} B>"
        if isinstance(v, dict):
            return {k: short(x) for k, x in v.items()}
        if isinstance(v, list):
            return [short(x) for x in v[:6]] + (["..."] if len(v) > 6 else [])
        return v
    text = json.dumps(short(msg.model_dump(mode="python")), default=str)
    return text if len(text) <= limit else text[: limit - 3] + "..."


class Monitor:
    """Collects per-key statistics from raw samples (thread-safe)."""

    def __init__(self, *, echo: bool = False):
        self.stats: dict[str, KeyStats] = {}
        self.health: dict[str, Health] = {}
        self.lock = threading.Lock()
        self.echo = echo

    def on_sample(self, key: str, payload: bytes, encoding: str) -> None:
        """Record one sample."""
        now = time.monotonic()
        try:
            msg = decode_any(payload, encoding)
            text, schema, error = summarise(msg), msg.SCHEMA, False
        except CodecError as exc:
            msg, text, schema, error = None, f"<undecodable: {exc.kind}>", encoding, True
        with self.lock:
            st = self.stats.setdefault(key, KeyStats())
            st.count += 1
            st.bytes_total += len(payload)
            st.last_size = len(payload)
            st.arrivals.append(now)
            st.last, st.schema = text, schema
            st.errors += int(error)
            if isinstance(msg, Health):
                self.health[msg.service] = msg
        if self.echo:
            sys.stdout.write(f"{key} {text}\n")
            sys.stdout.flush()

    def snapshot(self) -> dict[str, Any]:
        """Per-key and per-service health, JSON-able."""
        now = time.monotonic()
        with self.lock:
            keys = {
                k: {"count": s.count, "rate_hz": round(s.rate_hz(now), 2), "last_size_b": s.last_size,
                    "mean_size_b": round(s.bytes_total / s.count, 1), "schema": s.schema, "undecodable": s.errors,
                    "last": s.last}
                for k, s in sorted(self.stats.items())
            }
            health = {
                name: {"pid": h.pid, "handled": h.handled, "published": h.published, "rejected_total": h.rejected_total,
                       "rejected": h.rejected, "dropped": h.dropped, "handler_errors": h.handler_errors,
                       "handle_ms_p50": h.handle_ms_p50}
                for name, h in sorted(self.health.items())
            }
        return {"keys": keys, "health": health}

    def table(self) -> Group:
        """The live view: one ``rich`` table of keys and, once services reported, one of their health."""
        snap = self.snapshot()
        keys = Table(title="keys", title_justify="left", expand=False)
        keys.add_column("key", no_wrap=True)
        keys.add_column("rate/s", justify="right")
        keys.add_column("size B", justify="right")
        keys.add_column("count", justify="right")
        keys.add_column("last", overflow="ellipsis", no_wrap=True, max_width=70)
        for key, s in snap["keys"].items():
            keys.add_row(key, f"{s['rate_hz']:.1f}", str(s["last_size_b"]), str(s["count"]), s["last"])
        parts: list[Table] = [keys]
        if snap["health"]:
            health = Table(title="services", title_justify="left", expand=False)
            health.add_column("service")
            for name in ("handled", "rejected", "dropped", "errors"):
                health.add_column(name, justify="right")
            health.add_column("rejected by key|kind", overflow="ellipsis", no_wrap=True, max_width=60)
            for name, h in snap["health"].items():
                health.add_row(name, str(h["handled"]), str(h["rejected_total"]), str(h["dropped"]),
                               str(h["handler_errors"]), json.dumps(h["rejected"]))
            parts.append(health)
        return Group(*parts)


def main_monitor(argv: Sequence[str]) -> int:
    """``cogmap monitor [KEYEXPR]``."""
    parser = argparse.ArgumentParser(prog="cogmap monitor", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("keyexpr", nargs="?", help="key expression (default cogmap/<robot>/**)")
    add_connection_args(parser)
    parser.add_argument("--duration", type=float, default=0.0, help="stop after this many seconds (0: until Ctrl-C)")
    parser.add_argument("--interval", type=float, default=1.0, help="table refresh period on a terminal, seconds")
    parser.add_argument("--echo", action="store_true", help="print every message as it arrives")
    parser.add_argument("--json", action="store_true", help="print one JSON summary at the end instead of a table")
    args = parser.parse_args(argv)
    monitor = Monitor(echo=args.echo)
    key = args.keyexpr or robot_keyspace(args.robot_id)
    try:
        check_key_expr(key)  # before connecting: a typo is not a connection error
    except ValueError as exc:
        sys.stderr.write(f"cogmap monitor: {exc}\n")
        return 2
    deadline = time.monotonic() + args.duration if args.duration > 0 else float("inf")
    show_table = not args.json and not args.echo
    console = Console(file=sys.stdout)
    live = Live(monitor.table(), console=console, auto_refresh=False) if show_table and console.is_terminal else None
    try:
        with ZenohBus.open(zenoh_settings_from_args(args), robot_id=args.robot_id) as bus:
            sub = bus.subscribe_raw(key, monitor.on_sample)
            if live is not None:
                live.start()
            try:
                while time.monotonic() < deadline:
                    time.sleep(min(args.interval, max(0.0, deadline - time.monotonic())))
                    if live is not None:
                        live.update(monitor.table(), refresh=True)
            except KeyboardInterrupt:
                pass
            finally:
                sub.undeclare()
                if live is not None:
                    live.stop()
    except Exception as exc:  # zenoh raises its own ZError type
        sys.stderr.write(f"cogmap monitor: cannot connect: {describe_zenoh_error(exc)}\n")
        return 1
    if args.json:
        sys.stdout.write(json.dumps(monitor.snapshot(), indent=1) + "\n")
    elif show_table and live is None:
        Console(file=sys.stdout, width=200).print(monitor.table())
    return 0


def declared_spec(health: Health | None) -> dict[str, list[str]]:
    """What a service declares it subscribes, publishes and serves, from its ``Health`` (empty if unknown)."""
    if health is None:
        return {}
    return {"subscribes": list(health.subscribes), "publishes": list(health.publishes), "serves": list(health.serves)}


def main_graph(argv: Sequence[str]) -> int:
    """``cogmap graph``: live services and their keys."""
    parser = argparse.ArgumentParser(prog="cogmap graph", description="Show the live services (liveliness "
                                     "tokens) and the keys each publishes and subscribes.")
    add_connection_args(parser)
    parser.add_argument("--listen-s", type=float, default=1.5, help="seconds to watch traffic for observed keys")
    parser.add_argument("--json", action="store_true", help="print JSON")
    args = parser.parse_args(argv)
    monitor = Monitor()
    try:
        with ZenohBus.open(zenoh_settings_from_args(args), robot_id=args.robot_id) as bus:
            sub = bus.subscribe_raw(robot_keyspace(args.robot_id), monitor.on_sample)
            time.sleep(args.listen_s)
            alive = sorted(bus.alive_services())
            sub.undeclare()
    except Exception as exc:  # zenoh raises its own ZError type
        sys.stderr.write(f"cogmap graph: cannot connect: {describe_zenoh_error(exc)}\n")
        return 1
    observed: dict[str, list[str]] = {}
    prefix = f"cogmap/{args.robot_id}/"
    for key in monitor.snapshot()["keys"]:
        producer = key[len(prefix):].split("/", 1)[0]
        observed.setdefault(producer, []).append(key)
    producers = {"simulator": ("simulator", "sim")}
    graph = {name: {**declared_spec(monitor.health.get(name)),
                    "observed_keys": sorted(k for p in producers.get(name, (name,)) for k in observed.get(p, []))}
             for name in alive}
    if args.json:
        sys.stdout.write(json.dumps({"robot_id": args.robot_id, "services": graph}, indent=1) + "\n")
        return 0
    if not alive:
        sys.stdout.write(f"no live service for robot {args.robot_id}\n")
        return 0
    for name, info in graph.items():
        sys.stdout.write(f"{name}\n")
        for what in ("subscribes", "publishes", "serves"):
            if info.get(what):
                sys.stdout.write(f"  {what:<10} {', '.join(info[what])}\n")
        for key in sorted(set(info["observed_keys"])):
            sys.stdout.write(f"  on wire    {key}\n")
    return 0


main = main_monitor
