"""The health message every service publishes periodically on ``<service>/health``."""

from __future__ import annotations

from pydantic import Field

from schemas.base import Message


class Health(Message):
    """Counters of one service process. ``rejected`` counts bad payloads by ``<key>|<kind>``.

    ``subscribes``, ``publishes`` and ``serves`` are the schema names the service declares (its
    ``ServiceSpec``), so a monitor knows the graph without importing any service's code.

    Change log:
        v1 (rev 1): ``handle_ms_p99``, ``rss_peak_mb``, ``subscribes``, ``publishes``, ``serves``
        (optional; a rev-0 payload still decodes).
        v1 (rev 2): ``slow_handlers``, ``error`` (optional; earlier payloads still decode).
    """

    SERVICE = "any"
    TOPIC = "health"

    service: str = Field(min_length=1, max_length=64)
    pid: int = Field(ge=0)
    uptime_s: float = Field(ge=0)
    handled: int = Field(ge=0)
    published: int = Field(ge=0)
    rejected_total: int = Field(ge=0)
    rejected: dict[str, int] = Field(default_factory=dict)
    dropped: int = Field(ge=0, description="Inbox overflows: data lost.")
    handler_errors: int = Field(ge=0)
    inbox_depth: int = Field(ge=0)
    handle_ms_p50: float = Field(ge=0)
    handle_ms_max: float = Field(ge=0)
    connected: bool = True
    handle_ms_p99: float = Field(default=0.0, ge=0)
    rss_peak_mb: float = Field(default=0.0, ge=0, description="Peak resident memory of the process.")
    subscribes: list[str] = Field(default_factory=list, max_length=64)
    publishes: list[str] = Field(default_factory=list, max_length=64)
    serves: list[str] = Field(default_factory=list, max_length=64)
    slow_handlers: int = Field(default=0, ge=0, description="Handler calls that ran past the service's budget.")
    error: str = Field(default="", max_length=500, description="Set when the service stopped on a fatal error "
                       "(a full or read-only disk...): one line saying what and why; the run must stop.")
