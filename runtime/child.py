"""One supervised child process: how it is started, and the beat pipe its service loop writes to.

Each child gets its own session (Ctrl-C reaches only the supervisor) and ``PR_SET_PDEATHSIG`` so it
dies with a killed supervisor. A service child also gets a pipe (``COGMAP_HEARTBEAT_FD``): its loop
writes a ``.`` with every ``Health`` and ``F<reason>`` and a newline when it stops on a fatal error
(``runtime.service``); the supervisor reads it without blocking.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from runtime.compose import RestartPolicy

REPO = Path(__file__).resolve().parents[1]
PR_SET_PDEATHSIG = 1


def die_with_parent() -> None:
    """In a child, before exec (``preexec_fn``): be SIGKILLed when the parent dies (no orphan)."""
    libc = ctypes.CDLL("libc.so.6", use_errno=True)
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL)


def pid_alive(pid: int) -> bool:
    """True if process ``pid`` exists (and is not a zombie we can see)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return True


@dataclass
class Child:
    """One supervised process."""

    name: str
    argv: list[str]
    policy: RestartPolicy
    log_path: Path
    env: dict[str, str] = field(default_factory=dict)
    proc: subprocess.Popen[bytes] | None = None
    state: str = "stopped"
    restarts: int = 0
    started_at: float = 0.0
    next_start_at: float = 0.0
    exit_code: int | None = None
    failures: int = 0
    heartbeat: bool = False
    reason: str = ""
    last_beat: float | None = None
    failure: str = ""
    _beat_fd: int | None = None
    _beat_buffer: bytes = b""

    def start(self) -> None:
        """Spawn the process (logs appended to ``log_path``; a beat pipe if ``heartbeat``)."""
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self._close_beats()
        env = {**os.environ, **self.env}
        pass_fds: tuple[int, ...] = ()
        write_fd = None
        if self.heartbeat:
            self._beat_fd, write_fd = os.pipe()
            os.set_blocking(self._beat_fd, False)
            env["COGMAP_HEARTBEAT_FD"] = str(write_fd)
            pass_fds = (write_fd,)
        try:
            with open(self.log_path, "ab") as out:
                self.proc = subprocess.Popen(
                    self.argv, cwd=REPO, stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT,
                    start_new_session=True, preexec_fn=die_with_parent, env=env, pass_fds=pass_fds,
                )
        finally:
            if write_fd is not None:
                os.close(write_fd)
        self.state = "running"
        self.started_at = time.time()
        self.last_beat = None
        self.failure = ""
        self.exit_code = None

    def read_beats(self, now: float) -> None:
        """Take what the child wrote on its beat pipe: beats, and a failure line (``F<reason>``)."""
        if self._beat_fd is None:
            return
        chunks = []
        while True:
            try:
                data = os.read(self._beat_fd, 65536)
            except BlockingIOError:
                break
            except OSError:
                self._close_beats()
                break
            if not data:
                break
            chunks.append(data)
        if not chunks:
            return
        self.last_beat = now
        self._beat_buffer += b"".join(chunks)
        while True:  # beats are dots; a failure is "F<reason>\n"
            start = self._beat_buffer.find(b"F")
            if start < 0:
                self._beat_buffer = b""
                return
            end = self._beat_buffer.find(b"\n", start)
            if end < 0:
                self._beat_buffer = self._beat_buffer[start:]
                return
            self.failure = self._beat_buffer[start + 1:end].decode(errors="replace")
            self._beat_buffer = self._beat_buffer[end + 1:]

    def _close_beats(self) -> None:
        if self._beat_fd is not None:
            os.close(self._beat_fd)
            self._beat_fd = None
        self._beat_buffer = b""

    @property
    def pid(self) -> int | None:
        """The pid of the running process, if any."""
        return self.proc.pid if self.proc is not None and self.state == "running" else None

    def describe(self) -> dict[str, Any]:
        """A JSON-able summary for ``cogmap ps``."""
        return {
            "name": self.name, "pid": self.pid, "state": self.state, "restarts": self.restarts,
            "started_at": self.started_at, "exit_code": self.exit_code, "log": str(self.log_path),
            "reason": self.reason,
        }


