"""The zenoh router: inside a process (tests, ``cogmap explore``) or as its own process.

``python -m runtime.router --listen tcp/127.0.0.1:7447`` runs one until SIGTERM/SIGINT.
Port 0 picks a free port; the real endpoint is read race-free from the router's admin space.
``--connect tcp/HOST:7447`` (repeatable) links this router to another one, router to router, so
services on two hosts share one key space; the link is dialled again (every 0.1 to 0.5 s) for as
long as it is down, at start or after a cut.
A configuration holding secrets (the router's own password) is given as ``--config-file`` (a 0600
file the supervisor writes), never on the command line, which any user can read in ``/proc``.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import zenoh

from runtime.files import write_text_atomic
from runtime.zconfig import ZenohSettings, zenoh_config

log = logging.getLogger(__name__)


class Router:
    """A zenoh router session listening on loopback (or the endpoints given).

    Args:
        listen: Endpoints to listen on; ``tcp/127.0.0.1:0`` picks a free port.
        connect: Other routers to link to (router to router); retried for as long as they are unreachable.
        extra: Raw zenoh config paths to values (auth, access control, TLS).

    Attributes:
        endpoint: The first real listening endpoint, e.g. ``tcp/127.0.0.1:37919``.
        session: The router's own session (it can subscribe to the key space).
    """

    def __init__(self, listen: Sequence[str] = ("tcp/127.0.0.1:0",), *, connect: Sequence[str] = (),
                 extra: dict[str, Any] | None = None):
        settings = ZenohSettings(
            mode="router", connect=list(connect), listen=list(listen),
            extra={"adminspace": {"enabled": True}, **(extra or {})}
        )
        self.session = zenoh.open(zenoh_config(settings))
        self.endpoints = self._locators()
        self.endpoint = self.endpoints[0]

    def _admin(self) -> dict[str, Any]:
        for reply in self.session.get(f"@/{self.session.zid()}/router", timeout=2.0):
            if reply.ok is not None:
                return dict(json.loads(reply.ok.payload.to_string()))
        raise RuntimeError("router admin space did not answer")

    def _locators(self) -> list[str]:
        return list(self._admin()["locators"])

    def linked_routers(self) -> list[str]:
        """The zenoh ids of the routers this one has a session with now (router-to-router links)."""
        return [str(s["peer"]) for s in self._admin().get("sessions", []) if s.get("whatami") == "router"]

    def close(self) -> None:
        """Close the router session; connected clients lose their link."""
        self.session.close()

    def __enter__(self) -> Router:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def main(argv: Sequence[str] | None = None) -> int:
    """Run a router until SIGTERM or SIGINT; print its endpoint on stdout when ready."""
    parser = argparse.ArgumentParser(prog="python -m runtime.router", description=__doc__)
    parser.add_argument("--listen", action="append", default=None, help="endpoint, default tcp/127.0.0.1:7447")
    parser.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                        help="another router to link to, router to router (repeatable); retried while unreachable")
    parser.add_argument("--config-json", default="{}", help="raw zenoh config paths to values, as JSON (no secrets)")
    parser.add_argument("--config-file", type=Path, help="the same as a JSON file (secrets: keep it 0600); "
                        "its paths win over --config-json")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s router %(levelname)s %(message)s")
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    extra = json.loads(args.config_json)
    if args.config_file is not None:
        extra.update(json.loads(args.config_file.read_text()))
    with Router(args.listen or ["tcp/127.0.0.1:7447"], connect=args.connect, extra=extra) as router:
        sys.stdout.write(router.endpoint + "\n")
        sys.stdout.flush()
        endpoint_file = os.environ.get("COGMAP_ROUTER_ENDPOINT_FILE")
        if endpoint_file:
            write_text_atomic(endpoint_file, "\n".join(router.endpoints) + "\n")
        log.info("router listening on %s", ", ".join(router.endpoints))
        while not stop.wait(0.5):
            pass
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
