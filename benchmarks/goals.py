"""Goal reaching after an exploration (the paper's Fig. 7), for ``cogmap bench explore``.

After an aif run, ``cogmap reach`` drives to places the run took a panorama at, one nearer and one
farther than 14 m along the shortest path from where the exploration ended; the path driven is
compared with the shortest collision-free path.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from evaluation.charts import goals_figure, write_figure
from evaluation.paths import grid_distances, inflate
from evaluation.reach import run_reach
from evaluation.report import load_record
from schemas.errors import ConfigError
from schemas.robot import RobotBody
from worlds.maps import load_world


def pick_goals(run_dir: Path, *, world_path: str | None = None, near_m: float = 7.0, far_m: float = 20.0
               ) -> list[tuple[float, float, float]]:
    """Two goals of an explored run: ``(x, y, shortest_m)`` near ``near_m`` and near ``far_m`` (> 14 m).

    ``world_path`` is the world as ``load_world`` takes it (default: the run's world name).
    """
    record = load_record(run_dir / "state" / "harness.json")
    if record is None or not record.truth or not record.observation_points:
        return []
    world = load_world(world_path or record.world)
    free = inflate(world.free, radius_cells=RobotBody().radius_m / world.resolution_m)
    last = record.truth[-1]
    dist = grid_distances(free, world.cell_of(last.x_m, last.y_m), resolution_m=world.resolution_m)
    options = []
    for x, y in record.observation_points:
        r, c = world.cell_of(x, y)
        if 0 <= r < dist.shape[0] and 0 <= c < dist.shape[1] and dist[r, c] < float("inf"):
            options.append((x, y, float(dist[r, c])))
    goals = []
    near = [o for o in options if 2.0 <= o[2] < 14.0]
    far = [o for o in options if o[2] >= 14.0]
    if near:
        goals.append(min(near, key=lambda o: abs(o[2] - near_m)))
    if far:
        goals.append(min(far, key=lambda o: abs(o[2] - far_m)))
    return goals


def goal_runs(run_dir: Path, out: Path, *, max_wall_s: float, world_path: str | None = None) -> list[dict[str, Any]]:
    """``cogmap reach`` from the end of one exploration to its near and far goals."""
    results = []
    for k, (x, y, shortest) in enumerate(pick_goals(run_dir, world_path=world_path)):
        try:
            result = run_reach(run_dir, out / f"goal{k}", goal_pose=(x, y), max_wall_s=max_wall_s)
        except ConfigError as exc:
            result = {"success": False, "error": str(exc)}
        results.append({**result, "band": "near" if shortest < 14.0 else "far", "grid_shortest_m": round(shortest, 2)})
    return results


def goal_chart(world: str, goals: list[dict[str, Any]], out: Path, *, world_path: str | None = None) -> None:
    """Goal poses and where each reach run ended over the map, and path driven against shortest (Fig. 7)."""
    figure = goals_figure(load_world(world_path or world), goals, title=f"{world}: goal reaching after exploration "
                          f"({sum(bool(g.get('success')) for g in goals)} of {len(goals)} reached)")
    write_figure(out / f"goals_{world}.png", figure)


