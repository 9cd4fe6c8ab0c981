"""The camera rig: pinhole images rendered by casting one ray per image column over the tall band.

Each column's ray is a ``segment_query_first`` in a pymunk space holding the tall band's boundary
segments (one object label per segment) and the camera-visible scenario obstacles. Walls stand from
the floor to ``wall_height_m``; a pixel row sees the wall where its viewing ray is between those
heights at the hit's depth, the floor below (1 m checker tiles) and the ceiling above. Each label
has its own colour and texture (``world.Appearance``); brightness falls with distance and differs
between x- and y-facing surfaces. Lighting is ``gain * colour + offset``.

Intrinsics follow the pinhole model with square pixels: ``fx = fy = (w/2) / tan(hfov/2)``,
``cx = w/2``, ``cy = h/2``; column ``j`` looks ``atan((cx - j - 0.5) / fx)`` to the left of the
optical axis. Pure: no files, no bus.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk

from schemas.base import Image
from schemas.simulator import CameraExtrinsics, CameraFrames, CameraImage, CameraIntrinsics
from services.simulator.config import CameraRigConfig
from worlds.looks import Appearance
from worlds.maps import FloatArray, World, boundary_segments
from worlds.raycast import RayCaster, shape_key

_FLOOR_BGR = np.array([95.0, 105.0, 112.0])
_FLOOR_DARK_BGR = np.array([78.0, 86.0, 92.0])
_CEILING_BGR = np.array([70.0, 66.0, 62.0])
_FACE_X = 0.8
FLOOR, WALL, CEILING = 0, 1, 2
_FACE_Y = 1.0


def _shade(distance_m: np.ndarray) -> np.ndarray:
    return np.clip(1.0 / (1.0 + 0.07 * distance_m), 0.3, 1.0)


class CameraRig:
    """Renders the configured cameras from a robot pose (none at all for a rig without cameras).

    Args:
        world: The world; its tall band and labels are the scene.
        config: Cameras, image size, lighting and wall height.
    """

    def __init__(self, world: World, config: CameraRigConfig):
        self.config = config
        self.space = pymunk.Space()
        segments, seg_labels = boundary_segments(world.tall_solid, res=world.resolution_m,
                                                 origin=(world.origin_x_m, world.origin_y_m), labels=world.labels,
                                                 border_label=self._wall_label(world))
        self._label_of: dict[int, int] = {}
        shapes = []
        for (x0, y0, x1, y1), label in zip(segments.tolist(), seg_labels.tolist(), strict=True):
            seg = pymunk.Segment(self.space.static_body, (x0, y0), (x1, y1), 0.0)
            self._label_of[shape_key(seg)] = int(label)
            shapes.append(seg)
        self.space.add(*shapes)
        self._caster = RayCaster(self.space, pymunk.ShapeFilter())
        self.shape_count = len(shapes)
        self.appearances: list[Appearance] = list(world.appearances)
        self._obstacle_shapes: dict[str, pymunk.Shape] = {}
        self._obstacle_labels: dict[str, int] = {}
        self._refresh_tables()
        w, h = config.width_px, config.height_px
        self.cx_px, self.cy_px = w / 2.0, h / 2.0
        self.intrinsics: list[CameraIntrinsics] = []
        self.extrinsics: list[CameraExtrinsics] = []
        offsets = []
        ray_cos = []
        self._ray_cam = []
        for index, cam in enumerate(config.cameras):
            fx = (w / 2.0) / math.tan(cam.hfov_rad / 2.0)
            self.intrinsics.append(CameraIntrinsics(fx_px=fx, fy_px=fx, cx_px=self.cx_px, cy_px=self.cy_px))
            self.extrinsics.append(CameraExtrinsics(x_m=cam.x_m, y_m=cam.y_m, z_m=cam.z_m, yaw_rad=cam.yaw_rad))
            col_angle = np.arctan((self.cx_px - (np.arange(w) + 0.5)) / fx)
            offsets.append(cam.yaw_rad + col_angle)
            ray_cos.append(np.cos(col_angle))
            self._ray_cam.extend([index] * w)
        self._ray_offset = np.concatenate(offsets) if offsets else np.zeros(0)
        self._ray_cos = np.concatenate(ray_cos) if ray_cos else np.zeros(0)
        fx0 = np.array([i.fx_px for i in self.intrinsics], dtype=np.float64)
        rows = np.arange(h) + 0.5
        # tan of each pixel row's elevation, per camera: shape (h, n_cameras).
        self._tan_elev = (self.cy_px - rows)[:, None] / fx0[None, :]
        self._cam_z = np.array([c.z_m for c in config.cameras], dtype=np.float64)
        self._cam_xy = np.array([[c.x_m, c.y_m] for c in config.cameras], dtype=np.float64).reshape(-1, 2)
        # Pose-independent per-pixel geometry, shape (h, n_rays): float32 for speed.
        self._ray_cam_arr = np.asarray(self._ray_cam, dtype=np.int64)
        self._tan_elev_rays = self._tan_elev[:, self._ray_cam_arr].astype(np.float32)
        self._cam_z_rays = self._cam_z[self._ray_cam_arr].astype(np.float32)
        self._below_horizon = self._tan_elev_rays < 0
        safe_tan = np.where(self._tan_elev_rays < -1e-6, self._tan_elev_rays, -1e-6)
        self._ground = ((self._cam_z_rays[None, :] / -safe_tan) / self._ray_cos[None, :]).astype(np.float32)
        self._ground_shade = _shade(self._ground).astype(np.float32)
        self._ceiling_gain = (0.8 + 0.2 * np.clip(self._tan_elev_rays, 0.0, 1.0)).astype(np.float32)

    @staticmethod
    def _wall_label(world: World) -> int:
        for index, look in enumerate(world.appearances):
            if look.name == "wall":
                return index
        return 1

    def _refresh_tables(self) -> None:
        self._colours = np.array([a.colour_bgr for a in self.appearances], dtype=np.float64)
        self._patterns = np.array([a.pattern for a in self.appearances], dtype=np.int64)
        self._periods = np.array([a.period_m for a in self.appearances], dtype=np.float64)

    @property
    def camera_count(self) -> int:
        """Number of cameras in the rig."""
        return len(self.config.cameras)

    def set_obstacle(self, obstacle_id: str, polygon: FloatArray, colour_bgr: tuple[int, int, int]) -> None:
        """Add or move a camera-visible obstacle (convex, world-frame vertices in metres)."""
        self.remove_obstacle(obstacle_id)
        label = self._obstacle_labels.get(obstacle_id)
        if label is None:
            label = len(self.appearances)
            colour = (float(colour_bgr[0]), float(colour_bgr[1]), float(colour_bgr[2]))
            self.appearances.append(Appearance(name=obstacle_id, colour_bgr=colour,
                                               pattern=3, period_m=0.12))
            self._obstacle_labels[obstacle_id] = label
            self._refresh_tables()
        poly = pymunk.Poly(self.space.static_body, [(float(p[0]), float(p[1])) for p in polygon], radius=0.0)
        self.space.add(poly)
        self._label_of[shape_key(poly)] = label
        self._obstacle_shapes[obstacle_id] = poly

    def remove_obstacle(self, obstacle_id: str) -> None:
        """Remove an obstacle if present (its label and look are kept for when it comes back)."""
        shape = self._obstacle_shapes.pop(obstacle_id, None)
        if shape is not None:
            self.space.remove(shape)
            del self._label_of[shape_key(shape)]

    def cast(self, x_m: float, y_m: float, yaw_rad: float) -> tuple[FloatArray, np.ndarray, FloatArray, np.ndarray]:
        """Cast every column ray of every camera.

        Returns:
            ``(distance_m, label, u_m, x_facing)``, each shape (n_cameras * width,): hit distance from the
            camera (``inf`` if none), label (0 if none), texture coordinate along the surface, and
            whether the surface faces along x.
        """
        n = self._ray_offset.shape[0]
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        cams = np.array([x_m, y_m]) + self._cam_xy @ np.array([[c, s], [-s, c]])
        origin_x = cams[self._ray_cam, 0].tolist()
        origin_y = cams[self._ray_cam, 1].tolist()
        angles = self._ray_offset + yaw_rad
        rmax = self.config.max_range_m
        end_x = (np.asarray(origin_x) + rmax * np.cos(angles)).tolist()
        end_y = (np.asarray(origin_y) + rmax * np.sin(angles)).tolist()
        alpha, keys, x_facing, u = self._caster.cast(origin_x, origin_y, end_x, end_y, details=True)
        dist = alpha * rmax
        label_of = self._label_of
        label = np.fromiter((label_of.get(k, 0) for k in keys.tolist()), dtype=np.int64, count=n)
        return dist, label, u, x_facing

    def render(self, x_m: float, y_m: float, yaw_rad: float, *, rng: np.random.Generator | None = None
               ) -> list[np.ndarray]:
        """Render every camera from the robot pose ``(x_m, y_m, yaw_rad)``.

        Args:
            x_m: Robot x, m.
            y_m: Robot y, m.
            yaw_rad: Robot heading, rad.
            rng: Generator for pixel noise (used only when ``noise_std`` > 0).

        Returns:
            One ``(height, width, 3)`` uint8 BGR image per camera.
        """
        return self._render(x_m, y_m, yaw_rad, rng=rng)[0]

    def classify(self, x_m: float, y_m: float, yaw_rad: float) -> list[np.ndarray]:
        """What each pixel sees: ``(height, width)`` int8 per camera, ``FLOOR``, ``WALL`` or ``CEILING``."""
        return self._render(x_m, y_m, yaw_rad, rng=None)[1]

    def _render(self, x_m: float, y_m: float, yaw_rad: float, *, rng: np.random.Generator | None
                ) -> tuple[list[np.ndarray], list[np.ndarray]]:
        if not self.camera_count:  # a rig without cameras sees nothing
            return [], []
        cfg = self.config
        w = cfg.width_px
        n = self._ray_offset.shape[0]
        dist, label, u, x_facing = self.cast(x_m, y_m, yaw_rad)
        hit = np.isfinite(dist)
        depth = np.where(hit, dist * self._ray_cos, 1e6).astype(np.float32)
        height = self._cam_z_rays[None, :] + self._tan_elev_rays * depth[None, :]
        wall = (height >= 0.0) & (height <= cfg.wall_height_m) & hit[None, :]
        floor = ~wall & self._below_horizon
        # Wall texture: one pattern per label, from the surface coordinate u (per column) and height.
        period = self._periods[label].astype(np.float32)
        pattern = self._patterns[label]
        fu = (u / period) % 1.0
        tex = np.ones(height.shape, dtype=np.float32)
        p0 = pattern == 0
        if p0.any():
            lines = (fu < 0.04)[None, :] | (np.abs(height - 1.0) < 0.04)
            tex = np.where(p0[None, :] & lines, np.float32(0.7), tex)
        p1 = pattern == 1
        tex = np.where((p1 & (fu < 0.5))[None, :], np.float32(0.72), tex)
        p2 = pattern == 2
        if p2.any():
            fh = (height / period[None, :]) % 1.0
            tex = np.where(p2[None, :] & (fh < 0.5), np.float32(0.72), tex)
        p3 = pattern == 3
        if p3.any():
            checks = (np.floor(u / period)[None, :] + np.floor(height / period[None, :])) % 2.0
            tex = np.where(p3[None, :] & (checks > 0.5), np.float32(0.7), tex)
        face = np.where(x_facing, _FACE_X, _FACE_Y) * _shade(np.where(hit, dist, 0.0))
        brightness = tex * face.astype(np.float32)[None, :]
        # Palette: one wall colour per column, then light floor, dark floor, ceiling.
        palette = np.concatenate([self._colours[label], _FLOOR_BGR[None, :], _FLOOR_DARK_BGR[None, :],
                                  _CEILING_BGR[None, :]]).astype(np.float32)
        index = np.broadcast_to(np.arange(n), height.shape).copy()
        # Floor: where the row's ray meets z = 0, with 1 m checker tiles in world coordinates.
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        cams = np.array([x_m, y_m]) + self._cam_xy @ np.array([[c, s], [-s, c]])
        angles = self._ray_offset + yaw_rad
        ox = cams[self._ray_cam_arr, 0].astype(np.float32)
        oy = cams[self._ray_cam_arr, 1].astype(np.float32)
        gx = ox[None, :] + self._ground * np.cos(angles).astype(np.float32)[None, :]
        gy = oy[None, :] + self._ground * np.sin(angles).astype(np.float32)[None, :]
        dark = ((np.floor(gx) + np.floor(gy)) % 2.0) > 0.5
        index[floor] = np.where(dark[floor], n + 1, n)
        brightness[floor] = self._ground_shade[floor]
        ceiling = ~wall & ~floor
        index[ceiling] = n + 2
        brightness[ceiling] = self._ceiling_gain[ceiling]
        img = palette[index] * (brightness * np.float32(cfg.gain))[:, :, None]
        if cfg.offset:
            img += np.float32(cfg.offset)
        if cfg.noise_std > 0 and rng is not None:
            img += rng.normal(0.0, cfg.noise_std, img.shape).astype(np.float32)
        out = np.clip(np.rint(img), 0, 255).astype(np.uint8)
        classes = np.where(wall, WALL, np.where(floor, FLOOR, CEILING)).astype(np.int8)
        cams_range = range(self.camera_count)
        return ([np.ascontiguousarray(out[:, k * w:(k + 1) * w]) for k in cams_range],
                [classes[:, k * w:(k + 1) * w] for k in cams_range])

    def black(self) -> list[np.ndarray]:
        """All-black images of the rig's size (camera blackout)."""
        cfg = self.config
        return [np.zeros((cfg.height_px, cfg.width_px, 3), np.uint8) for _ in range(self.camera_count)]

    def frames_message(self, tick: int, images: list[np.ndarray], *, stamp_ns: int, blackout: bool) -> CameraFrames:
        """The ``CameraFrames`` message of ``images`` with each camera's calibration."""
        cams = []
        for cam, image, intr, extr in zip(self.config.cameras, images, self.intrinsics, self.extrinsics, strict=True):
            img = Image(width_px=image.shape[1], height_px=image.shape[0], encoding="bgr8", data=image.tobytes())
            cams.append(CameraImage(camera_name=cam.name, image=img, intrinsics=intr, extrinsics=extr,
                                    hfov_rad=cam.hfov_rad))
        return CameraFrames(stamp_ns=stamp_ns, tick=tick, cameras=cams, blackout=blackout)
