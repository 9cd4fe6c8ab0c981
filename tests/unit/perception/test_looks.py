"""The look log: goal pictures matched against every look, the gap to look-alikes, storage."""

import math

import numpy as np
import pytest

from benchmarks.recognition import Rig
from services.perception.config import LookConfig, PerceptionConfig, ViewMemoryConfig
from services.perception.looks import GoalPicture, LookLog, calibrated, gaps
from services.perception.storage import load_looks, save_look, save_look_places
from services.simulator.core import Simulator

CFG = PerceptionConfig()
AISLES_Y = (-0.33, -2.15, -3.93, -5.8)
"""Centres of the aisles between the east racks of warehouse_large (four look-alike corridors)."""


def test_the_gap_is_taken_against_looks_far_away():
    scores = [0.9, 0.85, 0.7, 0.88]
    xy = [(0.0, 0.0), (0.5, 0.0), (5.0, 0.0), (9.0, 0.0)]
    g = gaps(scores, xy, distinct_m=2.0)
    assert g[0] == pytest.approx(0.9 - 0.88) and g[1] == pytest.approx(0.85 - 0.88)
    assert g[2] == pytest.approx(0.7 - 0.9) and g[3] == pytest.approx(0.88 - 0.9)
    assert gaps([0.8], [(0.0, 0.0)], distinct_m=2.0)[0] == pytest.approx(0.05), "alone: against nothing"
    assert calibrated(0.9, 0.2, (-1.0, 1.0, 10.0)) > 0.8 > calibrated(0.9, -0.1, (-1.0, 1.0, 10.0))


def test_looks_are_saved_one_file_each_and_restored_with_their_places(tmp_path):
    log = LookLog(LookConfig(), ViewMemoryConfig(), height_px=48, width_px=256)
    rng = np.random.default_rng(0)
    for step in range(3):
        log.add(step, rng.integers(0, 255, (48, 256), dtype=np.uint8),
                rng.integers(0, 255, (48, 256, 3), dtype=np.uint8), view_id=step)
        save_look(log, step, tmp_path)
    assert log.annotate(1, 7, (1.5, -2.0)) and not log.annotate(9, 7, (0.0, 0.0))
    assert not log.annotate(1, 7, (1.5, -2.0)), "the same place again changes nothing (nothing to save)"
    save_look_places(log, tmp_path)
    back = load_looks(tmp_path, LookConfig(), ViewMemoryConfig(), height_px=48, width_px=256)
    assert len(back) == 3 and back.steps == [0, 1, 2] and back.view_ids == [0, 1, 2]
    assert back.place_ids == [-1, 7, -1] and back.xy[1] == (1.5, -2.0)
    assert np.array_equal(back.lab(2), log.lab(2)) and np.array_equal(back.grey(0), log.grey(0))


@pytest.fixture(scope="module")
def aisles():
    """Looks every 0.8 m along the four aisles between the east racks, and the rig that took them."""
    sim = Simulator.from_world("warehouse_large", seed=0)
    rig = Rig(sim, CFG)
    log = LookLog(CFG.looks, CFG.views, height_px=48, width_px=256)
    rng = np.random.default_rng(3)
    for y in AISLES_Y:
        for x in np.arange(3.0, 6.6, 0.8):
            grey, lab = rig.look(float(x), y, float(rng.uniform(-math.pi, math.pi)))
            log.add(len(log), grey, lab, place_id=len(log), xy=(float(x), y))
    return rig, log


@pytest.mark.timeout(120)
@pytest.mark.parametrize("kind", ["front", "panorama"])
@pytest.mark.parametrize("aisle", [1, 2])
def test_a_goal_is_recognised_among_look_alike_aisles(aisles, kind, aisle):
    rig, log = aisles
    x, y, yaw = 4.5, AISLES_Y[aisle] + 0.1, 0.1  # looking along the aisle, as down every other one
    matches = log.match(rig.pictures(x, y, yaw)[kind], kind=kind)
    best = matches[0]
    bx, by = log.xy[best.index]
    assert math.hypot(bx - x, by - y) <= 1.0, f"best look at ({bx:.2f}, {by:.2f})"
    others = [m for m in matches if abs(log.xy[m.index][1] - y) > 1.0]
    assert others and best.score > max(m.score for m in others), "the right aisle scores above the others"
    assert best.gap > 0 and best.probability > max(m.probability for m in others)


def test_a_picture_of_nowhere_looked_is_not_confidently_anywhere(aisles):
    rig, log = aisles
    picture = rig.pictures(-4.4, 1.1, 2.0)["panorama"]  # the west side of the hall: no look there
    matches = log.match(picture, kind="panorama")
    assert matches and max(m.probability for m in matches) < 0.5


def test_a_fresh_look_compares_the_picture_with_one_look(aisles):
    rig, log = aisles
    picture = rig.pictures(4.5, AISLES_Y[1] + 0.1, 0.1)["front"]
    matches = log.match(picture, kind="front")
    here = log.compare(picture, matches[0].index, kind="front", rivals=matches)
    assert here.score == pytest.approx(matches[0].score) and here.probability == pytest.approx(matches[0].probability)
    assert isinstance(picture, GoalPicture) and not picture.is_panorama


def test_a_partial_log_takes_the_gap_against_the_rival_floor():
    """A log covering a part of the building sees few rivals: the gap is taken against at least the floor.

    Measured on warehouse_mini after two steps: a panorama scored 0.32 at 1.3 m from its spot
    against rivals of 0.12; against them alone the gap was 0.20 and the probability 0.85 (a false
    reach); the calibration was measured on whole-building logs, whose best rival is rarely that low.
    """
    scores, xy = [0.32, 0.12], [(0.0, 0.0), (3.0, 0.0)]
    assert gaps(scores, xy, distinct_m=2.0)[0] == pytest.approx(0.20)
    assert gaps(scores, xy, distinct_m=2.0, rival_floor=0.32)[0] == pytest.approx(0.0)
    assert gaps(scores, xy, distinct_m=2.0, rival_floor=0.1)[0] == pytest.approx(0.20), "a better rival counts"
    assert gaps([0.8], [(0.0, 0.0)], distinct_m=2.0, rival_floor=0.6)[0] == pytest.approx(0.05)
    assert gaps([0.8], [(0.0, 0.0)], distinct_m=2.0, rival_floor=0.78)[0] == pytest.approx(0.02)
    looks = LookConfig()
    p = calibrated(0.32, float(gaps(scores, xy, distinct_m=2.0, rival_floor=looks.panorama_rival_floor)[0]),
                   looks.panorama_calibration)
    assert p < 0.5, "no claim from a weak look of a partial log"
