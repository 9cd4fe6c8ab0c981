"""The belief's journal file: append-only records, each fsync'd and checksummed, read back up to the first bad one.

A record is ``MAGIC`` (4 bytes), the payload length (uint32, little-endian), the CRC-32 of the
payload (uint32) and the payload (msgpack). ``Journal.append`` writes a record with one
``os.write`` and ``fdatasync``s it before returning, so a record that was acknowledged survives a
crash or a power cut. ``read_records`` returns the payloads of the good records from the start of a
file and, if the file goes on after the last good one (a write cut short by a SIGKILL, a damaged
sector), where the damage begins and what it is; ``set_aside`` moves that tail into a
``.damaged`` file next to the journal and truncates the journal there, so appends continue after
the last good record.
"""

from __future__ import annotations

import os
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgpack

from runtime.files import fsync_dir

MAGIC = b"CBJ1"
"""Start of every record (cogmap belief journal, format 1)."""
HEADER = struct.Struct("<4sII")
"""Magic, payload length, payload CRC-32."""
MAX_RECORD_BYTES = 256 * 1024 * 1024
"""A length above this is damage, not a record."""


def encode_record(payload: Any) -> bytes:
    """One record (header and msgpack payload) of a msgpack-able object."""
    body = msgpack.packb(payload, use_bin_type=True)
    assert body is not None  # packb returns the bytes when no stream is given
    return HEADER.pack(MAGIC, len(body), zlib.crc32(body)) + body


@dataclass(frozen=True, slots=True)
class Damage:
    """Where a journal stops making sense.

    Attributes:
        offset: Byte offset of the first bad record (the good records end there).
        size: Bytes from there to the end of the file.
        reason: What is wrong, for the log.
    """

    offset: int
    size: int
    reason: str


def read_records(path: Path) -> tuple[list[Any], Damage | None]:
    """The payloads of the good records of ``path`` in order, and the damage after them (None if clean).

    Raises:
        OSError: The file cannot be read.
    """
    data = path.read_bytes()
    out: list[Any] = []
    pos = 0
    while pos < len(data):
        if len(data) - pos < HEADER.size:
            return out, Damage(pos, len(data) - pos, "a record header cut short")
        magic, length, crc = HEADER.unpack_from(data, pos)
        if magic != MAGIC or length > MAX_RECORD_BYTES:
            return out, Damage(pos, len(data) - pos, "no record starts there")
        body = data[pos + HEADER.size: pos + HEADER.size + length]
        if len(body) < length:
            return out, Damage(pos, len(data) - pos, f"a record cut short ({len(body)} of {length} bytes)")
        if zlib.crc32(body) != crc:
            return out, Damage(pos, len(data) - pos, "a record whose checksum does not match")
        try:
            out.append(msgpack.unpackb(body, raw=False, strict_map_key=False))
        except (ValueError, msgpack.UnpackException) as exc:
            return out, Damage(pos, len(data) - pos, f"a record that does not decode ({exc})")
        pos += HEADER.size + length
    return out, None


def set_aside(path: Path, damage: Damage) -> Path:
    """Move the damaged tail of a journal into ``<name>.damaged-<offset>`` and truncate the journal there.

    Returns:
        The file holding the tail.

    Raises:
        OSError: The files cannot be written.
    """
    with open(path, "rb") as f:
        f.seek(damage.offset)
        tail = f.read()
    aside = path.with_name(f"{path.name}.damaged-{damage.offset}")
    with open(aside, "wb") as f:
        f.write(tail)
        f.flush()
        os.fsync(f.fileno())
    with open(path, "r+b") as f:
        f.truncate(damage.offset)
        f.flush()
        os.fsync(f.fileno())
    fsync_dir(path.parent)
    return aside


class Journal:
    """An open journal file for appending (created if missing; the folder's entry made durable)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        created = not path.exists()
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        if created:
            os.fsync(self._fd)
            fsync_dir(path.parent)
        self.records = 0
        self.bytes = os.fstat(self._fd).st_size

    def append(self, payload: Any) -> int:
        """Write one record and make it durable; returns its size in bytes.

        Raises:
            OSError: The write or the flush failed (a full disk...): the record may be partly
                written; the next load sets that tail aside.
        """
        record = encode_record(payload)
        view = memoryview(record)
        while view:
            written = os.write(self._fd, view)
            view = view[written:]
        os.fdatasync(self._fd)
        self.records += 1
        self.bytes += len(record)
        return len(record)

    def close(self) -> None:
        """Close the file (records already appended are durable)."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1
