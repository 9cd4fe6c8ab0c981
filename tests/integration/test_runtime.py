"""The runtime over a real in-process zenoh router: processes, bad payloads, the supervisor."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from schemas.codec import encode
from schemas.health import Health
from schemas.motion import Twist
from schemas.simulator import Odometry
from tests.conftest import REPO, client_bus, service_process
from tests.contract.examples import EXAMPLES
from tests.integration.echo_service import SPEC as ECHO_SPEC

pytestmark = [pytest.mark.integration, pytest.mark.timeout(60)]
ECHO_COMPOSE = Path(__file__).parent / "echo.toml"


def wait_for(predicate, timeout=10.0, period=0.02):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(period)
    return False


def collect(bus, cls, **kw):
    got, lock = [], threading.Lock()

    def on(msg):
        with lock:
            got.append(msg)

    return got, bus.subscribe(cls, on, lambda k, e: None, **kw)


def test_two_processes_exchange_messages_through_the_router(zrouter):
    with service_process("tests.integration.echo_service", zrouter.endpoint, "--set", "gain=3.0"), \
            client_bus(zrouter.endpoint) as bus:
        assert wait_for(lambda: "echo" in bus.alive_services())
        odoms, sub = collect(bus, Odometry)
        for tick in range(20):
            bus.publish(Twist(tick=tick, v_mps=0.1, w_radps=0.0))
        assert wait_for(lambda: len(odoms) == 20)
        assert sorted(o.tick for o in odoms) == list(range(1, 21))
        assert odoms[0].odom_x_m == pytest.approx(0.3)
        sub.undeclare()


def test_bad_payloads_are_counted_and_the_service_survives(zrouter):
    rng = random.Random(7)
    with service_process("tests.integration.echo_service", zrouter.endpoint), client_bus(zrouter.endpoint) as bus:
        assert wait_for(lambda: "echo" in bus.alive_services())
        healths, sub = collect(bus, Health, service="echo")
        sent = 0
        for cls in ECHO_SPEC.subscribes:
            key = cls.key(bus.robot_id)
            encoding = f"application/msgpack;{cls.SCHEMA}/{cls.VERSION}"
            for _ in range(30):
                bus.put_raw(key, rng.randbytes(rng.randint(0, 64)), encoding)
                sent += 1
            for other, example in EXAMPLES.items():
                if other is not cls:
                    payload, other_encoding = encode(example)
                    bus.put_raw(key, payload, other_encoding)
                    sent += 1
        odoms, sub2 = collect(bus, Odometry)
        bus.publish(Twist(tick=1, v_mps=0.1, w_radps=0.0))
        assert wait_for(lambda: len(odoms) == 1), "the service stopped answering after bad payloads"
        assert wait_for(lambda: healths and healths[-1].rejected_total == sent, timeout=15)
        kinds = {label.rsplit("|", 1)[1] for label in healths[-1].rejected}
        assert kinds == {"decode", "schema"}
        assert "echo" in bus.alive_services()
        sub.undeclare()
        sub2.undeclare()


@pytest.fixture
def state_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("COGMAP_STATE_DIR", str(tmp_path / "state"))
    return tmp_path / "state"


def test_supervisor_restarts_a_killed_child(state_dir):
    from runtime.compose import load_compose
    from runtime.supervisor import Supervisor

    sup = Supervisor(load_compose(ECHO_COMPOSE))
    stop = threading.Event()
    sup.start()
    runner = threading.Thread(target=sup.run_forever, args=(stop,))
    runner.start()
    try:
        with client_bus(sup.endpoint) as bus:
            assert wait_for(lambda: "echo" in bus.alive_services())
            old_pid = sup.children["echo"].pid
            os.kill(old_pid, signal.SIGKILL)
            # timeouts against hanging only: how fast it comes back is `cogmap bench runtime`
            assert wait_for(lambda: sup.children["echo"].pid not in (None, old_pid), timeout=20)
            assert wait_for(lambda: "echo" in bus.alive_services(), timeout=20)
            assert sup.children["echo"].restarts == 1
            assert not _alive(old_pid)
            state = json.loads(sup.state_path.read_text())
            assert {s["name"] for s in state["services"]} == {"router", "echo"}
    finally:
        stop.set()
        runner.join(10)
    assert not sup.state_path.exists()


def _cogmap(*args, **kw):
    return subprocess.run([sys.executable, "-m", "cli.main", *args], cwd=REPO, capture_output=True,
                          text=True, timeout=30, **kw)


def test_cogmap_up_ps_down_leave_no_orphan(state_dir):
    env = {**os.environ, "COGMAP_STATE_DIR": str(state_dir)}
    up = subprocess.Popen([sys.executable, "-m", "cli.main", "up", str(ECHO_COMPOSE)], cwd=REPO,
                          env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        assert wait_for(lambda: (state_dir / "echo-test.json").exists(), timeout=15)
        ps = _cogmap("ps", "--json", env=env)
        comps = json.loads(ps.stdout)
        assert [c["name"] for c in comps] == ["echo-test"]
        pids = [s["pid"] for s in comps[0]["services"]]
        assert all(pids) and len(pids) == 2
        table = _cogmap("ps", env=env).stdout
        assert "echo" in table and "router" in table
        down = _cogmap("down", "echo-test", "--timeout", "20", env=env)  # how fast: cogmap bench runtime
        assert down.returncode == 0, down.stderr
        up.wait(20)
        assert all(not _alive(pid) for pid in pids)
        assert not (state_dir / "echo-test.json").exists()
    finally:
        if up.poll() is None:
            up.kill()
            up.wait(5)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_stops_everything(state_dir, sig):
    env = {**os.environ, "COGMAP_STATE_DIR": str(state_dir)}
    up = subprocess.Popen([sys.executable, "-m", "cli.main", "up", str(ECHO_COMPOSE)], cwd=REPO,
                          env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        assert wait_for(lambda: (state_dir / "echo-test.json").exists(), timeout=15)
        state = json.loads((state_dir / "echo-test.json").read_text())
        pids = [s["pid"] for s in state["services"]]
        up.send_signal(sig)
        assert up.wait(20) == 0  # a timeout against hanging only: how fast is `cogmap bench runtime`
        assert wait_for(lambda: all(not _alive(pid) for pid in pids), timeout=10)
        assert not (state_dir / "echo-test.json").exists()
    finally:
        if up.poll() is None:
            up.kill()
            up.wait(5)


def test_bad_compose_file_is_a_clear_error(tmp_path, state_dir):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[services.echo]\nrestrat = 1\n')
    out = _cogmap("up", str(bad), env={**os.environ, "COGMAP_STATE_DIR": str(state_dir)})
    assert out.returncode == 2
    assert "services.echo.restrat" in out.stderr


def _alive(pid):
    from runtime.supervisor import pid_alive
    return pid_alive(pid)


def test_monitor_and_graph_show_the_key_space(zrouter):
    with service_process("tests.integration.echo_service", zrouter.endpoint), client_bus(zrouter.endpoint) as bus:
        assert wait_for(lambda: "echo" in bus.alive_services())
        mon = subprocess.Popen([sys.executable, "-m", "cli.main", "monitor", "--connect",
                                zrouter.endpoint, "--duration", "3.0", "--json"], cwd=REPO, stdout=subprocess.PIPE,
                               text=True)
        # Its window opens once it has started, which takes seconds on a busy machine (a fixed sleep
        # before publishing missed it): publish, with a junk payload now and then, until it closes.
        tick = junk = 0
        deadline = time.monotonic() + 60
        while mon.poll() is None and time.monotonic() < deadline:
            if tick % 10 == 0:
                bus.put_raw(Twist.key("tb3"), b"junk", "application/msgpack;motion.Twist/1")
                junk += 1
            bus.publish(Twist(tick=tick, v_mps=0.1, w_radps=0.0))
            tick += 1
            time.sleep(0.05)
        out, _ = mon.communicate(timeout=15)
        snap = json.loads(out)
        assert snap["keys"]["cogmap/tb3/sim/odom/v1"]["count"] >= 10
        assert snap["keys"]["cogmap/tb3/sim/odom/v1"]["rate_hz"] > 0
        assert 1 <= snap["keys"]["cogmap/tb3/motion/cmd_vel/v1"]["undecodable"] <= junk
        assert 1 <= snap["health"]["echo"]["rejected_total"] <= junk
        graph = _cogmap("graph", "--connect", zrouter.endpoint, "--json", "--listen-s", "1.2")
        services = json.loads(graph.stdout)["services"]
        assert "echo" in services
        assert "cogmap/tb3/echo/health/v1" in services["echo"]["observed_keys"]


def test_monitor_into_a_pipe_prints_one_plain_table_at_the_end(zrouter):
    with service_process("tests.integration.echo_service", zrouter.endpoint), client_bus(zrouter.endpoint) as bus:
        assert wait_for(lambda: "echo" in bus.alive_services())
        out = subprocess.run([sys.executable, "-m", "cli.main", "monitor", "--connect", zrouter.endpoint,
                              "--duration", "2.0", "--interval", "0.2"], cwd=REPO, capture_output=True, text=True,
                             timeout=30)
    assert out.returncode == 0, out.stderr
    assert "\x1b" not in out.stdout
    assert out.stdout.count("cogmap/tb3/echo/health/v1") == 1 and "services" in out.stdout


def test_cogmap_up_connect_joins_a_router_that_runs_elsewhere(zrouter, state_dir):
    env = {**os.environ, "COGMAP_STATE_DIR": str(state_dir)}
    up = subprocess.Popen([sys.executable, "-m", "cli.main", "up", str(ECHO_COMPOSE), "--connect",
                           zrouter.endpoint, "--name", "remote-echo"], cwd=REPO, env=env,
                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        with client_bus(zrouter.endpoint) as bus:
            assert wait_for(lambda: "echo" in bus.alive_services(), timeout=15)
        state = json.loads((state_dir / "remote-echo.json").read_text())
        assert state["endpoint"] == zrouter.endpoint
        assert [s["name"] for s in state["services"]] == ["echo"]
    finally:
        up.send_signal(signal.SIGINT)
        up.wait(5)


@pytest.mark.timeout(180)
def test_the_runtime_benchmark_measures_restart_and_stop_and_leaves_nothing_running():
    from benchmarks.runtime import run

    result = run(trials=1)
    assert result["errors"] == [] and result["restart"]["orphans"] == 0
    (trial,) = result["restart"]["trials"]
    assert trial["respawn_s"] > 0 and trial["alive_s"] >= trial["respawn_s"]
    assert all(result["stop"][f"{how}_s"] > 0 for how in ("down", "sigint", "sigterm"))
    assert result["stop"]["all_gone_s_max"] is not None
