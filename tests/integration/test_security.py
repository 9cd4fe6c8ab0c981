"""The secure profile: credentials, the router's access-control list, TLS."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest

from runtime.bus import ZenohBus
from runtime.router import Router
from runtime.security import OPERATOR, make_certificates, make_credentials, router_security_config
from runtime.zconfig import ZenohSettings
from schemas.motion import Twist
from schemas.planner import MoveTo
from schemas.simulator import Odometry, TruthState
from tests.contract.examples import EXAMPLES

pytestmark = [pytest.mark.integration, pytest.mark.timeout(60)]
SERVICES = ["simulator", "perception", "belief", "planner", "motion"]


def wait_for(predicate, timeout=5.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return False


@pytest.fixture
def secure_router(tmp_path):
    creds = make_credentials(SERVICES, tmp_path / "secrets")
    with Router(["tcp/127.0.0.1:0"], extra=router_security_config("tb3", SERVICES, creds)) as router:
        yield router, creds


def open_as(endpoint, user, password, **kw):
    settings = ZenohSettings(mode="client", connect=[endpoint], user=user, password=password,
                             connect_timeout_ms=0, **kw)
    return ZenohBus.open(settings, robot_id="tb3")


def collect(bus, cls):
    got, lock = [], threading.Lock()

    def on(msg):
        with lock:
            got.append(msg)
    return got, bus.subscribe(cls, on, lambda k, e: None)


def test_credentials_file_is_private(secure_router):
    _router, creds = secure_router
    assert creds.users_file.stat().st_mode & 0o077 == 0
    assert "router:" not in creds.users_file.read_text()


@pytest.mark.parametrize("user,password", [("planner", "wrong"), ("nobody", "x"), (None, None)])
def test_wrong_credentials_are_refused(secure_router, user, password):
    router, _ = secure_router
    with pytest.raises(Exception, match="(?i)unable to connect"):
        with open_as(router.endpoint, user, password):
            pass


def test_only_the_planner_publishes_goals_and_only_motion_velocity(secure_router):
    router, creds = secure_router
    with open_as(router.endpoint, OPERATOR, creds.password(OPERATOR)) as operator, \
            open_as(router.endpoint, "planner", creds.password("planner")) as planner, \
            open_as(router.endpoint, "motion", creds.password("motion")) as motion:
        goals, s1 = collect(operator, MoveTo)
        twists, s2 = collect(operator, Twist)
        real_goal, real_twist = EXAMPLES[MoveTo], EXAMPLES[Twist]
        forged_goal = real_goal.model_copy(update={"goal_id": 999})
        forged_twist = real_twist.model_copy(update={"v_mps": 1.9})

        def publish_round():
            planner.publish(real_goal)
            planner.publish(forged_twist)   # not the planner's key: the router drops it
            motion.publish(forged_goal)     # not motion's key: dropped
            motion.publish(real_twist)
            return bool(goals) and bool(twists)

        assert wait_for(publish_round, timeout=10)
        time.sleep(0.3)
        assert {g.goal_id for g in goals} == {real_goal.goal_id}
        assert {t.v_mps for t in twists} == {real_twist.v_mps}
        s1.undeclare()
        s2.undeclare()


def test_no_agent_service_reads_truth(secure_router):
    router, creds = secure_router
    with open_as(router.endpoint, OPERATOR, creds.password(OPERATOR)) as operator, \
            open_as(router.endpoint, "simulator", creds.password("simulator")) as sim, \
            open_as(router.endpoint, "planner", creds.password("planner")) as planner:
        seen_by_operator, s1 = collect(operator, TruthState)
        seen_by_planner, s2 = collect(planner, TruthState)
        assert wait_for(lambda: sim.publish(EXAMPLES[TruthState]) or len(seen_by_operator) >= 3, timeout=10)
        time.sleep(0.3)
        assert seen_by_planner == []
        s1.undeclare()
        s2.undeclare()


def test_liveliness_works_and_cannot_be_impersonated(secure_router):
    router, creds = secure_router
    with open_as(router.endpoint, OPERATOR, creds.password(OPERATOR)) as operator, \
            open_as(router.endpoint, "planner", creds.password("planner")) as planner:
        own = planner.declare_alive("planner")
        fake = planner.declare_alive("motion")
        assert wait_for(lambda: "planner" in operator.alive_services())
        assert "motion" not in operator.alive_services()
        assert wait_for(lambda: "planner" in planner.alive_services())
        own.undeclare()
        fake.undeclare()


def test_tls_link_needs_the_right_ca(tmp_path):
    certs = make_certificates(tmp_path / "tls")
    other = make_certificates(tmp_path / "other")
    extra = {"transport/link/tls": {"listen_certificate": certs["server_cert"],
                                    "listen_private_key": certs["server_key"]}}
    with Router(["tls/127.0.0.1:0"], extra=extra) as router:
        endpoint = router.endpoint.replace("127.0.0.1", "localhost")
        settings = ZenohSettings(mode="client", connect=[endpoint], root_ca_certificate=certs["ca_cert"],
                                 connect_timeout_ms=0)
        with ZenohBus.open(settings, robot_id="tb3") as a, ZenohBus.open(settings, robot_id="tb3") as b:
            got, sub = collect(b, Twist)
            time.sleep(0.3)
            a.publish(EXAMPLES[Twist])
            assert wait_for(lambda: len(got) == 1)
            sub.undeclare()
        bad = settings.model_copy(update={"root_ca_certificate": other["ca_cert"]})
        with pytest.raises(Exception, match="(?i)unable to connect"):
            with ZenohBus.open(bad, robot_id="tb3"):
                pass
        plain = ZenohSettings(mode="client", connect=[router.endpoint.replace("tls/", "tcp/")], connect_timeout_ms=0)
        with pytest.raises(Exception, match="(?i)unable to connect"):
            with ZenohBus.open(plain, robot_id="tb3"):
                pass


def test_tls_client_dials_the_router_only_by_a_name_its_certificate_holds(tmp_path):
    """A remote module dials the router by another address (here 127.0.0.2, still loopback)."""
    plain = make_certificates(tmp_path / "plain")
    named = make_certificates(tmp_path / "named", hosts=["127.0.0.2"])
    for certs, accepted in ((plain, False), (named, True)):
        extra = {"transport/link/tls": {"listen_certificate": certs["server_cert"],
                                        "listen_private_key": certs["server_key"]}}
        with Router(["tls/127.0.0.2:0"], extra=extra) as router:
            assert "127.0.0.2" in router.endpoint
            settings = ZenohSettings(mode="client", connect=[router.endpoint], root_ca_certificate=certs["ca_cert"],
                                     connect_timeout_ms=0)
            if accepted:
                with ZenohBus.open(settings, robot_id="tb3"):
                    pass
            else:
                with pytest.raises(Exception, match="(?i)unable to connect"):
                    with ZenohBus.open(settings, robot_id="tb3"):
                        pass


def test_supervised_secure_composition_gives_each_service_its_own_login(tmp_path, monkeypatch):
    """The echo service logs in as itself; a client with its password but another user name is refused."""
    from runtime.compose import load_compose
    from runtime.supervisor import Supervisor
    from tests.integration.test_runtime import ECHO_COMPOSE

    monkeypatch.setenv("COGMAP_STATE_DIR", str(tmp_path / "state"))
    compose = load_compose(ECHO_COMPOSE)
    compose = compose.model_copy(update={"security": compose.security.model_copy(update={"enabled": True,
                                                                                          "tls": True})})
    with Supervisor(compose, run_dir=tmp_path / "run") as sup:
        assert sup.tls_endpoint and sup.tls_endpoint.startswith("tls/")
        with ZenohBus.open(sup.client_settings(), robot_id="tb3") as operator:
            assert wait_for(lambda: "echo" in operator.alive_services(), timeout=10)
            odoms, sub = collect(operator, Odometry)
            time.sleep(0.3)
            operator.publish(Twist(tick=1, v_mps=0.1, w_radps=0.0))
            assert wait_for(lambda: len(odoms) == 1)
            sub.undeclare()
        with pytest.raises(Exception, match="(?i)unable to connect"):
            with open_as(sup.endpoint, "planner", sup.credentials.password("echo")):
                pass
        state = sup.status()
        assert state["secure"] and state["users_file"]


def test_a_remote_module_joins_over_tls_with_credentials_and_takes_over(tmp_path):
    """As another host would: --connect tls/..., --root-ca, --user, password from the environment."""
    import json
    import os
    import subprocess
    import sys

    from runtime.security import read_credentials
    from tests.conftest import REPO

    state = tmp_path / "state"
    env = {**os.environ, "COGMAP_STATE_DIR": str(state)}
    up = subprocess.Popen([sys.executable, "-m", "cli.main", "up",
                           str(REPO / "tests" / "integration" / "echo_secure.toml")], cwd=REPO, env=env,
                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    remote = None
    try:
        assert wait_for(lambda: (state / "echo-secure.json").exists(), timeout=15)
        comp = json.loads((state / "echo-secure.json").read_text())
        creds = read_credentials(Path(comp["users_file"]))
        tls = comp["tls_endpoint"].replace("127.0.0.1", "localhost")
        operator_settings = ZenohSettings(mode="client", connect=[comp["endpoint"]], user=OPERATOR,
                                          password=creds.password(OPERATOR))
        with ZenohBus.open(operator_settings, robot_id="tb3") as operator:
            assert wait_for(lambda: "echo" in operator.alive_services(), timeout=10)
            wrong = subprocess.run([sys.executable, "-m", "tests.integration.echo_service", "--connect", tls,
                                    "--root-ca", comp["ca_certificate"], "--user", "echo"], cwd=REPO, timeout=30,
                                   env={**env, "COGMAP_ZENOH_PASSWORD": "wrong"}, capture_output=True)
            assert wrong.returncode != 0
            remote = subprocess.Popen([sys.executable, "-m", "tests.integration.echo_service", "--connect", tls,
                                       "--root-ca", comp["ca_certificate"], "--user", "echo", "--set", "gain=5.0"],
                                      cwd=REPO, env={**env, "COGMAP_ZENOH_PASSWORD": creds.password("echo")},
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            down = subprocess.run([sys.executable, "-m", "cli.main", "down", "echo-secure", "--service",
                                   "echo"], cwd=REPO, env=env, capture_output=True, text=True, timeout=30)
            assert down.returncode == 0, down.stderr
            comp = json.loads((state / "echo-secure.json").read_text())
            assert {s["name"]: s["state"] for s in comp["services"]}["echo"] == "handed-over"
            odoms, sub = collect(operator, Odometry)

            def answered_by_remote():
                operator.publish(Twist(tick=3, v_mps=0.1, w_radps=0.0))
                return any(o.odom_x_m == pytest.approx(0.5) for o in odoms)

            assert wait_for(answered_by_remote, timeout=10)
            time.sleep(0.5)
            assert all(o.odom_x_m == pytest.approx(0.5) for o in odoms[-3:]), "the local echo still answers"
            sub.undeclare()
    finally:
        if remote is not None:
            remote.terminate()
            remote.wait(5)
        up.send_signal(__import__("signal").SIGINT)
        up.wait(10)


def _all_replies(bus, request, reply_cls, *, timeout=2.0):
    """Every reply to ``request`` from every queryable (no consolidation), decoded; errors as strings."""
    import zenoh

    from schemas.codec import CodecError, decode, encode
    payload, encoding = encode(request)
    out = []
    for reply in bus.session.get(type(request).key(bus.robot_id), payload=payload, encoding=encoding,
                                 timeout=timeout, target=zenoh.QueryTarget.ALL,
                                 consolidation=zenoh.ConsolidationMode.NONE):
        if reply.ok is None:
            out.append("error")
            continue
        try:
            out.append(decode(reply.ok.payload.to_bytes(), str(reply.ok.encoding), reply_cls))
        except CodecError:
            out.append("undecodable")
    return out


def _serve(bus, request_cls, reply):
    return bus.serve(request_cls, lambda req, responder: responder.reply(reply), lambda k, e: None)


@pytest.mark.parametrize("owner,request_cls,reply_cls,forgers,asker", [
    ("simulator", "CameraRequest", "CameraFrames", ["planner", "perception", "belief", "motion"], "perception"),
    ("belief", "MapSnapshotRequest", "MapSnapshot", ["perception", "planner", "simulator", "motion"], "planner"),
    ("perception", "ViewQuery", "ViewMatch", ["planner", "belief", "simulator", "motion"], "planner"),
    ("belief", "GridRequest", "OccupancyGrid", ["perception", "planner", "simulator", "motion"], "planner"),
    ("perception", "ViewDigestRequest", "ViewDigests", ["planner", "belief", "simulator", "motion"], "planner"),
])
def test_only_the_owner_of_a_queryable_may_declare_it_and_reply(secure_router, owner, request_cls, reply_cls,
                                                                 forgers, asker):
    """Before (issue 17, finding 2): the planner user's queryable on sim/camera won the reply (perception
    used its forged frames in 10 of 10 observations); the perception user could answer belief/map_snapshot."""
    import schemas
    router, creds = secure_router
    request_type = next(c for c in schemas.REGISTRY.values() if c.__name__ == request_cls)
    reply_type = next(c for c in schemas.REGISTRY.values() if c.__name__ == reply_cls)
    real = EXAMPLES[reply_type]
    request = EXAMPLES[request_type]
    forged = {name: _forged(real, k) for k, name in enumerate(forgers)}
    with open_as(router.endpoint, owner, creds.password(owner)) as owner_bus, \
            open_as(router.endpoint, asker, creds.password(asker)) as asker_bus:
        buses = [open_as(router.endpoint, name, creds.password(name)) for name in forgers]
        opened = [b.__enter__() for b in buses]
        try:
            handles = [_serve(owner_bus, request_type, real)]
            handles += [_serve(bus, request_type, forged[name]) for name, bus in zip(forgers, opened, strict=True)]
            assert wait_for(lambda: real in _all_replies(asker_bus, request, reply_type, timeout=1.0), timeout=10)
            for _ in range(5):
                replies = _all_replies(asker_bus, request, reply_type)
                assert replies.count(real) == 1, replies
                assert not any(r in forged.values() for r in replies), f"a forged {reply_cls} came through"
                assert asker_bus.query(request, reply_type, timeout_s=2.0) == real
            for h in handles:
                h.undeclare()
        finally:
            for b in buses:
                b.__exit__(None, None, None)


def _forged(msg, k):
    """A copy of ``msg`` that differs in one harmless field (the stamp)."""
    return msg.model_copy(update={"stamp_ns": 10_000 + k})
