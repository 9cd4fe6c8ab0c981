"""Lidar range profiles: the geometric signature that tells apart places which look alike.

Pure: numpy only. A range profile is the lidar scan resampled onto the panorama's columns: bin
``c`` of ``width_px`` holds the range along odometry-frame azimuth ``pi - 2*pi*(c + 0.5)/width_px``
(the canvas convention of ``panorama``), so a profile is world-aligned exactly like a panorama
built with the same odometry yaw, and the column shift that aligns two panoramas aligns their
profiles too. A bin holds the shortest valid return among the beams whose azimuth falls in it
(the nearest obstacle); a no-return beam counts as ``range_max_m``; a bin without a valid beam
(dropout, too few beams) is NaN, i.e. unknown.

Why: two spots 1 m apart in a repeated aisle give panoramas with SSIM up to 0.73 (p90), while
0.15 m apart already gives a median of 0.78, so no SSIM threshold separates places. Ranges to
walls and racks 1-3 m away change with position much faster. On the ``warehouse_large`` route
(``benchmarks.perception``), the share of bins agreeing within ``0.15 m + 10 %`` is, p10 / median /
p90: same spot other heading 0.96 / 0.98 / 1.0; 0.15 m apart 0.79 / 0.89 / 0.95; 0.5 m apart
0.24 / 0.47 / 0.65; 1 m apart 0.08 / 0.15 / 0.34.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from schemas.simulator import LaserScan
from services.perception.config import ViewMemoryConfig
from services.perception.errors import ScanError

F32Array = npt.NDArray[np.float32]

TWO_PI = 2.0 * math.pi


def range_profile(ranges_m: npt.ArrayLike, *, angle_min_rad: float, angle_increment_rad: float,
                  range_min_m: float, range_max_m: float, odom_yaw_rad: float, width_px: int) -> F32Array:
    """Resample one lidar sweep onto the panorama's world-aligned columns.

    Args:
        ranges_m: Shape (N,) beam ranges, metres (robot frame; beam i at ``angle_min + i*increment``).
            0.0, NaN or below ``range_min_m`` is a dropped beam; at or above ``range_max_m`` (or
            infinity) is a no-return and reads ``range_max_m``.
        angle_min_rad: Angle of beam 0 in the robot frame.
        angle_increment_rad: Angle between consecutive beams (> 0).
        range_min_m: Shorter readings are dropped beams.
        range_max_m: No-return reading; every range is capped at it.
        odom_yaw_rad: Robot yaw in the odometry frame (the yaw the panorama was aligned with).
        width_px: Number of bins, the panorama width.

    Returns:
        Shape (width_px,) float32 ranges in ``[range_min_m, range_max_m]``, metres; NaN where no
        valid beam falls in the bin.

    Raises:
        ScanError: on an empty scan, a non-positive increment or fewer than one bin.

    Examples:
        >>> import numpy as np
        >>> p = range_profile(np.full(360, 2.0), angle_min_rad=0.0, angle_increment_rad=np.pi / 180,
        ...                   range_min_m=0.1, range_max_m=12.0, odom_yaw_rad=0.3, width_px=64)
        >>> p.shape, float(p.min()), float(p.max())
        ((64,), 2.0, 2.0)
    """
    r = np.asarray(ranges_m, dtype=np.float64).ravel()
    if r.size == 0:
        raise ScanError("the scan has no beam")
    if not angle_increment_rad > 0:
        raise ScanError(f"angle_increment_rad must be positive, got {angle_increment_rad}")
    if width_px < 1:
        raise ScanError(f"a range profile needs at least one bin, got width_px={width_px}")
    azimuth = odom_yaw_rad + angle_min_rad + angle_increment_rad * np.arange(r.size)
    valid = ~np.isnan(r) & (r > 0.0) & (r >= range_min_m)
    # Canvas column of azimuth a: c = (pi - a) * width / (2 pi) - 0.5, so floor((pi - a) mod 2pi * width / 2pi).
    column = np.floor(((math.pi - azimuth[valid]) % TWO_PI) * (width_px / TWO_PI)).astype(np.int64) % width_px
    out = np.full(width_px, np.inf)
    np.minimum.at(out, column, np.minimum(r[valid], range_max_m))
    out[np.isinf(out)] = np.nan
    return out.astype(np.float32)


def scan_range_profile(scan: LaserScan, *, odom_yaw_rad: float, width_px: int) -> F32Array:
    """``range_profile`` of a ``LaserScan`` message (see there)."""
    return range_profile(
        np.frombuffer(scan.ranges_m, dtype="<f4"), angle_min_rad=scan.angle_min_rad,
        angle_increment_rad=scan.angle_increment_rad, range_min_m=scan.range_min_m,
        range_max_m=scan.range_max_m, odom_yaw_rad=odom_yaw_rad, width_px=width_px,
    )


def profile_agreement(query: npt.ArrayLike, stored: npt.ArrayLike, *, shifts_px: npt.ArrayLike,
                      tolerance_m: float, tolerance_fraction: float, min_overlap: float) -> tuple[float, int]:
    """How much of two range profiles agree, at the best of a few column shifts.

    At shift ``s``, bin ``c`` of ``roll(query, s)`` is compared with bin ``c`` of ``stored`` (the
    shift convention of ``views``: ``roll(query_panorama, s)`` matches the stored panorama). Two
    ranges agree when ``|a - b| <= tolerance_m + tolerance_fraction * min(a, b)``; the agreement is
    the share of bins known in both profiles that agree. The share is robust: a person walking by,
    a depth edge sliding over a few bins or dropped beams change it by their share only.

    Args:
        query: Shape (W,) range profile, metres, NaN unknown.
        stored: Shape (W,) range profile, metres, NaN unknown.
        shifts_px: Shape (m,) integer column shifts to try (m >= 1).
        tolerance_m: Absolute range tolerance, metres.
        tolerance_fraction: Relative range tolerance (of the shorter range).
        min_overlap: Smallest share of the W bins that must be known in both profiles.

    Returns:
        ``(agreement, shift_px)``: the best share in [0, 1] and the shift it was found at;
        ``(nan, 0)`` when, at every shift, fewer than ``min_overlap * W`` bins are known in both
        (the profiles cannot say).

    Raises:
        ValueError: if the profiles differ in length or no shift is given.

    Examples:
        >>> import numpy as np
        >>> a = np.linspace(1.0, 4.0, 64, dtype=np.float32)
        >>> profile_agreement(np.roll(a, -3), a, shifts_px=[-4, 0, 3], tolerance_m=0.1,
        ...                   tolerance_fraction=0.05, min_overlap=0.5)
        (1.0, 3)
    """
    q = np.asarray(query, dtype=np.float32)
    s = np.asarray(stored, dtype=np.float32)
    if q.shape != s.shape or q.ndim != 1:
        raise ValueError(f"range profiles must be equal 1-D shapes, got {q.shape} and {s.shape}")
    shifts = np.asarray(shifts_px, dtype=np.int64).reshape(1, -1)
    agreement, best = profile_agreements(q, s[None], shifts_px=shifts, tolerance_m=tolerance_m,
                                         tolerance_fraction=tolerance_fraction, min_overlap=min_overlap)
    return float(agreement[0]), int(best[0])


def profile_agreements(query: npt.ArrayLike, stored: npt.ArrayLike, *, shifts_px: npt.ArrayLike,
                       tolerance_m: float, tolerance_fraction: float, min_overlap: float
                       ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """``profile_agreement`` of one query against k stored profiles, each with its own shifts.

    Args:
        query: Shape (W,) range profile, metres, NaN unknown.
        stored: Shape (k, W) range profiles, metres, NaN unknown.
        shifts_px: Shape (k, m) integer column shifts to try per stored profile (m >= 1).
        tolerance_m: Absolute range tolerance, metres.
        tolerance_fraction: Relative range tolerance (of the shorter range).
        min_overlap: Smallest share of the W bins that must be known in both profiles.

    Returns:
        ``(agreement, shift_px)``, shapes (k,) float64 and (k,) int64: per stored profile the best
        share and its shift; NaN and 0 where the profiles cannot say (see ``profile_agreement``).

    Raises:
        ValueError: on mismatched shapes or no shift.
    """
    q = np.asarray(query, dtype=np.float32)
    s = np.asarray(stored, dtype=np.float32)
    shifts = np.asarray(shifts_px, dtype=np.int64)
    if q.ndim != 1 or s.ndim != 2 or s.shape[1] != q.size:
        raise ValueError(f"expected a (W,) query and (k, W) stored profiles, got {q.shape} and {s.shape}")
    if shifts.ndim != 2 or shifts.shape[0] != s.shape[0] or shifts.shape[1] == 0:
        raise ValueError(f"expected ({s.shape[0]}, m >= 1) shifts, got {shifts.shape}")
    width = q.size
    index = (np.arange(width)[None, None, :] - shifts[:, :, None]) % width
    rolled = q[index]
    reference = s[:, None, :]
    known = ~np.isnan(rolled) & ~np.isnan(reference)
    with np.errstate(invalid="ignore"):
        close = np.abs(rolled - reference) <= tolerance_m + tolerance_fraction * np.fmin(rolled, reference)
    counts = known.sum(axis=2)
    share = np.where(counts >= max(1.0, min_overlap * width), (close & known).sum(axis=2) / np.maximum(counts, 1),
                     -1.0)
    best = share.argmax(axis=1)
    rows = np.arange(s.shape[0])
    agreement = share[rows, best]
    return np.where(agreement >= 0, agreement, np.nan), np.where(agreement >= 0, shifts[rows, best], 0)


def best_profile_match(query: npt.ArrayLike, stored: npt.ArrayLike, max_shift_px: int, config: ViewMemoryConfig
                       ) -> tuple[int, float, int] | None:
    """The stored profile that agrees best with ``query`` at any shift within ``+-max_shift_px``.

    The views of a rig without cameras (``views.ViewMemory.match_profile``).

    Args:
        query: Shape (W,) range profile, metres, NaN unknown.
        stored: Shape (k, W) range profiles.
        max_shift_px: Largest column shift tried either way (the heading window).
        config: ``range_tolerance_m``, ``range_tolerance_fraction``, ``range_min_overlap``.

    Returns:
        ``(index, agreement, shift_px)`` of the best (the first of equals), or None when no stored
        profile can be compared (none, or too few bins known in both).
    """
    s = np.asarray(stored, dtype=np.float32)
    if s.shape[0] == 0:
        return None
    window = np.arange(-max_shift_px, max_shift_px + 1)[None, :]
    agreement, shifts = profile_agreements(query, s, shifts_px=np.repeat(window, s.shape[0], axis=0),
                                           tolerance_m=config.range_tolerance_m,
                                           tolerance_fraction=config.range_tolerance_fraction,
                                           min_overlap=config.range_min_overlap)
    known = np.where(np.isnan(agreement), -1.0, agreement)
    best = int(np.argmax(known))
    if known[best] < 0:
        return None
    return best, float(known[best]), int(shifts[best])
