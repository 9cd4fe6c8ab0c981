"""Structural similarity (SSIM) with OpenCV Gaussian filtering, for small grayscale images.

Pure: arrays in, numbers out. Wang et al. 2004, "Image quality assessment: from error visibility
to structural similarity", eq. 13, with an 11x11 Gaussian window (sigma 1.5), C1 = (0.01 L)^2,
C2 = (0.03 L)^2, L = 255 and population (not sample) variances. The mean SSIM is taken over the
map without a ``crop``-pixel border where the filter reads padding (reflected edges); with
``wrap=True`` the columns wrap around (a 360-degree panorama) and only rows are cropped.
It equals ``skimage.metrics.structural_similarity(x, y, data_range=255, gaussian_weights=True,
sigma=1.5, use_sample_covariance=False)`` on the non-wrapped case (MEASURED.md section 7).

``ssim_stats`` precomputes the per-image terms once so that one image can be compared with many,
and at many circular shifts (``shift``), for one filter pass per comparison.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

F32Array = npt.NDArray[np.float32]

KERNEL_PX = 11
SIGMA_PX = 1.5
CROP_PX = (KERNEL_PX - 1) // 2
DATA_RANGE = 255.0
C1 = (0.01 * DATA_RANGE) ** 2
C2 = (0.03 * DATA_RANGE) ** 2


def gaussian_filter(image: F32Array, *, wrap: bool = False) -> F32Array:
    """The 11x11, sigma 1.5 Gaussian filter of a float32 (H, W) image, reflected edges.

    Args:
        image: Shape (H, W) float32.
        wrap: Treat columns as circular (360-degree panorama) instead of reflecting them.

    Returns:
        Shape (H, W) float32.
    """
    if not wrap:
        return np.asarray(cv2.GaussianBlur(image, (KERNEL_PX, KERNEL_PX), SIGMA_PX, borderType=cv2.BORDER_REFLECT),
                          dtype=np.float32)
    pad = CROP_PX
    padded = cv2.copyMakeBorder(image, 0, 0, pad, pad, cv2.BORDER_WRAP)
    blurred = cv2.GaussianBlur(padded, (KERNEL_PX, KERNEL_PX), SIGMA_PX, borderType=cv2.BORDER_REFLECT)
    return np.asarray(blurred[:, pad:-pad], dtype=np.float32)


@dataclass(frozen=True, slots=True)
class SsimStats:
    """Per-image SSIM terms: the image, its local mean and local variance (all (H, W) float32)."""

    image: F32Array
    mean: F32Array
    var: F32Array
    wrap: bool


def ssim_stats(image: npt.NDArray[np.generic], *, wrap: bool = False) -> SsimStats:
    """Precompute the local statistics of ``image`` (any real dtype, (H, W), values 0-255)."""
    x = np.ascontiguousarray(image, dtype=np.float32)
    mean = gaussian_filter(x, wrap=wrap)
    var = np.asarray(gaussian_filter(x * x, wrap=wrap) - mean * mean, dtype=np.float32)
    return SsimStats(image=x, mean=mean, var=var, wrap=wrap)


def _crop(m: F32Array, wrap: bool, crop: int) -> F32Array:
    if crop <= 0:
        return m
    if wrap:
        return m[crop:-crop]
    return m[crop:-crop, crop:-crop]


def ssim_from_stats(a: SsimStats, b: SsimStats, *, shift: int = 0, crop: int = CROP_PX) -> float:
    """Mean SSIM between ``roll(a, shift, axis=1)`` and ``b`` from precomputed statistics.

    Args:
        a: Statistics of the first image.
        b: Statistics of the second image, same shape and ``wrap``.
        shift: Circular column shift applied to ``a`` (wrap mode only; 0 otherwise).
        crop: Border rows (and columns unless wrapped) left out of the mean.

    Returns:
        SSIM in [-1, 1]; 1 for identical images.

    Raises:
        ValueError: on different shapes, mixed wrap modes, or a shift without wrap.
    """
    if a.image.shape != b.image.shape or a.wrap != b.wrap:
        raise ValueError(f"SSIM needs equal shapes and modes, got {a.image.shape}/{a.wrap} and "
                         f"{b.image.shape}/{b.wrap}")
    if shift and not a.wrap:
        raise ValueError(f"a column shift ({shift}) needs wrap=True")
    if shift:
        x, mx, vx = (np.roll(t, shift, axis=1) for t in (a.image, a.mean, a.var))
    else:
        x, mx, vx = a.image, a.mean, a.var
    my, vy = b.mean, b.var
    cov = gaussian_filter(x * b.image, wrap=a.wrap) - mx * my
    num = (2.0 * mx * my + C1) * (2.0 * cov + C2)
    den = (mx * mx + my * my + C1) * (vx + vy + C2)
    return float(_crop(np.asarray(num / den, dtype=np.float32), a.wrap, crop).mean())


def ssim(x: npt.NDArray[np.generic], y: npt.NDArray[np.generic], *, wrap: bool = False,
         crop: int = CROP_PX) -> float:
    """Mean SSIM of two equal-size grayscale images (values 0-255).

    Args:
        x: Shape (H, W).
        y: Shape (H, W).
        wrap: Columns are circular (panoramas).
        crop: Border left out of the mean.

    Returns:
        SSIM in [-1, 1].

    Examples:
        >>> import numpy as np
        >>> img = np.arange(48 * 64, dtype=np.uint8).reshape(48, 64)
        >>> round(ssim(img, img), 6)
        1.0
    """
    return ssim_from_stats(ssim_stats(x, wrap=wrap), ssim_stats(y, wrap=wrap), crop=crop)
