"""Recordings read back: front to back in streaming mode, so a file cut short by a crash still reads.

``RecordingReader`` yields a recording's messages in file order (the order they arrived in) with
their channel's description, and says whether the file ended before its footer (a SIGKILL or a
power cut: everything flushed before it reads, at most the last second is lost).
``repair_recording`` writes a finished copy (summary and index) of such a file for tools that need
one. ``evaluation/record.py`` writes recordings, ``evaluation/replay.py`` publishes and describes them.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import zstandard
from mcap.exceptions import McapError
from mcap.records import Channel, Metadata, Schema
from mcap.records import Message as McapMessage
from mcap.stream_reader import StreamReader
from mcap.writer import Writer

from evaluation.errors import RecordingError
from evaluation.record import LIBRARY, MAGIC, PROFILE, RAW_ENCODING
from runtime.files import write_atomic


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

    def check(self) -> None:
        """Raise now what reading would raise at once, so a command can fail before it connects.

        Raises:
            RecordingError: the file cannot be opened or is not an MCAP file.
        """
        stream = self._open()
        if stream is not None:
            stream.close()

    def _open(self) -> IO[bytes] | None:
        """The file at its start once its magic says MCAP; None if it was cut before the magic."""
        try:
            stream = open(self.path, "rb")  # closed by the caller
        except OSError as exc:
            raise RecordingError(f"cannot open {self.path}: {exc.strerror or exc}") from exc
        try:
            magic = stream.read(len(MAGIC))
        except OSError as exc:
            stream.close()
            raise RecordingError(f"cannot read {self.path}: {exc.strerror or exc}") from exc
        if len(magic) < len(MAGIC) and MAGIC.startswith(magic):
            stream.close()
            return None  # killed before its header reached the disk
        if magic != MAGIC:
            stream.close()
            raise RecordingError(f"{self.path} is not an MCAP file")
        stream.seek(0)
        return stream

    def __iter__(self) -> Iterator[RecordedMessage]:
        stream = self._open()
        if stream is None:
            self.truncated = True
            return
        with stream:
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
    the copy. Returns the number of messages copied and whether ``source`` was truncated. ``target``
    is replaced only once the copy is whole: a source that cannot be read (arguments given the
    wrong way round) leaves an existing ``target`` as it was.

    Raises:
        RecordingError: ``source`` cannot be read or ``target`` written (or they are the same file).
    """
    if target.resolve() == source.resolve():
        raise RecordingError(f"repair {source} into another file, not itself")
    reader = RecordingReader(source)
    reader.check()
    copied = 0

    def copy(f: IO[bytes]) -> None:
        nonlocal copied
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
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

    try:
        write_atomic(target, copy)
    except OSError as exc:
        raise RecordingError(f"cannot write {target}: {exc.strerror or exc}") from exc
    return copied, reader.truncated
