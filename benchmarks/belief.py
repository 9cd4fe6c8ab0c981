"""Benchmark of one belief step (inference, learning, expansion) on synthetic maps of 100 to 10,000 places.

Prints one JSON object: ``update_ms_p50_at_<N>`` (median wall time of ``core.step``, milliseconds)
for N = 100, 1,000 and 10,000 places. The maps are square lattices of visited places 0.65 m apart
with learned rows to their neighbours and one view per place; every timed step is a move from the
place in the middle to a neighbour (a full step: localised, learning and expansion), with 2 m of
free space in every sector.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from collections.abc import Sequence

import numpy as np

from schemas.base import Pose2D
from schemas.geometry import sector_of
from schemas.motion import MoveResult, MoveStatus
from schemas.perception import Observation
from schemas.robot import RobotBody
from services.belief import core
from services.belief.config import BeliefConfig
from services.belief.graph import MapEditor, PlaceMap

SPACING_M = RobotBody().step_m


def lattice_belief(places: int, config: BeliefConfig) -> tuple[core.Belief, int]:
    """A belief on a square lattice of about ``places`` visited places; returns it and its middle place."""
    side = max(2, round(math.sqrt(places)))
    ed = MapEditor(PlaceMap.empty(max(config.influence_radius_m, 0.25)))
    for i in range(side):
        for j in range(side):
            p = ed.add_place(i * SPACING_M, j * SPACING_M, visited=True)
            ed.add_view(p, p, config.view_learning_rate)
    kw = {"max_targets": config.max_targets, "count_cap": config.count_cap}
    for i in range(side):
        for j in range(side):
            p = i * side + j
            for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (-1, -1), (1, -1), (-1, 1)):
                if 0 <= i + di < side and 0 <= j + dj < side:
                    a = sector_of(math.atan2(dj, di) + 1e-3, config.body.sector_count)
                    ed.update_row(p, a, (i + di) * side + j + dj, 7.0, **kw)
    middle = (side // 2) * side + side // 2
    x, y = ed.xy[middle]
    belief = core.Belief(places=ed.freeze(), q_ids=np.array([middle]), q_probs=np.array([1.0]),
                         believed_x_m=float(x), believed_y_m=float(y), localised=True, last_step=0,
                         observations=1, view_count=side * side)
    return belief, side


def observation(step: int, dx: float, dy: float, view_id: int, view_count: int, action: int) -> Observation:
    """A reached move by (dx, dy) that shows ``view_id``."""
    move = MoveResult(goal_id=step, status=MoveStatus.REACHED, action=action, target_place_id=-1,
                      start_odom=Pose2D(x_m=0, y_m=0), final_odom=Pose2D(x_m=dx, y_m=dy), believed_dx_m=dx,
                      believed_dy_m=dy, believed_dyaw_rad=0.0, distance_m=math.hypot(dx, dy), duration_s=1.0,
                      tick=step)
    return Observation(step=step, view_id=view_id, match_score=0.9, is_new_view=False, view_count=view_count,
                       sector_free_m=[2.0] * 12, odom=Pose2D(x_m=dx, y_m=dy), move=move, tick=step)


def time_steps(places: int, repeats: int, config: BeliefConfig) -> float:
    """Median milliseconds of one step on a lattice of ``places`` places."""
    belief, side = lattice_belief(places, config)
    middle = int(belief.q_ids[0])
    moves = [(1, 0), (0, 1), (-1, 0), (0, -1)]
    samples = []
    for r in range(repeats):
        di, dj = moves[r % 4]
        target = middle + di * side + dj
        dx, dy = di * SPACING_M, dj * SPACING_M
        obs = observation(r + 1, dx, dy, target, side * side, sector_of(math.atan2(dy, dx) + 1e-3, 12))
        t0 = time.perf_counter()
        after, report = core.step(belief, obs, config)
        samples.append((time.perf_counter() - t0) * 1000.0)
        assert after.localised and report.learned, "the benchmark must time a full step"
    return statistics.median(samples)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print one JSON object."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.belief", description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print only the JSON object (default prints it too)")
    parser.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = parser.parse_args(argv)
    config = BeliefConfig()
    repeats = 15 if args.quick else 60
    time_steps(100, 3, config)  # warm-up (imports, caches)
    result = {f"update_ms_p50_at_{n}": round(time_steps(n, repeats, config), 3) for n in (100, 1000, 10000)}
    result["repeats"] = repeats
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
