"""360-degree grayscale panoramas from a camera rig.

Pure: numpy and OpenCV on arrays, no I/O, no clock, no logging.

Canvas convention (``height_px`` x ``width_px``, uint8, row 0 at the top): column ``c`` looks along
azimuth ``pi - 2*pi*(c + 0.5)/width_px`` and row ``r`` at cylinder height
``extent * (1 - 2*(r + 0.5)/height_px)`` (``tan`` of the elevation). The centre column looks
along azimuth 0 and azimuth decreases to the right, so the panorama reads like a person turning
clockwise and every camera image keeps its left-to-right order.

With ``yaw_rad`` (the robot's odometry yaw) the azimuth is in the odometry frame: the panorama is
world-aligned and the same place seen with another heading gives the same panorama. Without it
(``yaw_rad=0``) it is in the robot frame; a robot rotation of ``d`` radians is then a roll of
``d * width_px / (2*pi)`` columns (to the right for a counter-clockwise turn).

The calibrated path (``project_rig``) needs no feature matching: each camera's pixels are sampled
with ``cv2.remap`` at the direction of every canvas pixel (pinhole intrinsics, extrinsic yaw and
pitch; the camera's small offset from the robot centre is ignored, which is exact for distant
scenery). Overlaps are feathered; canvas columns no camera sees (the rig's gaps) are filled by
circular linear interpolation along their row. ``stitch_opencv`` is the uncalibrated fallback.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from schemas.base import Image
from schemas.simulator import CameraFrames, CameraImage
from services.perception.config import PanoramaConfig
from services.perception.errors import ImageShapeError, PanoramaError, StitchingFailed

U8Array = npt.NDArray[np.uint8]
F32Array = npt.NDArray[np.float32]
F64Array = npt.NDArray[np.float64]

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True, slots=True)
class PinholeCamera:
    """One calibrated camera of the rig.

    Attributes:
        width_px: Image width, pixels.
        height_px: Image height, pixels.
        fx_px: Focal length along x, pixels.
        fy_px: Focal length along y, pixels.
        cx_px: Principal point x, pixels (pixel centres are at integer coordinates).
        cy_px: Principal point y, pixels.
        yaw_rad: Optical axis azimuth in the robot frame, counter-clockwise from x forward.
        pitch_rad: Tilt about the robot y axis; positive looks down (REP-103).
    """

    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    yaw_rad: float = 0.0
    pitch_rad: float = 0.0

    @classmethod
    def from_camera_image(cls, cam: CameraImage) -> PinholeCamera:
        """The model of one ``CameraImage`` of a ``CameraFrames`` reply."""
        return cls(
            width_px=cam.image.width_px, height_px=cam.image.height_px,
            fx_px=cam.intrinsics.fx_px, fy_px=cam.intrinsics.fy_px,
            cx_px=cam.intrinsics.cx_px, cy_px=cam.intrinsics.cy_px,
            yaw_rad=cam.extrinsics.yaw_rad, pitch_rad=cam.extrinsics.pitch_rad,
        )

    def scaled(self, factor: float) -> PinholeCamera:
        """The same camera after resizing its image by ``factor`` (0 < factor <= 1)."""
        w = max(1, round(self.width_px * factor))
        h = max(1, round(self.height_px * factor))
        sx, sy = w / self.width_px, h / self.height_px
        return PinholeCamera(
            width_px=w, height_px=h, fx_px=self.fx_px * sx, fy_px=self.fy_px * sy,
            cx_px=(self.cx_px + 0.5) * sx - 0.5, cy_px=(self.cy_px + 0.5) * sy - 0.5,
            yaw_rad=self.yaw_rad, pitch_rad=self.pitch_rad,
        )


def column_azimuths(width_px: int) -> F64Array:
    """Azimuth of every canvas column, radians in ``(-pi, pi]``.

    Args:
        width_px: Canvas width.

    Returns:
        Shape ``(width_px,)``: ``pi - 2*pi*(c + 0.5)/width_px``.

    Examples:
        >>> float(column_azimuths(4)[1])  # doctest: +ELLIPSIS
        0.785...
    """
    return math.pi - TWO_PI * (np.arange(width_px, dtype=np.float64) + 0.5) / width_px


def azimuth_to_column(azimuth_rad: float, width_px: int) -> float:
    """The (fractional) canvas column that looks along ``azimuth_rad``, in ``[-0.5, width_px - 0.5)``.

    Examples:
        >>> azimuth_to_column(0.0, 256)
        127.5
    """
    c = (math.pi - azimuth_rad) * width_px / TWO_PI - 0.5
    return (c + 0.5) % width_px - 0.5


def yaw_to_columns(yaw_rad: float, width_px: int) -> float:
    """How many columns a rotation of ``yaw_rad`` rolls a robot-frame panorama (positive: right)."""
    return yaw_rad * width_px / TWO_PI


def default_vertical_extent(cameras: Sequence[PinholeCamera]) -> float:
    """The largest cylinder half height that every camera covers across its whole width.

    At an angle ``a`` off the optical axis a camera sees cylinder heights up to
    ``cos(a) * (half image height) / fy``; the worst case is the image edge.

    Args:
        cameras: The rig.

    Returns:
        Half height at unit radius (``tan`` of the half vertical field of view), > 0.
    """
    if not cameras:
        raise PanoramaError("the rig has no camera")
    extents = []
    for cam in cameras:
        half_h = min(cam.cy_px, cam.height_px - 1 - cam.cy_px)
        half_w = max(cam.cx_px, cam.width_px - 1 - cam.cx_px)
        edge = math.atan2(half_w, cam.fx_px)
        extents.append(max(half_h, 0.5) / cam.fy_px * math.cos(edge) * math.cos(cam.pitch_rad))
    return float(max(min(extents), 1e-3))


def row_heights(config: PanoramaConfig, extent: float) -> F64Array:
    """Cylinder height (unit radius) of every canvas row, top row first.

    Args:
        config: Canvas height and the share of rows below the horizon.
        extent: Height of the top edge (``tan`` of its elevation).

    Returns:
        Shape (height_px,), decreasing from about ``extent`` to ``-extent * f / (1 - f)``.
    """
    f = config.below_horizon_fraction
    bottom = -extent * f / (1.0 - f)
    rows = (np.arange(config.height_px, dtype=np.float64) + 0.5) / config.height_px
    return extent + (bottom - extent) * rows


def to_gray(image: npt.NDArray[np.uint8]) -> U8Array:
    """An (H, W) uint8 grayscale copy of an (H, W) or (H, W, 3) BGR uint8 image."""
    if image.ndim == 2:
        return np.ascontiguousarray(image)
    if image.ndim == 3 and image.shape[2] == 3:
        return np.asarray(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), dtype=np.uint8)
    raise ImageShapeError(f"expected an (H, W) or (H, W, 3) image, got shape {image.shape}")


def image_to_array(image: Image) -> U8Array:
    """The pixels of a wire ``Image``: shape (H, W, 3) BGR for ``bgr8``, (H, W) for ``mono8``."""
    flat = np.frombuffer(image.data, dtype=np.uint8)
    if image.encoding == "bgr8":
        return flat.reshape(image.height_px, image.width_px, 3)
    return flat.reshape(image.height_px, image.width_px)


def array_to_image(array: npt.NDArray[np.uint8]) -> Image:
    """A wire ``Image`` (``mono8`` for 2-D arrays, ``bgr8`` for 3-channel) of a uint8 array."""
    a = np.ascontiguousarray(array, dtype=np.uint8)
    if a.ndim == 2:
        return Image(width_px=a.shape[1], height_px=a.shape[0], encoding="mono8", data=a.tobytes())
    if a.ndim == 3 and a.shape[2] == 3:
        return Image(width_px=a.shape[1], height_px=a.shape[0], encoding="bgr8", data=a.tobytes())
    raise ImageShapeError(f"expected an (H, W) or (H, W, 3) uint8 array, got shape {a.shape}")


def _camera_maps(cam: PinholeCamera, azimuth_robot: F64Array, heights: F64Array
                 ) -> tuple[F32Array, F32Array, F32Array]:
    """Where each canvas pixel falls in ``cam``'s image, and its blending weight (0 = unseen).

    Args:
        cam: The camera.
        azimuth_robot: Shape (W,), robot-frame azimuth of each canvas column, radians.
        heights: Shape (H,), cylinder height of each canvas row at unit radius.

    Returns:
        ``(map_x, map_y, weight)``, each (H, W) float32.
    """
    rel = azimuth_robot - cam.yaw_rad
    x = np.broadcast_to(np.cos(rel)[None, :], (heights.size, rel.size))
    y = np.broadcast_to(np.sin(rel)[None, :], x.shape)
    z = np.broadcast_to(heights[:, None], x.shape)
    cp, sp = math.cos(cam.pitch_rad), math.sin(cam.pitch_rad)
    xb = cp * x - sp * z
    zb = sp * x + cp * z
    ahead = xb > 1e-6
    safe = np.where(ahead, xb, 1.0)
    u = cam.cx_px - cam.fx_px * y / safe
    v = cam.cy_px - cam.fy_px * zb / safe
    inside = ahead & (u >= -0.5) & (u <= cam.width_px - 0.5) & (v >= -0.5) & (v <= cam.height_px - 0.5)
    feather = np.minimum(u + 0.5, cam.width_px - 0.5 - u)
    weight = np.where(inside, np.maximum(feather, 1e-3), 0.0)
    return u.astype(np.float32), v.astype(np.float32), weight.astype(np.float32)


def fill_gaps(canvas: F32Array, covered: npt.NDArray[np.bool_]) -> F32Array:
    """Fill uncovered pixels by circular linear interpolation along their row.

    Rows without any covered pixel copy the nearest covered row.

    Args:
        canvas: Shape (H, W) values; uncovered entries are ignored.
        covered: Shape (H, W) mask of valid entries.

    Returns:
        A new (H, W) float32 array with every pixel set.

    Raises:
        PanoramaError: if no pixel at all is covered.
    """
    height, width = canvas.shape
    out = canvas.astype(np.float32, copy=True)
    cols = np.arange(width, dtype=np.float64)
    row_ok = covered.any(axis=1)
    if not row_ok.any():
        raise PanoramaError("no camera covers any pixel of the panorama canvas")
    for r in np.flatnonzero(row_ok):
        known = covered[r]
        if known.all():
            continue
        out[r, ~known] = np.interp(cols[~known], cols[known], out[r, known], period=width)
    if not row_ok.all():
        good = np.flatnonzero(row_ok)
        for r in np.flatnonzero(~row_ok):
            out[r] = out[good[np.argmin(np.abs(good - r))]]
    return out


def project_rig(images: Sequence[npt.NDArray[np.uint8]], cameras: Sequence[PinholeCamera], *,
                config: PanoramaConfig, yaw_rad: float = 0.0) -> U8Array:
    """Project calibrated camera images onto the cylindrical panorama canvas.

    Args:
        images: One (H_i, W_i) or (H_i, W_i, 3) BGR uint8 image per camera.
        cameras: The calibration of each image, same order.
        config: Canvas size and vertical extent.
        yaw_rad: Robot yaw in the frame the panorama should be aligned to (odometry), radians.

    Returns:
        The (height_px, width_px) uint8 panorama.

    Raises:
        PanoramaError: if no camera sees the canvas, or the lists differ in length.
        ImageShapeError: if an image's size differs from its calibration.
    """
    if len(images) != len(cameras) or not images:
        raise PanoramaError(f"need one calibration per image, got {len(images)} images, {len(cameras)} cameras")
    height, width = config.height_px, config.width_px
    heights = row_heights(config, config.vertical_half_extent or default_vertical_extent(cameras))
    azimuth_robot = column_azimuths(width) - yaw_rad
    px_per_rad = width / TWO_PI
    acc = np.zeros((height, width), np.float32)
    wsum = np.zeros((height, width), np.float32)
    for image, cam in zip(images, cameras, strict=True):
        if image.shape[0] != cam.height_px or image.shape[1] != cam.width_px:
            raise ImageShapeError(
                f"image is {image.shape[1]}x{image.shape[0]} but its calibration is {cam.width_px}x{cam.height_px}"
            )
        gray = to_gray(image)
        factor = 1.5 * px_per_rad / cam.fx_px
        if factor < 1.0:
            cam = cam.scaled(factor)
            gray = cv2.resize(gray, (cam.width_px, cam.height_px), interpolation=cv2.INTER_AREA)
        map_x, map_y, weight = _camera_maps(cam, azimuth_robot, heights)
        if not weight.any():
            continue
        sampled = cv2.remap(gray.astype(np.float32), map_x, map_y, cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_REPLICATE)
        acc += sampled * weight
        wsum += weight
    covered = wsum > 0
    canvas = np.divide(acc, wsum, out=np.zeros_like(acc), where=covered)
    canvas = fill_gaps(canvas, covered)
    return _finish(canvas, config)


def _finish(canvas: F32Array, config: PanoramaConfig) -> U8Array:
    """Smooth (wrapping columns) and quantise a float canvas to uint8."""
    if config.smoothing_sigma_px > 0:
        pad = max(1, math.ceil(3 * config.smoothing_sigma_px))
        padded = cv2.copyMakeBorder(canvas, 0, 0, pad, pad, cv2.BORDER_WRAP)
        canvas = np.asarray(cv2.GaussianBlur(padded, (0, 0), config.smoothing_sigma_px,
                                             borderType=cv2.BORDER_REFLECT)[:, pad:-pad], dtype=np.float32)
    return np.clip(np.rint(canvas), 0, 255).astype(np.uint8)


def stitch_opencv(images: Sequence[npt.NDArray[np.uint8]], *, config: PanoramaConfig) -> U8Array:
    """Stitch uncalibrated images with OpenCV's feature-based ``cv2.Stitcher`` (panorama mode).

    The result is resized (INTER_AREA) to the canvas; its columns have no known azimuth, so it
    is not world-aligned.

    Args:
        images: Overlapping (H, W, 3) BGR or (H, W) uint8 images.
        config: Canvas size.

    Returns:
        The (height_px, width_px) uint8 panorama.

    Raises:
        StitchingFailed: when the stitcher returns a non-OK status (common on tiny images).
    """
    bgr = [cv2.cvtColor(im, cv2.COLOR_GRAY2BGR) if im.ndim == 2 else np.ascontiguousarray(im) for im in images]
    if len(bgr) == 1:
        pano = bgr[0]
    else:
        stitcher = cv2.Stitcher.create(cv2.Stitcher_PANORAMA)
        status, pano = stitcher.stitch(bgr)
        if status != cv2.Stitcher_OK or pano is None or pano.size == 0:
            raise StitchingFailed(int(status), len(bgr))
    gray = to_gray(np.asarray(pano, dtype=np.uint8))
    small = cv2.resize(gray, (config.width_px, config.height_px), interpolation=cv2.INTER_AREA)
    return _finish(small.astype(np.float32), config)


def panorama_from_frames(frames: CameraFrames, *, config: PanoramaConfig, yaw_rad: float = 0.0) -> U8Array:
    """The panorama of one ``CameraFrames`` reply with the configured method.

    Args:
        frames: The rig's images and calibration.
        config: Canvas and method.
        yaw_rad: Odometry yaw at the time of the frames (calibrated method only), radians.

    Returns:
        The (height_px, width_px) uint8 panorama.

    Raises:
        PanoramaError: blackout frames, or a projection/stitching failure.
    """
    if frames.blackout:
        raise PanoramaError(f"camera blackout at tick {frames.tick}")
    images = [image_to_array(cam.image) for cam in frames.cameras]
    if config.method == "stitcher":
        return stitch_opencv(images, config=config)
    cameras = [PinholeCamera.from_camera_image(cam) for cam in frames.cameras]
    return project_rig(images, cameras, config=config, yaw_rad=yaw_rad)


def project_single_image(image: npt.NDArray[np.uint8], camera: PinholeCamera, *,
                         config: PanoramaConfig) -> tuple[U8Array, npt.NDArray[np.bool_]]:
    """Project one camera image onto the canvas (robot frame, camera yaw taken as given).

    Args:
        image: (H, W) or (H, W, 3) BGR uint8.
        camera: Its calibration.
        config: Canvas size and vertical extent.

    Returns:
        ``(strip, columns)``: the (height_px, n) uint8 strip of the canvas columns the camera sees
        in every row it covers, and the (width_px,) mask of those columns.

    Raises:
        PanoramaError: if the camera covers no canvas column.
    """
    height, width = config.height_px, config.width_px
    heights = row_heights(config, config.vertical_half_extent or default_vertical_extent([camera]))
    gray = to_gray(image)
    factor = 1.5 * (width / TWO_PI) / camera.fx_px
    if factor < 1.0:
        camera = camera.scaled(factor)
        gray = cv2.resize(gray, (camera.width_px, camera.height_px), interpolation=cv2.INTER_AREA)
    map_x, map_y, weight = _camera_maps(camera, column_azimuths(width), heights)
    columns = (weight > 0).sum(axis=0) >= max(1, height // 2)
    if not columns.any():
        raise PanoramaError("the camera covers no panorama column")
    sampled = cv2.remap(gray.astype(np.float32), map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    filled = fill_gaps(np.where(weight > 0, sampled, 0.0).astype(np.float32), weight > 0)
    if config.smoothing_sigma_px > 0:
        filled = cv2.GaussianBlur(filled, (0, 0), config.smoothing_sigma_px, borderType=cv2.BORDER_REFLECT)
    strip = np.clip(np.rint(filled[:, columns]), 0, 255).astype(np.uint8)
    return strip, columns


def to_lab(image: npt.NDArray[np.uint8]) -> U8Array:
    """CIE L*a*b* of a BGR uint8 image (OpenCV's 8-bit scaling: L 0-255, a and b centred on 128).

    A grey image becomes L with neutral chroma.
    """
    if image.ndim == 2:
        lab = np.empty((*image.shape, 3), np.uint8)
        lab[:, :, 0] = cv2.cvtColor(cv2.cvtColor(image, cv2.COLOR_GRAY2BGR), cv2.COLOR_BGR2LAB)[:, :, 0]
        lab[:, :, 1:] = 128
        return lab
    if image.ndim == 3 and image.shape[2] == 3:
        return np.asarray(cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_BGR2LAB), dtype=np.uint8)
    raise ImageShapeError(f"expected an (H, W) or (H, W, 3) image, got shape {image.shape}")


def project_rig_lab(images: Sequence[npt.NDArray[np.uint8]], cameras: Sequence[PinholeCamera], *,
                    config: PanoramaConfig, yaw_rad: float = 0.0) -> U8Array:
    """The colour panorama of a calibrated rig: ``project_rig`` of each L*a*b* channel.

    Args:
        images: One BGR (or grey) uint8 image per camera.
        cameras: Their calibration.
        config: Canvas.
        yaw_rad: Robot yaw the panorama is aligned to, radians.

    Returns:
        The (height_px, width_px, 3) uint8 L*a*b* panorama (``to_lab`` scaling).
    """
    labs = [to_lab(im) for im in images]
    return np.stack([project_rig([lab[:, :, c] for lab in labs], cameras, config=config, yaw_rad=yaw_rad)
                     for c in range(3)], axis=2)


def project_single_lab(image: npt.NDArray[np.uint8], camera: PinholeCamera, *,
                       config: PanoramaConfig) -> tuple[U8Array, U8Array]:
    """One camera image on the canvas, grey and colour: ``project_single_image`` of grey and each L*a*b* channel.

    Returns:
        ``(grey_strip, lab_strip)``: (height_px, n) and (height_px, n, 3) uint8 over the same columns.
    """
    grey, columns = project_single_image(to_gray(image), camera, config=config)
    lab = to_lab(image)
    channels = [project_single_image(lab[:, :, c], camera, config=config)[0] for c in range(3)]
    if any(ch.shape != grey.shape for ch in channels):
        raise PanoramaError(f"colour strips {[ch.shape for ch in channels]} differ from the grey one {grey.shape}")
    return grey, np.stack(channels, axis=2)
