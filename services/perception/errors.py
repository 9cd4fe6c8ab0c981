"""Errors the perception service raises on purpose."""

from __future__ import annotations

from schemas.errors import CogmapError


class PerceptionError(CogmapError):
    """Base class of every perception error."""


class PanoramaError(PerceptionError):
    """The camera frames could not be turned into a panorama."""


class StitchingFailed(PanoramaError):
    """OpenCV's feature-based stitcher gave no panorama; ``status`` is its ``Stitcher_*`` code."""

    def __init__(self, status: int, image_count: int):
        names = {1: "ERR_NEED_MORE_IMGS", 2: "ERR_HOMOGRAPHY_EST_FAIL", 3: "ERR_CAMERA_PARAMS_ADJUST_FAIL"}
        super().__init__(
            f"cv2.Stitcher failed on {image_count} image(s) with status {status} "
            f"({names.get(status, 'unknown')}); tiny or texture-poor images have too few features"
        )
        self.status = status
        self.image_count = image_count


class ImageShapeError(PerceptionError):
    """An image or panorama has a size the operation cannot use; the message names both sizes."""


class ProfileShapeError(PerceptionError):
    """A lidar range profile's length differs from the view memory's panorama width."""


class ScanError(PerceptionError):
    """A laser scan cannot be interpreted (no beam, bad geometry)."""


class StorageError(PerceptionError):
    """The saved view memory is missing fields, corrupt, or made with another canvas size."""
