"""The live view's model, bus feed and HTTP server, without a browser (that is tests/integration/test_view.py)."""

import base64
import http.client
import json
import socket
import threading
import time

import numpy as np
import pytest

from cli.view import main as view_main
from evaluation import viewmodel
from evaluation.view import BusFeed, ViewServer
from evaluation.viewmodel import ViewModel, world_part
from schemas.base import Pose2D
from schemas.belief import (
    BeliefState,
    EdgeInfo,
    MapSnapshot,
    MapSnapshotRequest,
    MapUpdate,
    OccupancyGrid,
    PlaceInfo,
)
from schemas.planner import CandidateTerms, Decision, PlannerMode
from schemas.simulator import TruthState
from tests.fakes import FakeBus
from worlds.maps import load_world


def place(i, x=0.0, y=0.0, visited=True):
    return PlaceInfo(place_id=i, x_m=x, y_m=y, visited=visited, view_id=i if visited else -1)


def edge(a, b, p, action=0):
    return EdgeInfo(from_place_id=a, action=action, to_place_id=b, probability=p, count=1.0)


def update(seq, places=(), edges=()):
    return MapUpdate(seq=seq, places=list(places), edges=list(edges), action_count=13)


def snapshot(seq, places=(), edges=()):
    return MapSnapshot(seq=seq, places=list(places), edges=list(edges), action_count=13, influence_radius_m=0.5,
                       step_m=0.65)


def truth(tick, x=0.0, y=0.0, start=(0.0, 0.0, 0.0), coverage=0.1):
    return TruthState(tick=tick, sim_time_s=tick * 0.1, true_x_m=x, true_y_m=y, true_yaw_rad=0.0, distance_m=0.0,
                      covered_m2=1.0, coverage_fraction=coverage, free_area_m2=10.0, contacts=0,
                      start_x_m=start[0], start_y_m=start[1], start_yaw_rad=start[2])


def belief(step, x=0.0, y=0.0, map_seq=1):
    return BeliefState(seq=step, step=step, map_seq=map_seq, current_place_id=0, confidence=0.9, entropy_nats=0.1,
                       believed=Pose2D(x_m=x, y_m=y, yaw_rad=0.0), localised=True, place_count=1, view_count=1)


def decision(step, values=(0.5, 2.0, 1.0)):
    cands = [CandidateTerms(action=i, target_place_id=i, info_gain=v, utility=0.0, collision_cost=0.1, visits=3,
                            value=v, probability=0.9) for i, v in enumerate(values)]
    return Decision(step=step, mode=PlannerMode.EXPLORE, action=1, target_place_id=1, goal_id=step,
                    candidates=cands, latency_ms=2.0, reason="novelty 3.0 m2")


# --- the model -------------------------------------------------------------------------------

def test_deltas_build_the_graph_and_rows_replace_their_distribution():
    m = ViewModel()
    assert not m.on_message(update(1, [place(0), place(1, 0.65)], [edge(0, 1, 0.8), edge(0, -1, 0.2)]))
    assert not m.on_message(update(2, [place(2, 1.3, visited=False)], [edge(1, 2, 0.6)]))
    part = m.part("map")
    assert part["seq"] == 2
    assert sorted(p[0] for p in part["places"]) == [0, 1, 2]
    assert part["edges"] == [[0, 1, 0.8], [1, 2, 0.6]]  # BLOCKED is not drawn
    m.on_message(update(3, [], [edge(0, 1, 0.01), edge(0, -1, 0.99)]))  # the row (0, 0) is now blocked
    assert m.part("map")["edges"] == [[1, 2, 0.6]]


def test_a_missed_delta_asks_for_a_snapshot_which_replaces_the_map():
    m = ViewModel()
    m.on_message(update(1, [place(0)]))
    assert m.on_message(update(3, [place(5)]))  # seq 2 was missed
    assert m.on_message(belief(3, map_seq=4))  # the belief is ahead of what we hold
    m.on_message(snapshot(4, [place(0), place(1), place(2)]))
    assert sorted(p[0] for p in m.part("map")["places"]) == [0, 1, 2]
    assert not m.on_message(update(4, [place(9)]))  # older than the snapshot: ignored
    assert not m.on_message(update(5, [place(3)]))
    assert sorted(p[0] for p in m.part("map")["places"]) == [0, 1, 2, 3]


def test_a_belief_that_starts_afresh_clears_the_map():
    m = ViewModel()
    m.on_message(snapshot(40, [place(0), place(1), place(2)]))
    assert not m.on_message(update(1, [place(0)]))
    assert [p[0] for p in m.part("map")["places"]] == [0]


def test_trails_grow_by_distance_and_restart_with_a_new_run():
    m = ViewModel(trail_step_m=0.05)
    for i in range(10):
        m.on_message(truth(i, x=0.01 * i))  # 9 cm in all: points at 0 and 5 cm
    assert m.trails(0, 0)["true"] == [(0.0, 0.0), (0.05, 0.0)]
    assert m.trails(1, 0)["true"] == [(0.05, 0.0)]
    m.on_message(belief(1, x=0.2))
    assert m.trails(0, 0)["believed"] == [(0.2, 0.0)]
    pose = m.part("pose")
    assert pose["truth"]["pose"] == [0.09, 0.0, 0.0] and pose["belief"]["pose"] == [0.2, 0.0, 0.0]
    m.on_message(truth(3, start=(1.0, 2.0, 0.5)))  # another start pose: another run
    assert m.trail_lengths() == (1, 1, 0)
    assert m.part("pose")["truth"]["start"] == [1.0, 2.0, 0.5]


def test_decisions_keep_the_last_few_with_their_best_candidates_first():
    m = ViewModel(decisions_kept=3, candidates_kept=2)
    for step in range(5):
        m.on_message(decision(step))
    rows = m.part("decisions")["decisions"]
    assert [d["step"] for d in rows] == [2, 3, 4]
    assert [c["value"] for c in rows[-1]["candidates"]] == [2.0, 1.0]
    assert rows[-1]["reason"] == "novelty 3.0 m2" and rows[-1]["mode"] == "explore"


def test_versions_change_only_for_what_changed():
    m = ViewModel()
    before = dict(m.versions)
    m.on_message(truth(1))
    assert {k for k in m.versions if m.versions[k] != before[k]} == {"pose"}
    m.on_message(OccupancyGrid(step=5, origin_x_m=-1.0, origin_y_m=-1.0, cell_m=0.2, width_cells=2, height_cells=1,
                               data=bytes([255, 100])))
    grid = m.part("grid")
    assert base64.b64decode(grid["data"]) == bytes([255, 100]) and grid["width"] == 2


def test_the_world_map_is_sent_as_one_byte_per_cell_and_reduced_when_large(monkeypatch):
    world = load_world("warehouse_mini")
    full = world_part(world)
    cells = np.frombuffer(base64.b64decode(full["data"]), np.uint8).reshape(full["height"], full["width"])
    assert cells.shape == world.shape and np.array_equal(cells == 1, world.solid)
    monkeypatch.setattr(viewmodel, "MAX_WORLD_PX", 50)
    small = world_part(world)
    assert max(small["width"], small["height"]) <= 50
    assert small["cell_m"] == pytest.approx(world.resolution_m * 3)
    # the reduced map covers the same top edge and keeps every solid cell
    top = small["origin"][1] + small["height"] * small["cell_m"]
    assert top == pytest.approx(world.extent[3])
    reduced = np.frombuffer(base64.b64decode(small["data"]), np.uint8).reshape(small["height"], small["width"])
    rows, cols = np.nonzero(world.solid)
    assert (reduced[rows // 3, cols // 3] == 1).all()


# --- the feed --------------------------------------------------------------------------------

def wait_for(predicate, timeout_s=5.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return False


def test_the_feed_asks_for_the_map_at_start_and_after_a_gap():
    bus = FakeBus()
    asked = []
    bus.replies[MapSnapshotRequest] = lambda req: (asked.append(req), snapshot(7 + 3 * (len(asked) - 1),
                                                                              [place(i) for i in range(len(asked))]))[1]
    model = ViewModel()
    feed = BusFeed(bus, model, retry_s=0.0)
    try:
        assert wait_for(lambda: model.map_seq == 7)
        bus.inject(update(8, [place(1)]))
        assert wait_for(lambda: model.map_seq == 8)
        assert len(asked) == 1
        bus.inject(update(10, [place(3)]))  # 9 missed: the feed asks again
        assert wait_for(lambda: len(asked) == 2 and model.map_seq == 10)
        bus.inject(truth(4, x=1.0))
        assert wait_for(lambda: model.part("pose")["truth"] is not None)
    finally:
        feed.close()
    assert not feed._worker.is_alive()


# --- the server ------------------------------------------------------------------------------

@pytest.fixture
def served():
    model = ViewModel(load_world("warehouse_mini"))
    server = ViewServer(model, port=0, robot_id="tb3").start()
    try:
        yield model, server
    finally:
        server.close()


def get(server, path):
    host, port = server.url.split("//")[1].strip("/").split(":")
    conn = http.client.HTTPConnection(host, int(port), timeout=5)
    conn.request("GET", path)
    return conn, conn.getresponse()


def test_the_server_listens_on_loopback_only_and_serves_the_page(served):
    model, server = served
    assert server.url.startswith("http://127.0.0.1:")
    conn, resp = get(server, "/")
    body = resp.read().decode()
    conn.close()
    assert resp.status == 200 and "<canvas" in body and "EventSource" in body
    conn, resp = get(server, "/nothing")
    resp.read()
    conn.close()
    assert resp.status == 404


def test_state_json_holds_every_part(served):
    model, server = served
    model.on_message(update(1, [place(0), place(1, 0.65)], [edge(0, 1, 0.9)]))
    model.on_message(truth(2, x=0.3))
    conn, resp = get(server, "/state.json")
    state = json.loads(resp.read())
    conn.close()
    assert state["world"]["name"] == "warehouse_mini"
    assert len(state["map"]["places"]) == 2 and state["map"]["edges"] == [[0, 1, 0.9]]
    assert state["pose"]["truth"]["pose"][0] == 0.3
    assert state["grid"] is None and state["decisions"] == {"decisions": []}


def read_events(resp, names, timeout_s=5.0):
    """Read server-sent events until every name in ``names`` was seen; returns {name: last data}."""
    seen = {}
    name = None
    deadline = time.monotonic() + timeout_s
    while not set(names) <= set(seen) and time.monotonic() < deadline:
        line = resp.fp.readline().decode().rstrip("\n")
        if line.startswith("event: "):
            name = line[7:]
        elif line.startswith("data: ") and name:
            seen[name] = json.loads(line[6:])
    return seen


def test_events_stream_what_changed_with_trails_as_increments(served):
    model, server = served
    model.on_message(update(1, [place(0)]))
    for i in range(3):
        model.on_message(truth(i, x=0.1 * i))
    conn, resp = get(server, "/events")
    assert resp.status == 200 and resp.getheader("Content-Type") == "text/event-stream"
    first = read_events(resp, ["hello", "world", "map", "pose"])
    assert first["hello"]["robot_id"] == "tb3"
    assert first["map"]["places"][0][0] == 0
    assert first["pose"]["trails"]["true_from"] == 0 and len(first["pose"]["trails"]["true"]) == 3
    model.on_message(truth(3, x=0.5))
    later = read_events(resp, ["pose"])
    assert later["pose"]["trails"]["true_from"] == 3 and later["pose"]["trails"]["true"] == [[0.5, 0.0]]
    conn.close()


def test_closing_the_server_ends_open_streams(served):
    model, server = served
    conn, resp = get(server, "/events")
    read_events(resp, ["hello"])
    closed = threading.Event()

    def drain():
        while resp.fp.readline():
            pass
        closed.set()

    threading.Thread(target=drain, daemon=True).start()
    server.close()
    assert closed.wait(5), "the event stream did not end"
    conn.close()


# --- the command -----------------------------------------------------------------------------

def test_a_port_in_use_is_one_clear_line(monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("COGMAP_STATE_DIR", str(tmp_path))
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        code = view_main(["--port", str(taken.getsockname()[1]), "--connect", "tcp/127.0.0.1:9"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "cannot serve on 127.0.0.1:" in err


def test_an_unknown_world_is_one_clear_line(capsys):
    assert view_main(["--world", "atlantis"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("cogmap view: unknown world 'atlantis'") and err.count("\n") == 1


def test_a_page_reaching_the_view_under_another_host_name_is_refused(served):
    """A site that rebinds its own name to 127.0.0.1 must not read the run (DNS rebinding)."""
    _model, server = served
    port = int(server.url.rsplit(":", 1)[1].strip("/"))
    for host, status in (("evil.example:80", 403), (f"localhost:{port}", 200), ("[::1]:9000", 200)):
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
        conn.putrequest("GET", "/state.json", skip_host=True)
        conn.putheader("Host", host)
        conn.endheaders()
        resp = conn.getresponse()
        resp.read()
        conn.close()
        assert resp.status == status, host
