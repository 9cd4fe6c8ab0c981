"""``cogmap record``: record a run to an MCAP file that Foxglove opens and ``cogmap replay`` plays back.

A recording has two kinds of channel:

- **raw**: every sample on the recorded key expression (default ``cogmap/<robot>/**``), one channel
  per key, named by the key, message encoding ``msgpack``, the payload exactly as it was on the
  wire; the channel metadata holds the cogmap schema name, its major version and the zenoh
  encoding. Nothing is lost: ``cogmap replay`` re-publishes these.
- **Foxglove**: what a viewer shows (laser scans, frames and poses, the belief's grid, the place
  graph, the planner's decisions), JSON messages of the Foxglove schemas with ``jsonschema``
  schemas, built by ``evaluation/foxglove.py``.

Every message's log time is the run's **simulated** time (the latest ``stamp_ns`` of ``sim/scan``,
``sim/odom`` or ``sim/truth``), its publish time the wall clock when it arrived (both never decrease
in file order). Chunks are
flushed and synced to disk every second; SIGINT or SIGTERM finishes the file (summary and index).
A SIGKILL (or a power cut) leaves every chunk flushed before it, without the summary: the file is
then read in streaming mode (``cogmap replay``, ``cogmap replay --info``,
``evaluation/recorded.py``) and loses at most the last second; ``cogmap replay --repair OUT.mcap FILE``
(or the mcap CLI's ``mcap recover``) writes a finished copy for tools that need an index.

Queries and their replies (camera frames, map snapshots) are not published samples, so they are
not recorded; nor are liveliness tokens.
"""

from __future__ import annotations

import argparse
import logging
import os
import queue
import signal
import sys
import tempfile
import threading
import time
from collections import Counter
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import mcap
from mcap.writer import Writer

from evaluation import foxglove
from evaluation.errors import RecordingError
from runtime.bus import Bus, Closeable, ZenohBus, check_key_expr, describe_zenoh_error
from runtime.settings import add_connection_args, zenoh_settings_from_args
from schemas.base import REGISTRY, Message
from schemas.codec import CodecError, decode_body, parse_encoding
from schemas.errors import ConfigError
from schemas.keys import ROOT, robot_keyspace
from schemas.simulator import LaserScan, Odometry, TruthState

log = logging.getLogger(__name__)

RAW_ENCODING = "msgpack"
"""Message encoding of the raw channels."""
FOXGLOVE_ENCODING = "json"
PROFILE = "cogmap"
LIBRARY = f"cogmap record; python mcap {getattr(mcap, '__version__', '?')}"
FLUSH_PERIOD_S = 1.0
MAGIC = b"\x89MCAP0\r\n"

_SIM_TIME_SOURCES = {LaserScan.SCHEMA, Odometry.SCHEMA, TruthState.SCHEMA}
_DECODED = _SIM_TIME_SOURCES | {cls.SCHEMA for cls in foxglove.CONVERTED}


def robot_of(key: str) -> str | None:
    """The robot id segment of a cogmap key (``cogmap/<robot>/...``), None for a foreign key."""
    parts = key.split("/")
    return parts[1] if len(parts) > 2 and parts[0] == ROOT else None


def _check_folder(path: Path) -> None:
    """Raise ``RecordingError`` if ``path`` is a folder or lies under a file (mkdir would say "File exists")."""
    if path.is_dir():
        raise RecordingError(f"cannot create {path}: it is a folder; name the .mcap file to write")
    for folder in path.parents:
        if folder.exists():
            if not folder.is_dir():
                raise RecordingError(f"cannot create {path}: {folder} is a file, not a folder")
            return


def check_output(path: Path) -> None:
    """Raise ``RecordingError`` now if ``path`` cannot be written, leaving an existing file as it is.

    ``cogmap record`` calls it before it connects, so a bad path is its own error, not a connection
    timeout, and the folder is probed with a temporary file (a read-only disk shows here).
    """
    _check_folder(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".cogmap-probe-", dir=path.parent)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise RecordingError(f"cannot create {path}: {exc.strerror or exc}") from exc


class RecordingWriter:
    """One MCAP file being written. Single-threaded: ``Recorder`` feeds it from one thread.

    Args:
        path: The file to create (its folder is created too).
        robot_id: The robot whose messages also become Foxglove channels.
        foxglove_channels: Write the Foxglove channels besides the raw ones.
        metadata: Strings stored in the file's ``cogmap`` metadata record.

    Raises:
        RecordingError: the file cannot be created.
    """

    def __init__(self, path: Path, *, robot_id: str, foxglove_channels: bool = True,
                 metadata: dict[str, str] | None = None):
        self.path = path
        self.robot_id = robot_id
        self.foxglove_channels = foxglove_channels
        self.sim_time_ns = 0
        self._last_publish_ns = 0
        self.counts: Counter[str] = Counter()
        self.undecodable = 0
        self._converter = foxglove.FoxgloveConverter()
        self._raw_channels: dict[tuple[str, str], int] = {}
        self._fox_channels: dict[str, int] = {}
        self._fox_schemas: dict[str, int] = {}
        _check_folder(path)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._file: IO[bytes] = open(path, "wb")  # closed by close()
        except OSError as exc:
            raise RecordingError(f"cannot create {path}: {exc.strerror or exc}") from exc
        self._writer = Writer(self._file)
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._writer.add_metadata("cogmap", {"robot_id": robot_id, **(metadata or {})})
        self._closed = False
        self.flush()  # the header is on disk: a recorder killed at once leaves a readable, empty file

    def write_sample(self, key: str, payload: bytes, encoding: str, *, publish_ns: int) -> None:
        """Record one sample as it arrived: its raw channel, then the Foxglove messages it gives.

        The log time is the simulated time after this sample (a scan advances it before it is written).
        The publish time is ``publish_ns`` but never earlier than the previous sample's: zenoh calls
        back from several threads, so two samples can be stamped in one order and queued in the other,
        and a replay paces itself by these times.
        """
        publish_ns = max(publish_ns, self._last_publish_ns)
        self._last_publish_ns = publish_ns
        schema, version = _schema_of(encoding)
        msg: Message | None = None
        cls = REGISTRY.get(schema)
        if cls is not None and cls.VERSION == version and schema in _DECODED:
            try:
                msg = decode_body(payload, cls)
            except CodecError:
                self.undecodable += 1
        if msg is not None and schema in _SIM_TIME_SOURCES:
            stamp = msg.stamp_ns
            if isinstance(msg, TruthState):
                stamp = max(stamp, int(round(msg.sim_time_s * 1e9)))
            self.sim_time_ns = max(self.sim_time_ns, stamp)
        self.write_raw(key, payload, encoding, log_ns=self.sim_time_ns, publish_ns=publish_ns)
        if msg is not None and self.foxglove_channels and robot_of(key) == self.robot_id:
            for out in self._converter.convert(msg, stamp_ns=self.sim_time_ns):
                self._write_foxglove(out, log_ns=self.sim_time_ns, publish_ns=publish_ns)

    def write_raw(self, key: str, payload: bytes, encoding: str, *, log_ns: int, publish_ns: int) -> None:
        """Append ``payload`` to the raw channel of ``key`` (created on first use)."""
        channel = self._raw_channels.get((key, encoding))
        if channel is None:
            schema, version = _schema_of(encoding)
            channel = self._writer.register_channel(
                topic=key, message_encoding=RAW_ENCODING, schema_id=0,
                metadata={"schema": schema, "version": str(version), "encoding": encoding})
            self._raw_channels[(key, encoding)] = channel
        self._writer.add_message(channel_id=channel, log_time=log_ns, publish_time=publish_ns, data=payload)
        self.counts[key] += 1

    def _write_foxglove(self, out: foxglove.FoxgloveMessage, *, log_ns: int, publish_ns: int) -> None:
        channel = self._fox_channels.get(out.topic)
        if channel is None:
            schema_id = self._fox_schemas.get(out.schema)
            if schema_id is None:
                schema_id = self._writer.register_schema(name=out.schema, encoding="jsonschema",
                                                         data=foxglove.schema_bytes(out.schema))
                self._fox_schemas[out.schema] = schema_id
            channel = self._writer.register_channel(topic=out.topic, message_encoding=FOXGLOVE_ENCODING,
                                                    schema_id=schema_id)
            self._fox_channels[out.topic] = channel
        self._writer.add_message(channel_id=channel, log_time=log_ns, publish_time=publish_ns,
                                 data=foxglove.encode_json(out.payload))
        self.counts[out.topic] += 1

    def flush(self) -> None:
        """Close the chunk in progress and push it to the disk (``fsync``): a crash keeps it."""
        self._writer.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        """Write the summary section (index, statistics) and close the file."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
        finally:
            self._file.close()


def _schema_of(encoding: str) -> tuple[str, int]:
    try:
        return parse_encoding(encoding)
    except CodecError:
        return "", 0


_STOP = object()


@dataclass
class RecordingStats:
    """What a recorder wrote."""

    path: Path
    messages: int
    channels: int
    size_bytes: int
    sim_time_s: float
    counts: dict[str, int] = field(default_factory=dict)


class Recorder:
    """Records ``key_expr`` from ``bus`` into an MCAP file, on its own writer thread.

    Zenoh's callbacks only queue the samples (with their arrival time); the writer thread writes
    them in arrival order and flushes every ``flush_period_s``. Use as a context manager, or call
    ``start`` and ``stop``.
    """

    def __init__(self, bus: Bus, path: Path, *, key_expr: str | None = None, foxglove_channels: bool = True,
                 flush_period_s: float = FLUSH_PERIOD_S, metadata: dict[str, str] | None = None):
        self.bus = bus
        self.path = path
        self.key_expr = key_expr or robot_keyspace(bus.robot_id)
        self.flush_period_s = flush_period_s
        self.writer = RecordingWriter(path, robot_id=bus.robot_id, foxglove_channels=foxglove_channels,
                                      metadata={"key_expr": self.key_expr, **(metadata or {})})
        self._queue: queue.Queue[Any] = queue.Queue()
        self._thread = threading.Thread(target=self._run, name="mcap-writer", daemon=True)
        self._sub: Closeable | None = None
        self.error: OSError | None = None

    def on_sample(self, key: str, payload: bytes, encoding: str) -> None:
        """Queue one sample (called from zenoh's threads)."""
        self._queue.put((key, payload, encoding, time.time_ns()))

    def start(self) -> Recorder:
        """Subscribe and start writing."""
        self._thread.start()
        self._sub = self.bus.subscribe_raw(self.key_expr, self.on_sample)
        return self

    def stop(self) -> RecordingStats:
        """Unsubscribe, write what is queued, finish the file.

        Raises:
            RecordingError: writing failed (the file holds what was flushed before).
        """
        if self._sub is not None:
            self._sub.undeclare()
            self._sub = None
        self._queue.put(_STOP)
        self._thread.join()
        try:
            self.writer.close()
        except OSError as exc:
            self.error = self.error or exc
        if self.error is not None:
            raise RecordingError(f"writing {self.path} failed: {self.error}")
        return RecordingStats(path=self.path, messages=sum(self.writer.counts.values()),
                              channels=len(self.writer.counts), size_bytes=self.path.stat().st_size,
                              sim_time_s=self.writer.sim_time_ns / 1e9, counts=dict(self.writer.counts))

    def __enter__(self) -> Recorder:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _run(self) -> None:
        next_flush = time.monotonic() + self.flush_period_s
        dirty = False
        while True:
            try:
                item = self._queue.get(timeout=min(0.2, self.flush_period_s))
            except queue.Empty:
                item = None
            if item is _STOP:
                return
            try:
                if item is not None and self.error is None:
                    key, payload, encoding, publish_ns = item
                    self.writer.write_sample(key, payload, encoding, publish_ns=publish_ns)
                    dirty = True
                if dirty and time.monotonic() >= next_flush and self.error is None:
                    self.writer.flush()
                    dirty = False
            except OSError as exc:
                log.error("recording to %s failed, later messages are lost: %s", self.path, exc)
                self.error = exc
            if time.monotonic() >= next_flush:
                next_flush = time.monotonic() + self.flush_period_s


@contextmanager
def recording(bus: Bus, path: Path | None, **options: Any) -> Iterator[Recorder | None]:
    """Record ``bus``'s robot into ``path`` for the duration of the block (nothing if ``path`` is None).

    Raises:
        RecordingError: ``path`` cannot be created (a write error later is logged, not raised).
    """
    if path is None:
        yield None
        return
    recorder = Recorder(bus, path, **options).start()
    try:
        yield recorder
    finally:
        try:
            stats = recorder.stop()
        except RecordingError as exc:
            log.error("%s; the recording holds what was flushed before", exc)  # the run itself is unharmed
        else:
            log.info("recorded %d messages on %d channels (%.2f MB) to %s", stats.messages, stats.channels,
                     stats.size_bytes / 1e6, path)


def free_path(path: Path) -> Path:
    """``path`` if it does not exist, else the first free ``<stem>-2<suffix>``, ``<stem>-3<suffix>``, ..."""
    candidate, n = path, 1
    while candidate.exists():
        n += 1
        candidate = path.with_name(f"{path.stem}-{n}{path.suffix}")
    return candidate


# --- the command --------------------------------------------------------------------------------

def main(argv: Sequence[str] | None = None) -> int:
    """``cogmap record OUT.mcap``."""
    parser = argparse.ArgumentParser(prog="cogmap record", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("out", type=Path, metavar="OUT.mcap", help="the file to write (replaced if it exists)")
    parser.add_argument("--keys", metavar="KEYEXPR", help="key expression to record (default cogmap/<robot>/**)")
    add_connection_args(parser)
    parser.add_argument("--robot", dest="robot_id", default=argparse.SUPPRESS, metavar="ID",
                        help="robot id: its key space is recorded and shown in the Foxglove channels "
                        "(same as --robot-id; default tb3)")
    parser.add_argument("--duration", type=float, default=0.0, metavar="S",
                        help="stop after S wall-clock seconds (default 0: until Ctrl-C or SIGTERM)")
    parser.add_argument("--raw-only", action="store_true", help="only the raw channels, no Foxglove channels")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s record %(levelname)s %(message)s")
    try:  # everything a user can get wrong fails before connecting
        if not args.duration >= 0:
            raise ConfigError(f"--duration must be >= 0 (0: until Ctrl-C), got {args.duration}")
        if args.keys is not None:
            try:
                check_key_expr(args.keys)
            except ValueError as exc:
                raise ConfigError(f"--keys: {exc}") from exc
        check_output(args.out)
    except (ConfigError, RecordingError) as exc:
        sys.stderr.write(f"cogmap record: {exc}\n")
        return 2 if isinstance(exc, ConfigError) else 1
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    try:
        with ZenohBus.open(zenoh_settings_from_args(args), robot_id=args.robot_id) as bus:
            recorder = Recorder(bus, args.out, key_expr=args.keys, foxglove_channels=not args.raw_only).start()
            deadline = time.monotonic() + args.duration if args.duration > 0 else float("inf")
            try:
                while not stop.wait(min(0.5, max(0.0, deadline - time.monotonic()))):
                    if time.monotonic() >= deadline:
                        break
            finally:
                stats = recorder.stop()
    except RecordingError as exc:
        sys.stderr.write(f"cogmap record: {exc}\n")
        return 1
    except Exception as exc:  # zenoh raises its own ZError type when it cannot connect
        sys.stderr.write(f"cogmap record: cannot record: {describe_zenoh_error(exc)}\n")
        return 1
    sys.stderr.write(f"recorded {stats.messages} messages on {stats.channels} channels "
                     f"({stats.size_bytes / 1e6:.2f} MB, {stats.sim_time_s:.1f} s of simulated time) to {stats.path}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
