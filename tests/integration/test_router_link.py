"""Routers linked router to router share one key space; a lost link is dialled again (loopback only)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from runtime.router import Router
from schemas.motion import Twist
from schemas.simulator import Odometry
from tests.conftest import REPO, client_bus
from tests.integration.test_runtime import ECHO_COMPOSE, collect, wait_for

pytestmark = [pytest.mark.integration, pytest.mark.timeout(60)]


def test_clients_of_two_linked_routers_exchange_messages_and_the_link_comes_back():
    with Router(["tcp/127.0.0.1:0"]) as hub:
        endpoint = hub.endpoint
        with Router(["tcp/127.0.0.1:0"], connect=[endpoint]) as edge:
            assert wait_for(lambda: bool(edge.linked_routers()), timeout=5)
            with client_bus(edge.endpoint) as near, client_bus(endpoint) as far:
                got, sub = collect(far, Twist)
                assert wait_for(lambda: near.publish(Twist(tick=1, v_mps=0.1, w_radps=0.0)) or bool(got))
                sub.undeclare()
            hub.close()
            assert wait_for(lambda: not edge.linked_routers(), timeout=15)
            with Router([endpoint]) as again:  # the other router back on the same endpoint
                assert wait_for(lambda: bool(edge.linked_routers()), timeout=10), "the link was not dialled again"
                assert again.linked_routers()


def test_cogmap_up_router_connect_links_its_router_to_another(tmp_path):
    """``cogmap up --router-connect``: the echo service joins its own router, reached through the link."""
    state = tmp_path / "state"
    with Router(["tcp/127.0.0.1:0"]) as hub, client_bus(hub.endpoint) as bus:
        up = subprocess.Popen([sys.executable, "-m", "cli.main", "up", str(ECHO_COMPOSE), "--router-connect",
                               hub.endpoint], cwd=REPO, env={**os.environ, "COGMAP_STATE_DIR": str(state)},
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            assert wait_for(lambda: "echo" in bus.alive_services(), timeout=20)
            comp = json.loads((state / "echo-test.json").read_text())
            assert comp["router_connect"] == [hub.endpoint] and comp["endpoint"] != hub.endpoint
            assert hub.linked_routers()
            odoms, sub = collect(bus, Odometry)

            def echoed() -> bool:
                bus.publish(Twist(tick=1, v_mps=0.1, w_radps=0.0))
                time.sleep(0.05)
                return bool(odoms)

            assert wait_for(echoed)
            sub.undeclare()
        finally:
            up.send_signal(signal.SIGINT)
            up.wait(10)


def test_router_connect_and_connect_together_are_refused(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "cli.main", "up", str(ECHO_COMPOSE), "--connect",
                           "tcp/127.0.0.1:1", "--router-connect", "tcp/127.0.0.1:2"], cwd=REPO, timeout=30,
                          capture_output=True, text=True, env={**os.environ, "COGMAP_STATE_DIR": str(tmp_path)})
    assert proc.returncode == 2
    assert "--router-connect" in proc.stderr and "Traceback" not in proc.stderr
