"""The chaos benchmark's loss accounting can see a loss (issue 13 and issue 17, finding 8).

Before: ``places_lost`` compared counts and ``views_lost`` read a running maximum, so a wiped map
that grew again, or a perception that restarted empty and learned new views, read "0 lost"; and the
kills landed after the exploration was complete (``missions_after_complete: 28``).
"""

from __future__ import annotations

from types import SimpleNamespace

from evaluation.chaos import Chaos, Identity, losses
from schemas.belief import MapSnapshot, PlaceInfo
from schemas.perception import ViewDigest, ViewDigests


def snapshot(poses: dict[int, tuple[float, float]]) -> MapSnapshot:
    return MapSnapshot(seq=1, places=[PlaceInfo(place_id=i, x_m=x, y_m=y, visited=True, view_id=-1)
                                      for i, (x, y) in poses.items()], edges=[], action_count=13,
                       influence_radius_m=0.5, step_m=0.65)


def digests(views: dict[int, str]) -> ViewDigests:
    return ViewDigests(views=[ViewDigest(view_id=i, sha256=d) for i, d in views.items()])


BEFORE = Identity.of(snapshot({0: (0.0, 0.0), 1: (0.65, 0.0), 2: (1.3, 0.0)}),
                     digests({0: "a" * 64, 1: "b" * 64}))


def test_nothing_lost_when_everything_is_there_and_more():
    after = Identity.of(snapshot({0: (0.0, 0.0), 1: (0.65, 0.0), 2: (1.3, 0.0), 3: (2.0, 0.0)}),
                        digests({0: "a" * 64, 1: "b" * 64, 2: "c" * 64}))
    assert losses(BEFORE, after) == {"places_lost": 0, "places_moved": 0, "views_lost": 0, "views_changed": 0}


def test_a_wiped_map_that_grew_again_is_a_loss():
    """Same count of places (a count comparison said 0), but the ids now hold other poses."""
    regrown = Identity.of(snapshot({0: (5.0, 5.0), 1: (5.65, 5.0), 2: (6.3, 5.0)}), digests({0: "a" * 64,
                                                                                              1: "b" * 64}))
    assert len(regrown.places) == len(BEFORE.places)
    assert losses(BEFORE, regrown)["places_moved"] == 3


def test_a_perception_that_restarted_empty_is_a_loss():
    """It learned two new views since: the running maximum of view_count never went down."""
    relearned = Identity.of(snapshot({0: (0.0, 0.0), 1: (0.65, 0.0), 2: (1.3, 0.0)}),
                            digests({0: "e" * 64, 1: "f" * 64}))
    assert losses(BEFORE, relearned) == {"places_lost": 0, "places_moved": 0, "views_lost": 0, "views_changed": 2}
    emptied = Identity.of(snapshot({0: (0.0, 0.0)}), digests({}))
    assert losses(BEFORE, emptied) == {"places_lost": 2, "places_moved": 0, "views_lost": 2, "views_changed": 0}


def test_kills_are_spread_over_the_run_and_never_after_it_is_complete():
    chaos = Chaos(every=5, first=3)
    assert [chaos.due_step(k) for k in range(6)] == [3, 8, 13, 18, 23, 28]
    harness = SimpleNamespace(done_reason="complete", record=SimpleNamespace(steps=30))
    supervisor = SimpleNamespace(children={}, router=None)
    chaos(harness, supervisor)  # the run is complete: no kill is made, and the run is not prolonged
    assert chaos.kills == [] and harness.done_reason == "complete"
    report = chaos.report()
    assert report["killed_before_complete"] == 0 and not report["all_recovered"]
