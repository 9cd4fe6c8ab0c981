"""Durable atomic file writes: the one way cogmap replaces a file (checkpoints, state, reports).

``write_atomic`` writes into a temporary file in the same folder, flushes and fsyncs it, renames it
over the target and fsyncs the folder, so a crash or a power cut leaves either the old file or the
new one, never half of one; a failed write (a full disk, a read-only folder) removes its temporary
file and raises ``OSError`` for the caller to report.

``write_verified`` / ``read_verified`` add what a disk can still do wrong after that (a bit flip, a
file truncated or zeroed by a filesystem repair, a copy cut short): the payload is stored behind a
SHA-256 header, the file it replaces is kept as ``NAME.prev`` (one generation back), and on load a
damaged file is set aside as ``NAME.damaged`` with one clear log line and the previous generation is
used. A file without the header (written before this format) loads unverified.
"""

from __future__ import annotations

import errno
import hashlib
import io
import json
import logging
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

from schemas.errors import CogmapError

Writer = Callable[[BinaryIO], object]
log = logging.getLogger(__name__)
MAGIC = b"COGMAP-SHA256 "
"""First bytes of a verified file: then 64 hex digits of the payload's SHA-256, a newline, the payload."""


class DamagedFile(CogmapError):
    """A verified file and its previous generation are both damaged (or the previous one is missing)."""


def fsync_dir(directory: Path) -> None:
    """Make a folder's entries (new, renamed, removed files) durable."""
    fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_atomic(path: Path | str, data: bytes | Writer, *, mode: int = 0o644, durable: bool = True) -> None:
    """Replace ``path`` with ``data`` (bytes, or a function writing into a binary file).

    Args:
        path: The file to write; its folder is created if missing.
        data: The new content, or ``write(f)`` producing it.
        mode: Permissions of the new file.
        durable: Fsync the file and its folder (off only for throw-away files).

    Raises:
        OSError: The folder cannot be created or written (ENOSPC, EROFS, EACCES...); the old file,
            if any, is unchanged and no temporary file is left.

    Examples:
        >>> import tempfile, pathlib
        >>> with tempfile.TemporaryDirectory() as folder:
        ...     target = pathlib.Path(folder) / "state.json"
        ...     write_atomic(target, b"{}")
        ...     print(target.read_bytes(), [p.name for p in target.parent.iterdir()])
        b'{}' ['state.json']
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            if callable(data):
                data(f)
            else:
                f.write(data)
            f.flush()
            if durable:
                os.fsync(f.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    if durable:
        fsync_dir(path.parent)


def write_text_atomic(path: Path | str, text: str, *, mode: int = 0o644) -> None:
    """``write_atomic`` of UTF-8 text."""
    write_atomic(path, text.encode(), mode=mode)


def write_json_atomic(path: Path | str, data: Any, *, indent: int | None = 1) -> None:
    """``write_atomic`` of ``data`` as JSON (with a final newline)."""
    write_atomic(path, (json.dumps(data, indent=indent) + "\n").encode())


def describe_os_error(exc: OSError, what: str) -> str:
    """One line for a failed file operation: ``cannot save X: No space left on device (ENOSPC)``.

    Examples:
        >>> describe_os_error(OSError(errno.EROFS, "Read-only file system", "/mnt/runs"), "cannot write /mnt/runs")
        'cannot write /mnt/runs: Read-only file system (EROFS)'
    """
    name = errno.errorcode.get(exc.errno or 0, "") if exc.errno else ""
    reason = exc.strerror or str(exc) or type(exc).__name__
    return f"{what}: {reason}" + (f" ({name})" if name else "")


def _framed(payload: bytes) -> bytes:
    return MAGIC + hashlib.sha256(payload).hexdigest().encode() + b"\n" + payload


def unframe(blob: bytes) -> bytes | None:
    """The payload of a verified file's bytes, None if the checksum does not match; unframed bytes as they are.

    Examples:
        >>> unframe(_framed(b"abc")), unframe(_framed(b"abc")[:-1]), unframe(b"legacy")
        (b'abc', None, b'legacy')
    """
    if not blob.startswith(MAGIC):
        return None if not blob else blob
    header_end = len(MAGIC) + 64
    digest, payload = blob[len(MAGIC):header_end], blob[header_end + 1:]
    if blob[header_end:header_end + 1] != b"\n" or hashlib.sha256(payload).hexdigest().encode() != digest:
        return None
    return payload


def set_aside(path: Path, suffix: str) -> Path:
    """Rename ``path`` to ``NAME<suffix>`` (replacing an older one), so that nothing reads it again; the new path."""
    aside = path.with_name(path.name + suffix)
    os.replace(path, aside)
    return aside


def previous_path(path: Path) -> Path:
    """Where the generation before ``path`` is kept."""
    return path.with_name(path.name + ".prev")


def write_verified(path: Path | str, data: bytes | Writer, *, mode: int = 0o644, keep_previous: bool = True) -> None:
    """``write_atomic`` of ``data`` behind a SHA-256 header; the file it replaces becomes ``NAME.prev``.

    Raises:
        OSError: As ``write_atomic`` (nothing half written is left; ``NAME.prev`` may then be the newest).
    """
    path = Path(path)
    if callable(data):
        buffer = io.BytesIO()
        data(buffer)
        data = buffer.getvalue()
    if keep_previous and path.exists():
        os.replace(path, previous_path(path))
    write_atomic(path, _framed(data), mode=mode)


def read_verified(path: Path | str) -> bytes | None:
    """The payload of ``path`` (or of its previous generation if ``path`` is damaged); None if neither exists.

    A damaged file (checksum mismatch, truncated, empty) is renamed ``NAME.damaged`` and logged once;
    the previous generation is then used (logged too), so the caller goes on from the last good state.

    Raises:
        DamagedFile: no intact generation is left (the message names the files).
        OSError: a file exists but cannot be read.
    """
    path = Path(path)
    prev = previous_path(path)
    damaged: list[str] = []
    for candidate in (path, prev):
        if not candidate.exists():
            continue
        payload = unframe(candidate.read_bytes())
        if payload is not None:
            if damaged:
                log.warning("%s is damaged (set aside as %s); using the previous generation %s", path,
                            damaged[0], candidate.name)
            return payload
        aside = set_aside(candidate, ".damaged")
        damaged.append(aside.name)
        log.error("%s failed its checksum (truncated or corrupted); set aside as %s", candidate, aside.name)
    if damaged:
        raise DamagedFile(f"{path} is damaged and no intact previous generation is left (set aside: "
                          f"{', '.join(damaged)})")
    return None
