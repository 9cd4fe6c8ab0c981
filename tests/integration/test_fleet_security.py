"""Access control per robot: a robot's services may publish, serve and declare tokens only under their own robot id.

A real router with the secure profile's access-control list for two robots on one router (``r1``
and ``r2``); each user's session is opened once with its own robot id and once with the other's
(what a compromised or misconfigured service of robot A would do to speak for robot B).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from runtime.bus import ZenohBus
from runtime.router import Router
from runtime.security import OPERATOR, make_credentials, read_credentials, router_security_config
from runtime.zconfig import ZenohSettings
from schemas.belief import MapSnapshot, MapSnapshotRequest
from schemas.motion import Twist
from schemas.planner import MoveTo
from schemas.simulator import Odometry
from tests.conftest import REPO
from tests.contract.examples import EXAMPLES
from tests.integration.test_security import _all_replies, _forged, _serve, collect, wait_for

pytestmark = [pytest.mark.integration, pytest.mark.timeout(60)]
USERS = {"planner": ("r1", "planner"), "belief": ("r1", "belief"), "motion": ("r1", "motion"),
         "planner_r2": ("r2", "planner"), "belief_r2": ("r2", "belief"), "motion_r2": ("r2", "motion")}
"""User -> (its robot, its service's name on the bus)."""


@pytest.fixture
def fleet_router(tmp_path):
    creds = make_credentials(list(USERS), tmp_path / "secrets")
    extra = router_security_config("r1", list(USERS), creds, robot_of={u: r for u, (r, _) in USERS.items()},
                                   service_of={u: s for u, (_, s) in USERS.items()})
    with Router(["tcp/127.0.0.1:0"], extra=extra) as router:
        yield router, creds


def open_as(router, creds, user, robot_id):
    settings = ZenohSettings(mode="client", connect=[router.endpoint], user=user, password=creds.password(user),
                             connect_timeout_ms=0)
    return ZenohBus.open(settings, robot_id=robot_id)


def test_a_robots_planner_publishes_goals_under_its_own_robot_id_only(fleet_router):
    router, creds = fleet_router
    with open_as(router, creds, OPERATOR, "r1") as watch1, open_as(router, creds, OPERATOR, "r2") as watch2, \
            open_as(router, creds, "planner", "r1") as a_own, open_as(router, creds, "planner", "r2") as a_as_b, \
            open_as(router, creds, "planner_r2", "r2") as b_own, open_as(router, creds, "planner_r2", "r1") as b_as_a:
        goals1, s1 = collect(watch1, MoveTo)
        goals2, s2 = collect(watch2, MoveTo)
        real = EXAMPLES[MoveTo]

        def publish_round():
            a_own.publish(real.model_copy(update={"goal_id": 1}))
            a_as_b.publish(real.model_copy(update={"goal_id": 666}))  # robot A's planner speaking for B: dropped
            b_own.publish(real.model_copy(update={"goal_id": 2}))
            b_as_a.publish(real.model_copy(update={"goal_id": 777}))  # and B's for A
            return bool(goals1) and bool(goals2)

        assert wait_for(publish_round, timeout=10)
        time.sleep(0.3)
        assert {g.goal_id for g in goals1} == {1}
        assert {g.goal_id for g in goals2} == {2}
        s1.undeclare()
        s2.undeclare()


def test_a_robots_services_read_the_other_robots_keys(fleet_router):
    """Reading is not restricted by robot (a fleet's planners see each other); truth stays the operator's."""
    router, creds = fleet_router
    with open_as(router, creds, "planner_r2", "r1") as b_reads_a, open_as(router, creds, "planner", "r1") as a:
        goals, sub = collect(b_reads_a, MoveTo)
        assert wait_for(lambda: a.publish(EXAMPLES[MoveTo]) or bool(goals), timeout=10)
        sub.undeclare()


def test_a_robots_belief_serves_its_own_robots_snapshot_only(fleet_router):
    router, creds = fleet_router
    real = EXAMPLES[MapSnapshot]
    forged = _forged(real, 1)
    with open_as(router, creds, "belief_r2", "r2") as b_belief, open_as(router, creds, "belief", "r2") as a_as_b, \
            open_as(router, creds, "belief", "r1") as a_belief, open_as(router, creds, "planner_r2", "r2") as b_asks, \
            open_as(router, creds, "planner", "r1") as a_asks:
        handles = [_serve(b_belief, MapSnapshotRequest, real), _serve(a_as_b, MapSnapshotRequest, forged),
                   _serve(a_belief, MapSnapshotRequest, forged.model_copy(update={"stamp_ns": 42}))]
        request = EXAMPLES[MapSnapshotRequest]
        assert wait_for(lambda: real in _all_replies(b_asks, request, MapSnapshot, timeout=1.0), timeout=10)
        for _ in range(3):
            replies = _all_replies(b_asks, request, MapSnapshot)
            assert replies.count(real) == 1 and forged not in replies, replies
        own = _all_replies(a_asks, request, MapSnapshot)
        assert [r.stamp_ns for r in own if isinstance(r, MapSnapshot)] == [42], "A's belief serves A's snapshot"
        for h in handles:
            h.undeclare()


def test_a_robots_service_declares_its_token_under_its_own_robot_id_only(fleet_router):
    router, creds = fleet_router
    with open_as(router, creds, OPERATOR, "r1") as watch1, open_as(router, creds, OPERATOR, "r2") as watch2, \
            open_as(router, creds, "motion", "r1") as a_own, open_as(router, creds, "motion", "r2") as a_as_b:
        own = a_own.declare_alive("motion")
        fake = a_as_b.declare_alive("motion")
        assert wait_for(lambda: "motion" in watch1.alive_services())
        time.sleep(0.3)
        assert "motion" not in watch2.alive_services(), "robot A's motion declared itself alive as robot B's"
        own.undeclare()
        fake.undeclare()


def test_a_supervised_composition_of_two_robots_gives_each_service_its_robot(tmp_path):
    """``robot_id`` on a service entry: its argv and its access control follow, end to end through the router."""
    state = tmp_path / "state"
    compose = tmp_path / "two.toml"
    compose.write_text((REPO / "tests" / "integration" / "echo_secure.toml").read_text().replace(
        'name = "echo-secure"', 'name = "two-robots"').replace("tls = true", "tls = false") + """
[services.echo_r2]
module = "tests.integration.echo_service"
robot_id = "r2"
bus_name = "echo"
publishes = ["sim"]
[services.echo_r2.params]
gain = 5.0
""")
    up = subprocess.Popen([sys.executable, "-m", "cli.main", "up", str(compose)], cwd=REPO,
                          env={**os.environ, "COGMAP_STATE_DIR": str(state)},
                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        assert wait_for(lambda: (state / "two-robots.json").exists(), timeout=15)
        comp = json.loads((state / "two-robots.json").read_text())
        creds = read_credentials(__import__("pathlib").Path(comp["users_file"]))
        settings = ZenohSettings(mode="client", connect=[comp["endpoint"]], user=OPERATOR,
                                 password=creds.password(OPERATOR))
        with ZenohBus.open(settings, robot_id="tb3") as one, ZenohBus.open(settings, robot_id="r2") as two:
            assert wait_for(lambda: "echo" in one.alive_services() and "echo" in two.alive_services(), timeout=20)
            odoms1, s1 = collect(one, Odometry)
            odoms2, s2 = collect(two, Odometry)

            def echoed():
                one.publish(Twist(tick=1, v_mps=0.1, w_radps=0.0))
                two.publish(Twist(tick=1, v_mps=0.1, w_radps=0.0))
                time.sleep(0.05)
                return bool(odoms1) and bool(odoms2)

            assert wait_for(echoed, timeout=10)
            assert {round(o.odom_x_m, 6) for o in odoms1} == {0.2}  # gain 2: tb3's echo answers tb3
            assert {round(o.odom_x_m, 6) for o in odoms2} == {0.5}  # gain 5: r2's echo answers r2
            s1.undeclare()
            s2.undeclare()
    finally:
        up.send_signal(signal.SIGINT)
        up.wait(10)
