"""A fake bus for adapter unit tests: records what is published, delivers what a test injects.

It encodes and decodes through the real codec, so a test also exercises the wire contract.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable
from typing import Any, TypeVar

from schemas.base import Message
from schemas.codec import CodecError, decode, encode

M = TypeVar("M", bound=Message)


class _Handle:
    def __init__(self, on_undeclare: Callable[[], None] = lambda: None):
        self._on_undeclare = on_undeclare

    def undeclare(self) -> None:
        self._on_undeclare()


class _Reply:
    def __init__(self) -> None:
        self.message: Message | None = None
        self.error: str | None = None

    def reply(self, msg: Message) -> None:
        self.message = msg

    def reply_error(self, text: str) -> None:
        self.error = text


def key_expr_matches(key_expr: str, key: str) -> bool:
    """A small zenoh key-expression match: ``*`` is one chunk, ``**`` any number of chunks."""
    def match(pattern: list[str], chunks: list[str]) -> bool:
        if not pattern:
            return not chunks
        if pattern[0] == "**":
            return any(match(pattern[1:], chunks[i:]) for i in range(len(chunks) + 1))
        return bool(chunks) and pattern[0] in ("*", chunks[0]) and match(pattern[1:], chunks[1:])
    return match(key_expr.split("/"), key.split("/"))


class FakeBus:
    """In-memory ``Bus``. ``published`` lists every message; ``replies`` answers ``query``."""

    def __init__(self, robot_id: str = "tb3") -> None:
        self.robot_id = robot_id
        self.published: list[Message] = []
        self.subscribers: dict[str, list[tuple[type[Message], Any, Any]]] = defaultdict(list)
        self.servers: dict[str, tuple[type[Message], Any, Any]] = {}
        self.replies: dict[type[Message], Callable[[Message], Message | None]] = {}
        self.alive: set[str] = set()
        self.alive_watchers: list[Callable[[str, bool], None]] = []
        self.connected = True
        self.raw_published: list[tuple[str, bytes, str]] = []
        self.raw_subscribers: list[tuple[str, Callable[[str, bytes, str], None]]] = []

    def publish(self, msg: Message, *, service: str | None = None) -> None:
        payload, encoding = encode(msg)
        self.published.append(decode(payload, encoding, type(msg)))

    def of_type(self, cls: type[M]) -> list[M]:
        """Published messages of class ``cls``, in order."""
        return [m for m in self.published if isinstance(m, cls)]

    def subscribe(self, cls: type[Message], on_message: Any, on_reject: Any, **_: Any) -> _Handle:
        key = cls.key(self.robot_id)
        self.subscribers[key].append((cls, on_message, on_reject))
        return _Handle()

    def inject(self, msg: Message) -> None:
        """Deliver ``msg`` to the subscribers of its key, through the codec."""
        payload, encoding = encode(msg)
        self.inject_raw(type(msg).key(self.robot_id), payload, encoding)

    def subscribe_raw(self, key_expr: str, on_raw: Callable[[str, bytes, str], None]) -> _Handle:
        entry = (key_expr, on_raw)
        self.raw_subscribers.append(entry)
        return _Handle(lambda: self.raw_subscribers.remove(entry))

    def publish_raw(self, key: str, payload: bytes, encoding: str) -> None:
        """Record the bytes and deliver them like ``inject_raw``."""
        self.raw_published.append((key, payload, encoding))
        self.inject_raw(key, payload, encoding)

    def inject_raw(self, key: str, payload: bytes, encoding: str) -> None:
        """Deliver raw bytes to the subscribers of ``key``; bad bytes go to their reject hooks."""
        for key_expr, on_raw in list(self.raw_subscribers):
            if key_expr_matches(key_expr, key):
                on_raw(key, payload, encoding)
        for cls, on_message, on_reject in self.subscribers.get(key, []):
            try:
                on_message(decode(payload, encoding, cls))
            except CodecError as exc:
                on_reject(key, exc)

    def serve(self, cls: type[Message], on_query: Any, on_reject: Any) -> _Handle:
        self.servers[cls.key(self.robot_id)] = (cls, on_query, on_reject)
        return _Handle()

    def ask(self, request: Message) -> _Reply:
        """Send ``request`` to the served queryable; the reply arrives once the loop handles it."""
        _cls, on_query, _ = self.servers[type(request).key(self.robot_id)]
        reply = _Reply()
        on_query(request, reply)
        return reply

    def query(self, request: Message, reply_cls: type[M], *, timeout_s: float) -> M | None:
        answer = self.replies.get(type(request))
        if answer is None:
            return None
        out = answer(request)
        return out if isinstance(out, reply_cls) else None

    def declare_alive(self, service: str) -> _Handle:
        self.set_alive(service, True)
        return _Handle(lambda: self.set_alive(service, False))

    def set_alive(self, service: str, alive: bool) -> None:
        """Create or remove a liveliness token, telling the watchers."""
        (self.alive.add if alive else self.alive.discard)(service)
        for watcher in self.alive_watchers:
            watcher(service, alive)

    def watch_alive(self, on_alive: Callable[[str, bool], None]) -> _Handle:
        self.alive_watchers.append(on_alive)
        for name in sorted(self.alive):
            on_alive(name, True)
        return _Handle()

    def alive_services(self) -> set[str]:
        return set(self.alive)

    def is_connected(self) -> bool:
        return self.connected
