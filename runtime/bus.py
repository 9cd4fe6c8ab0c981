"""The message bus: a small ``Bus`` protocol and its zenoh implementation.

Adapters and the service loop only see ``Bus``; tests use ``tests/fakes.py::FakeBus``. Every
payload is decoded at this boundary: a callback receives a validated message or a typed codec
error, never raw bytes.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Protocol, TypeVar

import zenoh

from runtime.zconfig import ZenohSettings, zenoh_config
from schemas.base import Message
from schemas.codec import CodecError, SchemaMismatch, decode, encode, encoding_for
from schemas.keys import alive_key, alive_prefix

log = logging.getLogger(__name__)

M = TypeVar("M", bound=Message)
OnMessage = Callable[[Message], None]
OnReject = Callable[[str, CodecError], None]
OnQuery = Callable[[Message, "Responder"], None]
OnAlive = Callable[[str, bool], None]
OnRaw = Callable[[str, bytes, str], None]


class Closeable(Protocol):
    """Something declared on the bus that can be undeclared."""

    def undeclare(self) -> None:
        """Stop it."""
        ...


class Responder(Protocol):
    """Replies once to a query, from any thread."""

    def reply(self, msg: Message) -> None:
        """Send ``msg`` as the reply."""
        ...

    def reply_error(self, text: str) -> None:
        """Send an error reply."""
        ...


class Bus(Protocol):
    """What a service needs from the network."""

    robot_id: str

    def publish(self, msg: Message, *, service: str | None = None) -> None:
        """Publish ``msg`` on its key (``service`` overrides the producing service, for Health)."""
        ...

    def subscribe(self, cls: type[Message], on_message: OnMessage, on_reject: OnReject, *,
                  service: str | None = None, robot: str | None = None) -> Closeable:
        """Deliver every valid ``cls`` message; report every rejected payload.

        ``service`` replaces the producing service's key segment (``"*"``: every service's ``Health``);
        ``robot="*"`` hears every robot's ``cls`` (a fleet), not only this bus's robot's.
        """
        ...

    def subscribe_raw(self, key_expr: str, on_raw: OnRaw) -> Closeable:
        """Deliver ``(key, payload, encoding)`` of every sample on ``key_expr``, undecoded (monitors, recorders)."""
        ...

    def publish_raw(self, key: str, payload: bytes, encoding: str) -> None:
        """Publish already encoded bytes on ``key`` as reliably as ``publish`` (replay)."""
        ...

    def serve(self, cls: type[Message], on_query: OnQuery, on_reject: OnReject) -> Closeable:
        """Answer queries whose payload is a ``cls`` message on ``cls``'s key."""
        ...

    def query(self, request: Message, reply_cls: type[M], *, timeout_s: float) -> M | None:
        """Send ``request`` to its queryable and return the first valid reply, or None."""
        ...

    def declare_alive(self, service: str) -> Closeable:
        """Declare the liveliness token of ``service``."""
        ...

    def watch_alive(self, on_alive: OnAlive) -> Closeable:
        """Report ``(service, alive)`` for every liveliness token of this robot, existing ones too."""
        ...

    def alive_services(self) -> set[str]:
        """The services whose liveliness token exists now."""
        ...

    def is_connected(self) -> bool:
        """True while a router (or peer) is reachable."""
        ...


class _ZenohResponder:
    def __init__(self, query: zenoh.Query):
        self._query = query

    def reply(self, msg: Message) -> None:
        payload, encoding = encode(msg)
        try:
            self._query.reply(self._query.key_expr, payload, encoding=encoding)
        finally:
            self._query.drop()

    def reply_error(self, text: str) -> None:
        try:
            self._query.reply_err(text.encode(), encoding="text/plain")
        finally:
            self._query.drop()


def _decode_sample(payload: bytes, encoding: str, cls: type[M]) -> M:
    return decode(payload, encoding, cls)


class ZenohBus:
    """A ``Bus`` over one zenoh session. Use ``with ZenohBus.open(settings, robot_id=...) as bus:``."""

    def __init__(self, session: zenoh.Session, *, robot_id: str):
        self.session = session
        self.robot_id = robot_id

    def for_robot(self, robot_id: str) -> ZenohBus:
        """A bus of another robot over the same session (a process that serves several robots)."""
        return ZenohBus(self.session, robot_id=robot_id)

    @classmethod
    @contextmanager
    def open(cls, settings: ZenohSettings, *, robot_id: str) -> Iterator[ZenohBus]:
        """Open a session from ``settings``; it is closed (and the process can exit) on leaving."""
        with zenoh.open(zenoh_config(settings)) as session:
            yield cls(session, robot_id=robot_id)

    def publish(self, msg: Message, *, service: str | None = None) -> None:
        """Publish ``msg`` reliably (congestion control BLOCK) on its key.

        This uses ``session.put`` rather than a declared publisher: with zenoh 1.10 a router's access
        control lets only the first put of a declared publisher through (measured), and the secure
        profile must behave like the open one.
        """
        payload, encoding = encode(msg)
        self.session.put(type(msg).key(self.robot_id, service=service), payload, encoding=encoding,
                         congestion_control=zenoh.CongestionControl.BLOCK)

    def put_raw(self, key: str, payload: bytes, encoding: str) -> None:
        """Put raw bytes on ``key`` (fault injection and tools only)."""
        self.session.put(key, payload, encoding=encoding)

    def publish_raw(self, key: str, payload: bytes, encoding: str) -> None:
        """Publish encoded bytes on ``key`` with congestion control BLOCK, as ``publish`` does (replay).

        Unlike ``put_raw`` (fault injection, zenoh's default DROP), nothing is dropped when the
        network is slower than the caller: a replay at ``--speed 0`` must arrive whole and in order.
        """
        self.session.put(key, payload, encoding=encoding, congestion_control=zenoh.CongestionControl.BLOCK)

    def subscribe(self, cls: type[Message], on_message: OnMessage, on_reject: OnReject, *,
                  service: str | None = None, robot: str | None = None) -> Closeable:
        """Subscribe to ``cls``'s key (``service``: whose ``Health``, ``*`` all; ``robot="*"``: every robot's)."""
        key = cls.key(self.robot_id, service=service) if service != "*" else self._wild_key(cls)
        if robot == "*":
            key = "cogmap/*/" + key.split("/", 2)[2]

        def listener(sample: zenoh.Sample) -> None:
            k = str(sample.key_expr)
            try:
                msg = _decode_sample(sample.payload.to_bytes(), str(sample.encoding), cls)
            except CodecError as exc:
                on_reject(k, exc)
                return
            on_message(msg)

        return self.session.declare_subscriber(key, listener)

    def _wild_key(self, cls: type[Message]) -> str:
        return f"cogmap/{self.robot_id}/*/{cls.TOPIC}/v{cls.VERSION}"

    def subscribe_raw(self, key_expr: str, on_raw: OnRaw) -> Closeable:
        """Deliver raw ``(key, payload, encoding)`` of every sample on ``key_expr`` (monitors)."""
        return self.session.declare_subscriber(
            key_expr, lambda s: on_raw(str(s.key_expr), s.payload.to_bytes(), str(s.encoding))
        )

    def serve(self, cls: type[Message], on_query: OnQuery, on_reject: OnReject) -> Closeable:
        """Declare a queryable on ``cls``'s key; the query payload must be a ``cls`` message."""
        key = cls.key(self.robot_id)

        def handler(query: zenoh.Query) -> None:
            responder = _ZenohResponder(query)
            payload = query.payload.to_bytes() if query.payload is not None else b""
            encoding = str(query.encoding) if query.encoding is not None else ""
            try:
                msg = _decode_sample(payload, encoding, cls)
            except CodecError as exc:
                on_reject(key, exc)
                responder.reply_error(f"{exc.kind}: {exc}")
                return
            on_query(msg, responder)

        return self.session.declare_queryable(key, handler)

    def query(self, request: Message, reply_cls: type[M], *, timeout_s: float) -> M | None:
        """Send ``request`` and return the first reply that decodes as ``reply_cls``."""
        payload, encoding = encode(request)
        for reply in self.session.get(
            type(request).key(self.robot_id), payload=payload, encoding=encoding, timeout=timeout_s
        ):
            if reply.ok is None:
                error = reply.err.payload.to_string() if reply.err is not None else "?"
                log.debug("query %s got an error reply: %s", request.SCHEMA, error)
                continue
            try:
                return _decode_sample(reply.ok.payload.to_bytes(), str(reply.ok.encoding), reply_cls)
            except CodecError as exc:
                log.warning("query %s: bad reply: %s", request.SCHEMA, exc)
        return None

    def declare_alive(self, service: str) -> Closeable:
        """Declare ``cogmap/<robot>/alive/<service>``; it vanishes when the session closes."""
        return self.session.liveliness().declare_token(alive_key(self.robot_id, service))

    def watch_alive(self, on_alive: OnAlive) -> Closeable:
        """Report liveliness changes of this robot's services, existing tokens included."""

        def listener(sample: zenoh.Sample) -> None:
            name = str(sample.key_expr).rsplit("/", 1)[-1]
            on_alive(name, sample.kind == zenoh.SampleKind.PUT)

        return self.session.liveliness().declare_subscriber(alive_prefix(self.robot_id), listener, history=True)

    def alive_services(self) -> set[str]:
        """Names of the services whose token exists now."""
        names: set[str] = set()
        for reply in self.session.liveliness().get(alive_prefix(self.robot_id), timeout=1.0):
            if reply.ok is not None:
                names.add(str(reply.ok.key_expr).rsplit("/", 1)[-1])
        return names

    def is_connected(self) -> bool:
        """True while at least one router (client mode) or peer is connected."""
        info = self.session.info
        return bool(info.routers_zid()) or bool(info.peers_zid())


def key_matches(key_expr: str, key: str) -> bool:
    """Whether the zenoh key expression ``key_expr`` (``*``, ``**`` wildcards) matches ``key``.

    Raises:
        ValueError: ``key_expr`` or ``key`` is not a valid key expression.
    """
    try:
        return bool(zenoh.KeyExpr(key_expr).intersects(zenoh.KeyExpr(key)))
    except zenoh.ZError as exc:
        raise ValueError(f"invalid key expression {key_expr!r} or key {key!r} (no empty chunk, no leading or "
                         "trailing '/')") from exc


def check_key_expr(key_expr: str) -> None:
    """Raise ``ValueError`` saying why, if ``key_expr`` is not a valid zenoh key expression.

    Examples:
        >>> check_key_expr("cogmap/*/sim/**")
        >>> check_key_expr("cogmap/#")
        Traceback (most recent call last):
        ...
        ValueError: invalid key expression 'cogmap/#': `#` and `?` are forbidden characters
    """
    try:
        zenoh.KeyExpr(key_expr)
    except zenoh.ZError as exc:
        reason = describe_zenoh_error(exc).removeprefix(f"Invalid Key Expr `{key_expr}`: ")
        raise ValueError(f"invalid key expression {key_expr!r}: {reason}") from exc


_RUST_LOCATION = re.compile(r"\s+at\s+\S+\.rs:\d+\.?$")


def describe_zenoh_error(exc: BaseException) -> str:
    """Zenoh's message of ``exc`` without the Rust source location it ends with (for one-line errors).

    Examples:
        >>> describe_zenoh_error(RuntimeError("Unable to connect to any of [Single(tcp/127.0.0.1:7447)]. "
        ...                                   "Timeout! at /root/.cargo/zenoh/src/net/runtime/orchestrator.rs:388."))
        'Unable to connect to any of [Single(tcp/127.0.0.1:7447)]. Timeout!'
    """
    return _RUST_LOCATION.sub("", str(exc)) or type(exc).__name__


__all__ = ["Bus", "Closeable", "Responder", "SchemaMismatch", "ZenohBus", "check_key_expr", "describe_zenoh_error",
           "encoding_for", "key_matches"]
