"""The supervisor's watchdog and fatal errors, with the echo service as a real child process."""

from __future__ import annotations

import threading
import time

import pytest

from runtime.compose import load_compose
from runtime.supervisor import Supervisor
from schemas.health import Health
from schemas.motion import Twist
from tests.conftest import client_bus
from tests.integration.test_runtime import ECHO_COMPOSE, collect, wait_for

pytestmark = [pytest.mark.integration, pytest.mark.timeout(90)]


@pytest.fixture
def state_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("COGMAP_STATE_DIR", str(tmp_path / "state"))
    return tmp_path / "state"


def echo_compose(**params):
    compose = load_compose(ECHO_COMPOSE)
    services = {k: v.model_copy(update={"params": {**v.params, **params}}) for k, v in compose.services.items()}
    return compose.model_copy(update={"services": services,
                                      "restart": compose.restart.model_copy(update={"watchdog_s": 3.0})})


def run(sup):
    stop = threading.Event()
    sup.start()
    runner = threading.Thread(target=sup.run_forever, args=(stop,))
    runner.start()
    return stop, runner


def ps_table(capsys) -> str:
    from cli.compositions import main_ps

    capsys.readouterr()
    main_ps([])
    return capsys.readouterr().out


def test_a_hung_handler_is_killed_by_the_watchdog_and_restarted(state_dir, capsys):
    """Before: a handler that never returns left the service 'running' with 0 restarts for ever."""
    sup = Supervisor(echo_compose(hang_on_tick=7))
    stop, runner = run(sup)
    try:
        with client_bus(sup.endpoint) as bus:
            assert wait_for(lambda: "echo" in bus.alive_services(), timeout=15)
            old_pid = sup.children["echo"].pid
            assert wait_for(lambda: sup.children["echo"].last_beat is not None, timeout=10)
            bus.publish(Twist(tick=7, v_mps=0.1, w_radps=0.0))
            assert wait_for(lambda: sup.children["echo"].restarts == 1, timeout=20)
            assert sup.children["echo"].pid != old_pid
            assert sup.children["echo"].reason.startswith("watchdog: no health for")
            state = {s["name"]: s for s in sup.status()["services"]}
            assert state["echo"]["reason"].startswith("watchdog")
            assert wait_for(lambda: "watchdog: no health for" in ps_table(capsys), timeout=10), "cogmap ps says why"
            assert wait_for(lambda: "echo" in bus.alive_services(), timeout=15)
    finally:
        stop.set()
        runner.join(15)


def test_a_fatal_error_stops_the_service_for_good_and_says_why(state_dir):
    sup = Supervisor(echo_compose(fail_on_tick=13))
    stop, runner = run(sup)
    try:
        with client_bus(sup.endpoint) as bus:
            health, sub = collect(bus, Health, service="echo")
            assert wait_for(lambda: "echo" in bus.alive_services(), timeout=15)
            assert wait_for(lambda: len(health) > 0, timeout=10)
            bus.publish(Twist(tick=13, v_mps=0.1, w_radps=0.0))
            assert wait_for(lambda: sup.children["echo"].state == "failed", timeout=15)
            child = sup.children["echo"]
            assert child.reason == "echo: cannot save to /nowhere: No space left on device (ENOSPC)"
            assert any(h.error == child.reason for h in health)
            time.sleep(1.0)
            assert child.restarts == 0 and child.state == "failed"
            sub.undeclare()
    finally:
        stop.set()
        runner.join(15)
