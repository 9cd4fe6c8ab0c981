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
then read in streaming mode (``cogmap replay``, ``cogmap replay --info``, this module's
``RecordingReader``) and loses at most the last second; ``cogmap replay --repair OUT.mcap FILE``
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
import struct
import sys
import threading
import time
from collections import Counter
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import mcap
import zstandard
from mcap.exceptions import McapError
from mcap.records import Channel, Metadata, Schema
from mcap.records import Message as McapMessage
from mcap.stream_reader import StreamReader
from mcap.writer import Writer

from evaluation import foxglove
from evaluation.errors import RecordingError
from runtime.bus import Bus, Closeable, ZenohBus
from runtime.settings import add_connection_args, zenoh_settings_from_args
from schemas.base import REGISTRY, Message
from schemas.codec import CodecError, decode_body, parse_encoding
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


# --- reading ------------------------------------------------------------------------------------

@dataclass(frozen=True)
class RecordedMessage:
    """One message of a recording, with its channel's description."""

    topic: str
    message_encoding: str
    schema: str
    metadata: dict[str, str]
    log_time_ns: int
    publish_time_ns: int
    data: bytes
    channel_id: int = 0

    @property
    def is_raw(self) -> bool:
        """A raw cogmap channel (the bytes that were on the wire), as opposed to a Foxglove one."""
        return self.message_encoding == RAW_ENCODING and "encoding" in self.metadata


class RecordingReader:
    """Reads a recording front to back in streaming mode, so a file cut short by a crash still reads.

    Iterate it for the messages in file order (the order they arrived in). After the iteration,
    ``truncated`` tells whether the file ended before its footer, and ``metadata`` holds the
    file's metadata records.

    Raises:
        RecordingError: the file cannot be opened or is not an MCAP file.
    """

    def __init__(self, path: Path):
        self.path = path
        self.truncated = False
        self.metadata: dict[str, dict[str, str]] = {}
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}

    def __iter__(self) -> Iterator[RecordedMessage]:
        try:
            stream = open(self.path, "rb")  # closed below
        except OSError as exc:
            raise RecordingError(f"cannot open {self.path}: {exc.strerror or exc}") from exc
        with stream:
            magic = stream.read(len(MAGIC))
            if len(magic) < len(MAGIC) and MAGIC.startswith(magic):
                self.truncated = True  # killed before its header reached the disk
                return
            if magic != MAGIC:
                raise RecordingError(f"{self.path} is not an MCAP file")
            stream.seek(0)
            records = StreamReader(stream, validate_crcs=False).records
            while True:
                try:
                    record = next(records)
                except StopIteration:
                    return
                except (McapError, struct.error, zstandard.ZstdError, EOFError, ValueError):
                    self.truncated = True
                    return
                if isinstance(record, Schema):
                    self.schemas[record.id] = record
                elif isinstance(record, Channel):
                    self.channels[record.id] = record
                elif isinstance(record, Metadata):
                    self.metadata[record.name] = dict(record.metadata)
                elif isinstance(record, McapMessage):
                    channel = self.channels.get(record.channel_id)
                    if channel is None:
                        continue
                    schema = self.schemas.get(channel.schema_id)
                    yield RecordedMessage(
                        topic=channel.topic, message_encoding=channel.message_encoding,
                        schema=schema.name if schema is not None else channel.metadata.get("schema", ""),
                        metadata=dict(channel.metadata), log_time_ns=record.log_time,
                        publish_time_ns=record.publish_time, data=record.data, channel_id=record.channel_id)


def repair_recording(source: Path, target: Path) -> tuple[int, bool]:
    """Copy every readable message of ``source`` into a finished ``target`` with summary and index.

    A recording cut by a SIGKILL has no summary; tools that need an index (seeking readers) read
    the copy. Returns the number of messages copied and whether ``source`` was truncated.

    Raises:
        RecordingError: ``source`` cannot be read or ``target`` written (or they are the same file).
    """
    if target.resolve() == source.resolve():
        raise RecordingError(f"repair {source} into another file, not itself")
    reader = RecordingReader(source)
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    copied = 0
    try:
        with open(target, "wb") as f:
            writer = Writer(f)
            writer.start(profile=PROFILE, library=LIBRARY)
            for msg in reader:
                if msg.channel_id not in channel_ids:
                    channel = reader.channels[msg.channel_id]
                    schema_id = 0
                    if channel.schema_id:
                        if channel.schema_id not in schema_ids:
                            schema = reader.schemas[channel.schema_id]
                            schema_ids[channel.schema_id] = writer.register_schema(
                                name=schema.name, encoding=schema.encoding, data=schema.data)
                        schema_id = schema_ids[channel.schema_id]
                    channel_ids[msg.channel_id] = writer.register_channel(
                        topic=channel.topic, message_encoding=channel.message_encoding, schema_id=schema_id,
                        metadata=dict(channel.metadata))
                writer.add_message(channel_id=channel_ids[msg.channel_id], log_time=msg.log_time_ns,
                                   publish_time=msg.publish_time_ns, data=msg.data)
                copied += 1
            for name, data in reader.metadata.items():
                writer.add_metadata(name, data)
            writer.finish()
    except OSError as exc:
        raise RecordingError(f"cannot write {target}: {exc.strerror or exc}") from exc
    return copied, reader.truncated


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
        sys.stderr.write(f"cogmap record: cannot record: {exc}\n")
        return 1
    sys.stderr.write(f"recorded {stats.messages} messages on {stats.channels} channels "
                     f"({stats.size_bytes / 1e6:.2f} MB, {stats.sim_time_s:.1f} s of simulated time) to {stats.path}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
