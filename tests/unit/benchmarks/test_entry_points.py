"""The belief and planner benchmarks time the services' own entry points, not an easier path.

Spies wrap what the services' handlers call (``BeliefHandler.handle``, ``core.step``, the lidar
stages, the checkpoint, ``PlannerHandler.handle``, ``core.decide``) and the benchmarks' ``run`` is
made on a small shipped world: every timed step must have gone through them, with a real scan.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from typing import Any

import pytest

from benchmarks import belief as belief_bench
from benchmarks import planner as planner_bench
from benchmarks.drive import ExploreDrive, bench_world
from schemas.perception import Observation
from services.belief import core as belief_core
from services.belief.adapter import BeliefHandler
from services.planner import adapter as planner_adapter
from services.planner.adapter import PlannerHandler


class Spy:
    """Counts calls of wrapped functions by name and keeps what a check says about their arguments."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.calls: Counter[str] = Counter()
        self.scans: list[int] = []
        self._mp = monkeypatch

    def wrap(self, owner: Any, name: str, check: Callable[..., None] | None = None) -> None:
        inner = getattr(owner, name)

        def spy(*args: Any, **kwargs: Any) -> Any:
            self.calls[name] += 1
            if check is not None:
                check(*args, **kwargs)
            return inner(*args, **kwargs)

        self._mp.setattr(owner, name, spy)


@pytest.fixture
def spy(monkeypatch: pytest.MonkeyPatch) -> Spy:
    s = Spy(monkeypatch)

    def on_observation(handler: BeliefHandler, msg: Any) -> None:
        if isinstance(msg, Observation):
            s.calls["observation"] += 1
            assert msg.scan is not None and msg.scan.beam_count == 360
            s.scans.append(msg.scan.tick)

    def on_planner(handler: PlannerHandler, msg: Any) -> None:
        s.calls["planner_" + type(msg).__name__] += 1

    s.wrap(BeliefHandler, "handle", on_observation)
    s.wrap(BeliefHandler, "checkpoint")
    s.wrap(PlannerHandler, "handle", on_planner)
    s.wrap(belief_core, "step")
    s.wrap(belief_core, "integrate_observation")
    s.wrap(belief_core, "link_frontiers")
    s.wrap(belief_core, "estimate_novelty")
    s.wrap(planner_adapter, "decide")
    return s


@pytest.mark.timeout(300)
def test_drive_steps_go_through_the_service_handlers(spy: Spy) -> None:
    drive = ExploreDrive(bench_world("warehouse_mini"), seed=1)
    for _ in range(6):
        drive.step()
    steps = len(drive.steps)
    assert spy.calls["observation"] == steps
    assert spy.calls["step"] == steps and spy.calls["checkpoint"] == steps
    assert spy.calls["integrate_observation"] >= steps - 1  # every localised step integrates the sweep
    assert spy.calls["link_frontiers"] >= steps - 1 and spy.calls["estimate_novelty"] >= steps - 1
    assert spy.calls["planner_MapUpdate"] == steps and spy.calls["planner_BeliefState"] == steps
    assert spy.calls["decide"] == steps
    assert len(set(spy.scans)) == steps, "one fresh scan per observation"
    assert any(f.name.startswith("journal-") for f in drive.checkpoint_dir.iterdir())  # type: ignore[union-attr]


@pytest.mark.timeout(300)
def test_belief_benchmark_times_the_handler(spy: Spy) -> None:
    result = belief_bench.run("warehouse_mini", [20], window=3, seed=1, max_steps=200)
    assert result["step_ms_p50_at_20"] is not None and result["checkpoint_ms_p50_at_20"] is not None
    assert result["rss_mb_at_20"] > 0
    assert spy.calls["observation"] == result["steps"] and spy.calls["step"] == result["steps"]
    assert spy.calls["checkpoint"] == result["steps"]


@pytest.mark.timeout(300)
def test_planner_benchmark_times_every_mode_through_the_handler(spy: Spy) -> None:
    result = planner_bench.run("warehouse_mini", [20], window=3, seed=1, max_steps=200)
    for mode in planner_bench.MODES:
        assert result[f"{mode}_ms_p50_at_20"] is not None
    # the exploration's planner and three more, each a MapUpdate then a BeliefState per timed step
    assert spy.calls["planner_BeliefState"] == result["steps"] + 3 * 3
    assert spy.calls["decide"] == spy.calls["planner_BeliefState"]
