import threading
import time

import numpy as np
import pytest

from runtime.service import run_service
from schemas.belief import BeliefState, MapSnapshot, MapSnapshotRequest, MapUpdate
from schemas.errors import ServiceFailure
from schemas.mission import Mission, MissionKind
from services.belief import checkpoint
from services.belief.adapter import SPEC, BeliefHandler, build
from services.belief.config import BeliefServiceConfig
from tests.fakes import FakeBus
from tests.unit.belief.synth import World, drive_to_place, target_of


def run_steps(handler, world, count):
    out = [handler.handle(world.observe())] if handler.belief.observations == 0 else []
    for k in range(count):
        b = handler.belief
        t = target_of(b, k % 4 * 3)
        if t < 0:
            t = target_of(b, 0)
        out.append(handler.handle(drive_to_place(world, b, t)))
    return out


def test_handle_publishes_a_map_delta_then_the_belief_state():
    h = BeliefHandler(BeliefServiceConfig())
    outs = run_steps(h, World(), 3)
    for seq, msgs in enumerate(outs, start=1):
        update, state = msgs
        assert isinstance(update, MapUpdate) and isinstance(state, BeliefState)
        assert update.seq == seq and state.map_seq == seq and update.action_count == 13
    first = outs[0][0]
    assert first.places and first.edges
    edges = {}
    for e in first.edges:
        edges.setdefault((e.from_place_id, e.action), []).append(e.probability)
    assert all(abs(sum(p) - 1) < 1e-9 for p in edges.values())


def test_snapshot_replays_the_deltas():
    h = BeliefHandler(BeliefServiceConfig())
    outs = run_steps(h, World(), 5)
    places, rows = {}, {}
    for update, _state in outs:
        places.update({p.place_id: p for p in update.places})
        changed = {(e.from_place_id, e.action) for e in update.edges}
        for key in changed:
            rows[key] = sorted((e.to_place_id, e.probability) for e in update.edges
                               if (e.from_place_id, e.action) == key)
    snap = h.serve(MapSnapshotRequest())
    assert isinstance(snap, MapSnapshot) and snap.seq == outs[-1][0].seq
    assert {p.place_id: p for p in snap.places} == places
    snap_rows = {}
    for e in snap.edges:
        snap_rows.setdefault((e.from_place_id, e.action), []).append((e.to_place_id, e.probability))
    assert {k: sorted(v) for k, v in snap_rows.items()} == {k: v for k, v in rows.items() if v}


def test_repeated_observation_is_ignored_but_a_mission_allows_a_new_count():
    h = BeliefHandler(BeliefServiceConfig())
    world = World()
    obs = world.observe()
    assert h.handle(obs)
    assert h.handle(obs) == []
    h.handle(Mission(mission_id=1, kind=MissionKind.EXPLORE))
    assert h.handle(obs) == [], "the same observation delivered again after a mission is still a repeat"
    restarted = obs.model_copy(update={"tick": obs.tick + 1})  # perception counting again from the same step
    assert len(h.handle(restarted)) == 2
    h.handle(Mission(mission_id=1, kind=MissionKind.EXPLORE))  # the same mission again: nothing new
    assert h.handle(restarted.model_copy(update={"tick": obs.tick + 2})) == []


def test_killed_adapter_resumes_with_the_same_map(tmp_path):
    cfg = BeliefServiceConfig(checkpoint_dir=str(tmp_path))
    world = World()
    a = BeliefHandler(cfg)
    run_steps(a, world, 4)
    assert checkpoint.journal_path(tmp_path, 0).exists()
    assert not list(tmp_path.glob(".*"))  # no temporary file left behind
    b = BeliefHandler(cfg)  # "killed": a new instance from the same directory
    assert b.map_seq == a.map_seq and b.state_seq == a.state_seq
    assert b.serve(MapSnapshotRequest()) == a.serve(MapSnapshotRequest())
    np.testing.assert_array_equal(b.belief.q_ids, a.belief.q_ids)
    obs = drive_to_place(world, a.belief, target_of(a.belief, 0))
    assert a.handle(obs) == b.handle(obs)


@pytest.mark.parametrize("content", [b"not a zip", b"", b"PK\x03\x04truncated"])
def test_damaged_checkpoint_stops_the_service_with_one_line(tmp_path, content):
    """Before: an empty map was started over the damaged file (or the service crash-looped on a truncated one)."""
    (tmp_path / checkpoint.LEGACY_FILE).write_bytes(content)
    with pytest.raises(ServiceFailure, match="cannot be read") as info:
        BeliefHandler(BeliefServiceConfig(checkpoint_dir=str(tmp_path)))
    assert "\n" not in str(info.value)
    assert (tmp_path / checkpoint.LEGACY_FILE).read_bytes() == content, "the damaged file is left as it was"


def test_runs_under_run_service_with_a_fake_bus():
    bus = FakeBus()
    spec, handler = build(BeliefServiceConfig(), bus)
    assert spec is SPEC
    stop, ready = threading.Event(), threading.Event()
    t = threading.Thread(target=run_service, args=(bus, spec, handler),
                         kwargs={"stop": stop, "ready": ready.set, "health_period_s": 0.05})
    t.start()
    assert ready.wait(5)
    world = World()
    bus.inject(world.observe())
    deadline = time.monotonic() + 5
    while not bus.of_type(BeliefState) and time.monotonic() < deadline:
        time.sleep(0.01)
    reply = bus.ask(MapSnapshotRequest())
    while reply.message is None and time.monotonic() < deadline:
        time.sleep(0.01)
    stop.set()
    t.join(5)
    state = bus.of_type(BeliefState)[0]
    assert state.current_place_id == 0 and state.localised
    assert isinstance(reply.message, MapSnapshot) and reply.message.places
    assert [type(m) for m in bus.published if isinstance(m, (MapUpdate, BeliefState))] == [MapUpdate, BeliefState]


def _observation_with_scan(step: int = 0):
    from schemas.base import Pose2D
    from schemas.perception import Observation
    from services.perception.config import SectorConfig
    from services.perception.sectors import scan_sector_distances
    from services.simulator.core import Simulator

    sim = Simulator.from_world("warehouse_mini", seed=1)
    scan = sim.scan_message()
    x, y, yaw = sim.odom_pose
    sectors = scan_sector_distances(scan, odom_yaw_rad=yaw, config=SectorConfig())
    return Observation(step=step, view_id=0, match_score=1.0, is_new_view=True, view_count=1,
                       sector_free_m=[float(d) for d in sectors], odom=Pose2D(x_m=x, y_m=y, yaw_rad=yaw),
                       tick=sim.tick, scan=scan)


def test_the_occupancy_grid_is_served_and_published_throttled():
    from schemas.belief import GridRequest, OccupancyGrid

    h = BeliefHandler(BeliefServiceConfig(grid_publish_every=5))
    first = h.handle(_observation_with_scan())
    grids = [m for m in first if isinstance(m, OccupancyGrid)]
    assert len(grids) == 1
    grid = h.serve(GridRequest())
    assert isinstance(grid, OccupancyGrid) and grid == grids[0]
    cells = np.frombuffer(grid.data, dtype=np.int8).reshape(grid.height_cells, grid.width_cells)
    assert (cells == 0).sum() * grid.cell_m**2 > 5.0   # the mini warehouse's free space around the start
    assert (cells == 100).any() and (cells == -1).any()
    quiet = BeliefHandler(BeliefServiceConfig(grid_publish_every=0)).handle(_observation_with_scan())
    assert not [m for m in quiet if isinstance(m, OccupancyGrid)]


def test_the_occupancy_grid_is_the_seen_window_of_the_grid_cell_for_cell():
    """The int8 cells over the derived seen box equal the nested ``np.where`` over the seen rows and columns."""
    import dataclasses

    from services.belief import core, messages
    from tests.unit.belief.recorded import recorded

    config = BeliefServiceConfig()
    belief = core.initial_belief(config)
    for obs in recorded(12, "warehouse_small"):
        belief, _ = core.step(belief, obs, config)
        grid = belief.grid
        assert grid is not None
        rows, cols = np.flatnonzero(grid.seen.any(axis=1)), np.flatnonzero(grid.seen.any(axis=0))
        r0, r1, c0, c1 = int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1
        want = np.where(grid.seen[r0:r1, c0:c1], np.where(grid.occ[r0:r1, c0:c1] > 0, 100, 0), -1).astype(np.int8)
        for b in (belief, dataclasses.replace(belief, derived=None)):
            got = messages.occupancy_grid(b)
            assert got is not None and got.data == want.tobytes()
            assert (got.height_cells, got.width_cells) == want.shape
            assert got.origin_x_m == grid.origin_x_m + c0 * grid.cell_m
            assert got.origin_y_m == grid.origin_y_m + r0 * grid.cell_m
