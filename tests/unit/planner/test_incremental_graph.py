"""The confident graph kept from map deltas equals the one rebuilt from every row, at every step of a real run."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.drive import ExploreDrive, bench_world
from schemas.base import Message
from schemas.belief import MapUpdate
from services.planner import goal_field
from services.planner.graph import PlaceGraph
from tests.unit.planner import legacy

KEYS = [(0.05, None), (0.05, 4.0), (0.3, None), (1e-4, None)]


def assert_same(a: goal_field.ConfidentGraph, b: goal_field.ConfidentGraph) -> None:
    assert a.matrix.shape == b.matrix.shape
    for name in ("indptr", "indices", "data"):
        np.testing.assert_array_equal(getattr(a.matrix, name), getattr(b.matrix, name), err_msg=name)
    for name in ("source", "target", "cost"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@pytest.fixture(scope="module")
def updates() -> list[MapUpdate]:
    kept: list[Message] = []
    drive = ExploreDrive(bench_world("warehouse_small"), seed=2, on_messages=kept.extend)
    while len(drive.steps) < 24 and not drive.done:
        drive.step()
    return [m for m in kept if isinstance(m, MapUpdate)]


@pytest.mark.timeout(600)
def test_confident_rows_follow_the_deltas(updates: list[MapUpdate]) -> None:
    graph = PlaceGraph(updates[0].action_count)
    for k, update in enumerate(updates):
        graph.apply_update(update)
        keys = KEYS if k % 3 else KEYS[:2]  # some caches skip steps: they catch up over several deltas
        for min_p, risk in keys:
            assert_same(goal_field.confident_graph(graph, min_probability=min_p, risk_steps=risk),
                        legacy.confident_graph(graph, min_probability=min_p, risk_steps=risk))


def test_a_cache_too_far_behind_is_rebuilt(updates: list[MapUpdate]) -> None:
    graph = PlaceGraph(updates[0].action_count)
    graph.apply_update(updates[0])
    goal_field.confident_graph(graph, min_probability=0.05)
    for update in updates[1:]:
        graph.apply_update(update)
    assert graph.changed_sources(1) is None or len(updates) <= 64
    assert_same(goal_field.confident_graph(graph, min_probability=0.05),
                legacy.confident_graph(graph, min_probability=0.05))
