"""``cogmap sim snapshot``: draw a world, the robot, its lidar rays and its camera panorama to a PNG.

Usage: ``cogmap sim snapshot --world warehouse_mini --pose=0.13,6.02,0.5 --out snap.png`` (write
``--pose=`` with an equals sign when x is negative). The map shows each object in its camera colour
(lighter where only the tall band, e.g. shelf boards, is solid), scenario obstacles outlined, the
robot disc with its heading, the lidar beams (dropped beams left out) and hits, and below it the
rig's images side by side, left camera first so that the strip reads as a panorama. OpenCV only.

``cogmap sim camera`` saves a goal picture (front camera or panorama) with the pose it was rendered
from, the world and the camera in the PNG's metadata (``evaluation.pictures``), so that ``cogmap
reach`` judges an image goal from the truth.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from evaluation.pictures import PictureTruth, write_picture
from schemas.errors import CogmapError
from schemas.rig import rig_named
from schemas.robot import RobotBody
from services.simulator.config import SimulatorConfig
from services.simulator.core import Simulator
from services.simulator.pictures import goal_picture, rig_strip
from worlds.maps import WORLD_NAMES

_FREE_BGR = (245, 245, 245)
_RAY_BGR = (170, 170, 255)
_HIT_BGR = (0, 0, 220)
_ROBOT_BGR = (200, 90, 0)


def parse_pose(text: str) -> tuple[float, float, float]:
    """Parse ``X,Y[,YAW]`` (metres, radians)."""
    parts = [p for p in text.replace(" ", "").split(",") if p]
    if len(parts) not in (2, 3):
        raise argparse.ArgumentTypeError(f"expected X,Y or X,Y,YAW, got {text!r}")
    try:
        values = [float(p) for p in parts]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"not numbers: {text!r}") from exc
    return (values[0], values[1], values[2] if len(values) == 3 else 0.0)


def draw_map(sim: Simulator, scale: int) -> np.ndarray:
    """The world map with object colours, obstacles, lidar rays and the robot, BGR uint8."""
    world = sim.world
    colours = np.array([a.colour_bgr for a in sim.cameras.appearances], dtype=np.float64)
    img = np.empty((*world.shape, 3), dtype=np.float64)
    img[:] = _FREE_BGR
    tall_only = world.tall_solid & ~world.solid
    img[world.solid] = colours[world.labels[world.solid]] * 0.8
    img[tall_only] = 0.45 * colours[world.labels[tall_only]] + 0.55 * np.array(_FREE_BGR)
    img = cv2.resize(img.astype(np.uint8), None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)

    def to_px(x: float, y: float) -> tuple[int, int]:
        col = (x - world.origin_x_m) / world.resolution_m * scale
        row = (world.shape[0] - (y - world.origin_y_m) / world.resolution_m) * scale
        return int(round(col)), int(round(row))

    by_id = {o.id: o for o in sim.scenario.obstacles}
    for obstacle_id, pose in sim.scenario.obstacles_at(sim.sim_time_s).items():
        spec = by_id[obstacle_id]
        pts = np.array([to_px(px, py) for px, py in spec.polygon_at(pose)], dtype=np.int32)
        if spec.camera_visible:
            cv2.fillPoly(img, [pts], tuple(int(c) for c in spec.colour_bgr))
        cv2.polylines(img, [pts], True, (0, 0, 0) if spec.lidar_visible else (255, 0, 255), 1)
    x, y, yaw = sim.true_pose
    ranges = sim.scan_ranges()
    centre = to_px(x, y)
    angles = sim.lidar.angles_rad + yaw
    for r, a in zip(ranges.tolist(), angles.tolist(), strict=True):
        if r <= 0.0:
            continue
        end = to_px(x + r * np.cos(a), y + r * np.sin(a))
        cv2.line(img, centre, end, _RAY_BGR, 1, cv2.LINE_AA)
    for r, a in zip(ranges.tolist(), angles.tolist(), strict=True):
        if 0.0 < r < sim.config.lidar.range_max_m:
            cv2.circle(img, to_px(x + r * np.cos(a), y + r * np.sin(a)), max(1, scale // 2), _HIT_BGR, -1)
    radius = int(round(sim.config.body.radius_m / world.resolution_m * scale))
    cv2.circle(img, centre, radius, _ROBOT_BGR, -1, cv2.LINE_AA)
    nose = to_px(x + sim.config.body.radius_m * 1.6 * np.cos(yaw), y + sim.config.body.radius_m * 1.6 * np.sin(yaw))
    cv2.line(img, centre, nose, (0, 0, 0), 2, cv2.LINE_AA)
    return img


def panorama(sim: Simulator, width: int) -> np.ndarray:
    """The rig's images side by side, ordered by decreasing camera yaw, scaled to ``width``, BGR uint8."""
    return rig_strip(sim, width)


def snapshot(sim: Simulator, *, scale: int | None = None) -> np.ndarray:
    """The whole snapshot image: map above, camera strip below, a caption at the top. BGR uint8."""
    if scale is None:
        scale = max(1, int(900 // max(sim.world.shape)))
    top = draw_map(sim, scale)
    x, y, yaw = sim.true_pose
    caption = f"{sim.world.name}  tick {sim.tick}  pose ({x:.2f}, {y:.2f}, {yaw:.2f})"
    cv2.putText(top, caption, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    if not sim.cameras.camera_count:  # a rig without cameras: the map alone
        return top
    bottom = panorama(sim, top.shape[1])
    gap = np.full((6, top.shape[1], 3), 255, np.uint8)
    return np.vstack([top, gap, bottom])


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="cogmap sim", description="Simulator tools.")
    sub = parser.add_subparsers(dest="tool", metavar="TOOL", required=True)
    snap = sub.add_parser("snapshot", help="draw the world, robot, lidar rays and camera panorama to a PNG",
                          description="Draw the world, the robot, its lidar rays and the camera panorama to a PNG. "
                                      "Write --pose=X,Y,YAW when X is negative.")
    snap.add_argument("--world", default="warehouse_small",
                      help=f"world name ({', '.join(WORLD_NAMES)}) or map yaml path")
    snap.add_argument("--pose", type=parse_pose, default=None, help="robot pose X,Y[,YAW] in metres, radians")
    snap.add_argument("--out", type=Path, required=True, help="output PNG file")
    snap.add_argument("--scenario", default=None, help="scenario TOML (obstacles, faults) to apply")
    snap.add_argument("--seed", type=int, default=0, help="random seed (lidar noise)")
    snap.add_argument("--rig", default="tb3", metavar="NAME", help="sensor rig: tb3 (default), forward, lidar_only")
    snap.add_argument("--scale", type=int, default=None, help="pixels per map cell (default: about 900 px)")
    cam = sub.add_parser("camera", help="save what the cameras see at a pose as a PNG (a goal picture)",
                         description="Save the front camera image (or the 360-degree panorama) at a pose as a "
                                     "PNG, e.g. for 'cogmap reach --goal-image'. The PNG's metadata (a tEXt chunk "
                                     "'cogmap:truth') holds the pose, world and camera, so that 'cogmap reach' "
                                     "judges success from the truth. Write --pose=X,Y,YAW when X is negative.")
    cam.add_argument("--world", default="warehouse_small",
                     help=f"world name ({', '.join(WORLD_NAMES)}) or map yaml path")
    cam.add_argument("--pose", type=parse_pose, required=True, help="robot pose X,Y[,YAW] in metres, radians")
    cam.add_argument("--view", choices=("front", "panorama"), default="front", help="which picture (default front)")
    cam.add_argument("--out", type=Path, required=True, help="output PNG file (always PNG: the truth is a PNG chunk)")
    cam.add_argument("--scenario", default=None, help="scenario TOML (obstacles, faults) to apply")
    cam.add_argument("--seed", type=int, default=0, help="random seed (camera noise)")
    cam.add_argument("--rig", default="tb3", metavar="NAME", help="sensor rig: tb3 (default), forward, lidar_only")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``cogmap sim``; ``argv`` starts with the tool name (``snapshot`` or ``camera``)."""
    args = _parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    try:
        config = SimulatorConfig(world=args.world, seed=args.seed, scenario=args.scenario,
                                 body=RobotBody(rig=rig_named(args.rig)))
        sim = Simulator.from_world(args.world, seed=args.seed, start=args.pose, config=config,
                                   scenario=args.scenario)
        image = snapshot(sim, scale=args.scale) if args.tool == "snapshot" else goal_picture(sim, view=args.view)
    except (CogmapError, ValueError) as exc:
        sys.stderr.write(f"cogmap sim {args.tool}: {exc}\n")
        return 2
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if args.tool == "snapshot":
        if not cv2.imwrite(str(args.out), image):
            sys.stderr.write(f"cogmap sim {args.tool}: cannot write {args.out}\n")
            return 1
    else:
        x, y, yaw = sim.true_pose
        truth = PictureTruth(world=sim.world.name, x_m=round(x, 4), y_m=round(y, 4), yaw_rad=round(yaw, 4),
                             camera=args.view)
        try:
            write_picture(args.out, image, truth)
        except (OSError, ValueError) as exc:
            sys.stderr.write(f"cogmap sim {args.tool}: cannot write {args.out}: {exc}\n")
            return 1
    sys.stdout.write(f"{args.out}: {image.shape[1]}x{image.shape[0]}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
