"""Durable atomic file writes: the one way cogmap replaces a file (checkpoints, state, reports).

``write_atomic`` writes into a temporary file in the same folder, flushes and fsyncs it, renames it
over the target and fsyncs the folder, so a crash or a power cut leaves either the old file or the
new one, never half of one; a failed write (a full disk, a read-only folder) removes its temporary
file and raises ``OSError`` for the caller to report.
"""

from __future__ import annotations

import errno
import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

Writer = Callable[[BinaryIO], object]


def _fsync_dir(directory: Path) -> None:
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
        >>> target = pathlib.Path(tempfile.mkdtemp()) / "state.json"
        >>> write_atomic(target, b"{}")
        >>> target.read_bytes(), [p.name for p in target.parent.iterdir()]
        (b'{}', ['state.json'])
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
        _fsync_dir(path.parent)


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
