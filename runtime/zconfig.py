"""Zenoh session settings and the one function that turns them into a ``zenoh.Config``.

Defaults are loopback only: explicit ``127.0.0.1`` endpoints, multicast and gossip scouting off,
and a reconnect policy tuned so a restarted router is found again within about half a second.
"""

from __future__ import annotations

import json
from typing import Any, Literal

import zenoh
from pydantic import BaseModel, ConfigDict, Field

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
RETRY = {"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 1.5}


class ZenohSettings(BaseModel):
    """How a process joins the zenoh network."""

    model_config = ConfigDict(extra="forbid")

    mode: Literal["client", "peer", "router"] = "client"
    connect: list[str] = Field(default_factory=lambda: [DEFAULT_ENDPOINT])
    listen: list[str] = Field(default_factory=list)
    connect_timeout_ms: int = Field(default=10_000, ge=-1)
    user: str | None = None
    password: str | None = None
    root_ca_certificate: str | None = None
    extra: dict[str, Any] = Field(default_factory=dict, description="Raw zenoh config paths to values.")


def zenoh_config(settings: ZenohSettings) -> zenoh.Config:
    """Build a ``zenoh.Config`` from ``settings`` (loopback, no multicast, tuned retry)."""
    base: dict[str, Any] = {
        "mode": settings.mode,
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "listen": {"endpoints": list(settings.listen)},
        "connect": {"endpoints": list(settings.connect)},
    }
    cfg = zenoh.Config.from_json5(json.dumps(base))
    extra: dict[str, Any] = {"scouting/delay": 0}
    extra["connect/retry"] = RETRY
    if settings.mode != "router":
        extra["connect/timeout_ms"] = settings.connect_timeout_ms
        extra["connect/exit_on_failure"] = True
    # A router keeps zenoh's defaults for its own connect endpoints (other routers): it waits for them
    # forever (timeout -1) without exiting, and dials a lost one again at the RETRY pace.
    if settings.user is not None:
        extra["transport/auth/usrpwd"] = {"user": settings.user, "password": settings.password or ""}
    if settings.root_ca_certificate is not None:
        extra["transport/link/tls"] = {"root_ca_certificate": settings.root_ca_certificate}
    extra.update(settings.extra)
    for path, value in extra.items():
        cfg.insert_json5(path, json.dumps(value))
    return cfg


def client_settings(endpoint: str, **kwargs: Any) -> ZenohSettings:
    """Settings of a client session connected to ``endpoint`` only."""
    return ZenohSettings(mode="client", connect=[endpoint], **kwargs)
