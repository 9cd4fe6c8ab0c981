"""The view memory: which stored view is this panorama, and is it a new one?

Pure: no I/O, no clock, no logging (``storage`` saves and loads it). The memory holds one
world-aligned grayscale panorama per view, with the lidar range profile taken at the same spot
when there was a scan; a view's id is its index, so ids are 0, 1, 2, ... in creation order and
never change.

Matching runs in three stages; the prefilter keeps it fast with many views:

1. **Coarse prefilter.** Every view has a descriptor: its panorama downsampled (INTER_AREA) to
   ``descriptor_height_px x descriptor_width_px``, minus its mean, divided by its norm. A query's
   descriptor is rolled over the circular shifts allowed by ``max_heading_offset_rad`` and one
   matrix product scores every view at every shift (normalised cross-correlation); the ``top_k``
   views go on.
2. **Exact SSIM.** For each candidate the full-resolution circular cross-correlation (FFT along
   columns, summed over rows) finds the best column shift within the allowed window; SSIM
   (wrapped columns, see ``ssim``) is evaluated at that shift.
3. **Range check.** A view stored with a lidar range profile (``profiles``) accepts a query that
   has one only if the two profiles agree on at least ``range_agreement_threshold`` of their bins
   at the panorama's shift (give or take ``range_shift_slack_px``). Among the candidates above the
   SSIM threshold that pass it, the highest ``SSIM * agreement`` wins; where the profiles cannot
   say, the agreement counts as ``range_agreement_threshold``, so a geometrically confirmed view
   is preferred to an unconfirmed one that looks as alike. Appearance is similar over metres of
   a repeated aisle (SSIM 0.84 at 0.1 m, still 0.73 at p90 for 1 m); ranges to racks and walls
   1-3 m away are not, so the check is what keeps two aisle neighbours 1 m apart two views
   (``benchmarks.perception``: precision 0.50 -> 0.97-1.0 on ``warehouse_large``).

A view without a profile (added without a scan, or restored from a format-1 file) and a query
without one (no scan, ``ViewQuery`` images, ``match_strip``) are matched on appearance alone.
A rig without cameras has views of range profiles alone (``observe_profile``: stored with a blank
panorama, matched by the share of agreeing bins in the heading window). A rig whose cameras do
not go all around gives partial panoramas (``panorama.project_rig`` fills the columns no camera
sees along each row), matched like any other.

A residual shift of ``s`` columns means ``roll(query, s, axis=1)`` matches the stored view: the
odometry yaw now exceeds the yaw at which the view was stored by ``heading_offset_rad =
2*pi*s/width_px`` (subtract it from the odometry yaw to agree with the stored view's frame).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from schemas.geometry import wrap_angle
from services.perception.config import ViewMemoryConfig
from services.perception.errors import ImageShapeError, ProfileShapeError
from services.perception.profiles import best_profile_match, profile_agreements
from services.perception.ssim import CROP_PX, ssim_from_stats, ssim_stats

U8Array = npt.NDArray[np.uint8]
F32Array = npt.NDArray[np.float32]

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True, slots=True)
class ViewMatchResult:
    """The outcome of matching one panorama against the memory.

    Attributes:
        view_id: The matched (or, for ``observe``, the new) view; -1 when nothing is stored or,
            for ``match``, nothing scores above the threshold.
        score: SSIM of the best stored view, in [-1, 1]; 0.0 when nothing is stored.
        is_new_view: Whether ``observe`` stored the panorama as a new view.
        shift_px: Column shift that aligns the query onto the matched view.
        heading_offset_rad: ``2*pi*shift_px/width_px`` wrapped to (-pi, pi].
        best_view_id: The best-scoring stored view whatever the threshold, -1 if none.
        range_agreement: Share of range-profile bins that agree with the returned view (matched,
            else best); NaN when the range check did not apply.
    """

    view_id: int
    score: float
    is_new_view: bool = False
    shift_px: int = 0
    heading_offset_rad: float = 0.0
    best_view_id: int = -1
    range_agreement: float = float("nan")


def shift_to_heading(shift_px: int, width_px: int) -> float:
    """Column shift to a heading offset in radians, wrapped to (-pi, pi]."""
    a = TWO_PI * shift_px / width_px
    return wrap_angle(a)


class ViewMemory:
    """Stored panoramas with their coarse descriptors and range profiles (grown by ``add``, ids = indices).

    Args:
        config: Thresholds, heading window, descriptor size, prefilter width and range check.
        height_px: Panorama height every view has.
        width_px: Panorama width every view has (and the number of range-profile bins).
        panoramas: Optional (n, height_px, width_px) uint8 views to start with (ids 0..n-1).
        profiles: Optional (n, width_px) float32 range profiles of those views, metres, NaN
            unknown (a row of NaN: that view has none); None: no view has one.

    Raises:
        ImageShapeError: if the descriptor is larger than the panorama.
        ProfileShapeError: if ``profiles`` is not (n, width_px).

    Examples:
        >>> import numpy as np
        >>> from services.perception.config import ViewMemoryConfig
        >>> memory = ViewMemory(ViewMemoryConfig(), height_px=48, width_px=256)
        >>> pano = np.random.default_rng(0).integers(0, 255, (48, 256), dtype=np.uint8)
        >>> memory.observe(pano).is_new_view, memory.observe(pano).view_id
        (True, 0)
    """

    def __init__(self, config: ViewMemoryConfig, *, height_px: int, width_px: int,
                 panoramas: npt.NDArray[np.uint8] | None = None, profiles: npt.ArrayLike | None = None):
        if config.descriptor_width_px > width_px or config.descriptor_height_px > height_px:
            raise ImageShapeError(
                f"descriptor {config.descriptor_height_px}x{config.descriptor_width_px} is larger than the "
                f"panorama {height_px}x{width_px}"
            )
        self.config = config
        self.height_px = height_px
        self.width_px = width_px
        self._size = 0
        self._panoramas = np.zeros((16, height_px, width_px), np.uint8)
        dim = config.descriptor_height_px * config.descriptor_width_px
        self._descriptors = np.zeros((16, dim), np.float32)
        self._profiles = np.full((16, width_px), np.nan, np.float32)
        if panoramas is None and profiles is not None:
            raise ProfileShapeError("profiles were given without the panoramas they belong to")
        if panoramas is not None:
            n = len(panoramas)
            rows = None if profiles is None else np.asarray(profiles, dtype=np.float32)
            if rows is not None and rows.shape != (n, width_px):
                raise ProfileShapeError(f"profiles are {rows.shape}, expected ({n}, {width_px}) for {n} panoramas")
            for i, pano in enumerate(panoramas):
                self.add(pano, None if rows is None else rows[i])

    def __len__(self) -> int:
        return self._size

    @property
    def max_shift_px(self) -> int:
        """Largest residual column shift searched in world-aligned matching."""
        return min(self.width_px // 2, round(self.config.max_heading_offset_rad * self.width_px / TWO_PI))

    def panoramas(self) -> U8Array:
        """All stored panoramas, (n, height_px, width_px) uint8, read-only view."""
        out = self._panoramas[: self._size]
        out.flags.writeable = False
        return out

    def panorama(self, view_id: int) -> U8Array:
        """The stored panorama of ``view_id``, (height_px, width_px) uint8, read-only view."""
        if not 0 <= view_id < self._size:
            raise IndexError(f"view {view_id} does not exist ({self._size} views)")
        return self.panoramas()[view_id]

    def profiles(self) -> F32Array:
        """All stored range profiles, (n, width_px) float32 metres (NaN unknown), read-only view."""
        out = self._profiles[: self._size]
        out.flags.writeable = False
        return out

    def has_profile(self, view_id: int) -> bool:
        """Whether ``view_id`` was stored with a range profile (at least one known bin)."""
        if not 0 <= view_id < self._size:
            raise IndexError(f"view {view_id} does not exist ({self._size} views)")
        return bool(np.isfinite(self._profiles[view_id]).any())

    def _check_profile(self, profile: npt.ArrayLike | None) -> F32Array | None:
        if profile is None:
            return None
        p = np.asarray(profile, dtype=np.float32)
        if p.shape != (self.width_px,):
            raise ProfileShapeError(f"range profile is {p.shape}, the memory holds ({self.width_px},)")
        return p if np.isfinite(p).any() else None

    def _check(self, panorama: npt.NDArray[np.uint8]) -> U8Array:
        if panorama.shape != (self.height_px, self.width_px):
            raise ImageShapeError(
                f"panorama is {panorama.shape}, the memory holds ({self.height_px}, {self.width_px})"
            )
        return np.ascontiguousarray(panorama, dtype=np.uint8)

    def descriptor(self, panorama: npt.NDArray[np.uint8]) -> F32Array:
        """The coarse descriptor, (descriptor_height_px, descriptor_width_px) float32, zero mean, unit norm."""
        small = cv2.resize(np.asarray(panorama, np.float32),
                           (self.config.descriptor_width_px, self.config.descriptor_height_px),
                           interpolation=cv2.INTER_AREA)
        small -= small.mean()
        norm = float(np.linalg.norm(small))
        return small / norm if norm > 1e-6 else np.zeros_like(small)

    def add(self, panorama: npt.NDArray[np.uint8], profile: npt.ArrayLike | None = None) -> int:
        """Store ``panorama`` (and its range profile) as a new view and return its id (the next index).

        Args:
            panorama: World-aligned (height_px, width_px) uint8 panorama.
            profile: Its (width_px,) range profile, metres, NaN unknown (``profiles``), aligned
                with the same odometry yaw; None when there is no scan.

        Raises:
            ImageShapeError: on a panorama of another size.
            ProfileShapeError: on a profile of another length.
        """
        pano = self._check(panorama)
        prof = self._check_profile(profile)
        if self._size == self._panoramas.shape[0]:
            cap = 2 * self._size
            self._panoramas = np.concatenate([self._panoramas, np.zeros_like(self._panoramas)])[:cap]
            self._descriptors = np.concatenate([self._descriptors, np.zeros_like(self._descriptors)])[:cap]
            self._profiles = np.concatenate([self._profiles, np.full_like(self._profiles, np.nan)])[:cap]
        self._panoramas[self._size] = pano
        self._descriptors[self._size] = self.descriptor(pano).ravel()
        self._profiles[self._size] = np.nan if prof is None else prof
        self._size += 1
        return self._size - 1

    def coarse_scores(self, panorama: npt.NDArray[np.uint8], *, full_rotation: bool = False
                      ) -> tuple[F32Array, npt.NDArray[np.int64]]:
        """Descriptor correlation of ``panorama`` with every view at its best allowed shift.

        Args:
            panorama: (height_px, width_px) uint8.
            full_rotation: Search every shift (unknown heading) instead of the heading window.

        Returns:
            ``(scores, shifts_px)``: shape (n,) best normalised cross-correlation and (n,) the
            full-resolution column shift it was found at.
        """
        wd = self.config.descriptor_width_px
        step = self.width_px / wd
        if full_rotation:
            shifts = np.arange(-(wd // 2), wd - wd // 2)
        else:
            reach = math.ceil(self.max_shift_px / step)
            shifts = np.arange(-reach, reach + 1)
        q = self.descriptor(panorama)
        stored = self._descriptors[: self._size]
        # One matrix-vector product per shift: steadier than one threaded GEMM on a busy machine.
        scores = np.stack([stored @ np.roll(q, int(s), axis=1).ravel() for s in shifts], axis=1)
        best = scores.argmax(axis=1)
        return scores[np.arange(self._size), best], np.rint(shifts[best] * step).astype(np.int64)

    def match(self, panorama: npt.NDArray[np.uint8], *, profile: npt.ArrayLike | None = None,
              full_rotation: bool = False) -> ViewMatchResult:
        """The best stored view for ``panorama`` (view_id -1 if none passes the SSIM threshold and range check).

        Args:
            panorama: World-aligned (height_px, width_px) uint8 panorama.
            profile: Its (width_px,) range profile (``profiles``), aligned with the same odometry
                yaw; None matches on appearance alone.
            full_rotation: Search all headings for the panorama (its alignment is unknown); the
                profile, aligned by odometry, is then compared within the heading window.

        Returns:
            The match; ``best_view_id`` (highest SSIM) and ``score`` (SSIM of the matched view,
            else of ``best_view_id``) are set even when nothing matches.

        Raises:
            ImageShapeError: on a panorama of another size.
            ProfileShapeError: on a profile of another length.
        """
        pano = self._check(panorama)
        prof = self._check_profile(profile)
        if self._size == 0:
            return ViewMatchResult(view_id=-1, score=0.0)
        coarse, _coarse_shift = self.coarse_scores(pano, full_rotation=full_rotation)
        k = min(self.config.top_k, self._size)
        candidates = np.argpartition(-coarse, k - 1)[:k] if k < self._size else np.arange(self._size)
        window = self.width_px // 2 if full_rotation else self.max_shift_px
        fine_shift = self._fine_shifts(pano, candidates, window)
        agreements = self._agreements(prof, candidates, fine_shift, full_rotation=full_rotation)
        # A candidate the profiles cannot judge ranks as if it barely passed the range check.
        neutral = self.config.range_agreement_threshold or 1.0
        query = ssim_stats(pano, wrap=True)
        best = (-2.0, -1, 0, math.nan)
        accepted = (-math.inf, -1, 0, math.nan, 0.0)
        for view_id, shift, agreement in zip(candidates.tolist(), fine_shift.tolist(), agreements.tolist(),
                                             strict=True):
            # SSIM(roll(query, s), view) == SSIM(query, roll(view, -s)) with wrapped columns.
            stored = ssim_stats(np.roll(self._panoramas[view_id], -shift, axis=1), wrap=True)
            score = ssim_from_stats(query, stored, crop=CROP_PX)
            if score > best[0]:
                best = (score, view_id, shift, agreement)
            if score <= self.config.new_view_threshold:
                continue
            if not math.isnan(agreement) and agreement < self.config.range_agreement_threshold:
                continue
            rank = score * (neutral if math.isnan(agreement) else agreement)
            if rank > accepted[0]:
                accepted = (rank, view_id, shift, agreement, score)
        if accepted[1] >= 0:
            _rank, view_id, shift, agreement, score = accepted
            return ViewMatchResult(view_id=view_id, score=float(score), shift_px=int(shift),
                                   heading_offset_rad=shift_to_heading(shift, self.width_px), best_view_id=best[1],
                                   range_agreement=agreement)
        score, view_id, shift, agreement = best
        return ViewMatchResult(view_id=-1, score=float(score), shift_px=int(shift),
                               heading_offset_rad=shift_to_heading(shift, self.width_px), best_view_id=view_id,
                               range_agreement=agreement)

    def _agreements(self, profile: F32Array | None, candidates: npt.NDArray[np.int64],
                    shifts_px: npt.NDArray[np.int64], *, full_rotation: bool) -> npt.NDArray[np.float64]:
        """Range-profile agreement of ``profile`` with each candidate near its shift, (k,); NaN: cannot say."""
        cfg = self.config
        out = np.full(candidates.size, np.nan)
        if profile is None or cfg.range_agreement_threshold <= 0:
            return out
        stored = self._profiles[candidates]
        has = np.isfinite(stored).any(axis=1)
        if not has.any():
            return out
        if full_rotation:
            window = np.arange(-self.max_shift_px, self.max_shift_px + 1)[None, :]
            shifts = np.broadcast_to(window, (int(has.sum()), window.size))
        else:
            slack = np.arange(-cfg.range_shift_slack_px, cfg.range_shift_slack_px + 1)[None, :]
            shifts = shifts_px[has][:, None] + slack
        out[has], _shift = profile_agreements(profile, stored[has], shifts_px=shifts,
                                              tolerance_m=cfg.range_tolerance_m,
                                              tolerance_fraction=cfg.range_tolerance_fraction,
                                              min_overlap=cfg.range_min_overlap)
        return out

    def _fine_shifts(self, pano: U8Array, candidates: npt.NDArray[np.int64], window: int
                     ) -> npt.NDArray[np.int64]:
        """Best circular shift per candidate within ``[-window, window]`` by FFT cross-correlation."""
        q = pano.astype(np.float32)
        q -= q.mean()
        stored = self._panoramas[candidates].astype(np.float32)
        stored -= stored.mean(axis=(1, 2), keepdims=True)
        spectrum = np.conj(np.fft.rfft(q, axis=1))[None] * np.fft.rfft(stored, axis=2)
        corr = np.fft.irfft(spectrum.sum(axis=1), n=self.width_px, axis=1)
        offsets = np.arange(-window, window + 1)
        best = corr[:, offsets % self.width_px].argmax(axis=1)
        return offsets[best]

    def observe(self, panorama: npt.NDArray[np.uint8], *, profile: npt.ArrayLike | None = None) -> ViewMatchResult:
        """Match ``panorama``; store it (with ``profile``) as a new view when nothing matches.

        Args:
            panorama: World-aligned (height_px, width_px) uint8 panorama.
            profile: Its (width_px,) range profile, or None (appearance alone, stored without one).

        Returns:
            The matched view, or the new view with ``is_new_view=True`` (``score`` stays the best
            SSIM found before adding, 0.0 for the first view).
        """
        result = self.match(panorama, profile=profile)
        if result.view_id >= 0:
            return result
        new_id = self.add(panorama, profile)
        return ViewMatchResult(view_id=new_id, score=result.score, is_new_view=True,
                               best_view_id=result.best_view_id, range_agreement=result.range_agreement)

    def match_profile(self, profile: npt.ArrayLike) -> ViewMatchResult:
        """The stored view whose range profile best agrees with ``profile`` (a rig without cameras).

        ``profiles.best_profile_match`` over the views that have a profile, within the heading
        window; it matches at or above ``profile_view_threshold`` (``score``: the agreement).

        Raises:
            ProfileShapeError: on a profile of another length.
        """
        prof = self._check_profile(profile)
        ids = np.flatnonzero(np.isfinite(self._profiles[: self._size]).any(axis=1))
        found = None if prof is None else best_profile_match(prof, self._profiles[ids], self.max_shift_px, self.config)
        if found is None:
            return ViewMatchResult(view_id=-1, score=0.0)
        index, score, shift = found
        matched = int(ids[index]) if score >= self.config.profile_view_threshold else -1
        return ViewMatchResult(view_id=matched, score=score, shift_px=shift, best_view_id=int(ids[index]),
                               heading_offset_rad=shift_to_heading(shift, self.width_px), range_agreement=score)

    def observe_profile(self, profile: npt.ArrayLike) -> ViewMatchResult:
        """``match_profile``; a profile that matches no view becomes a new one (with a blank panorama).

        Args:
            profile: World-aligned (width_px,) range profile, metres, NaN unknown.

        Returns:
            The matched view, or the new one with ``is_new_view=True``; ``view_id`` -1 if the
            profile has no known bin.
        """
        result = self.match_profile(profile)
        if result.view_id >= 0 or self._check_profile(profile) is None:
            return result
        new_id = self.add(np.zeros((self.height_px, self.width_px), np.uint8), profile)
        return ViewMatchResult(view_id=new_id, score=result.score, is_new_view=True,
                               best_view_id=result.best_view_id, range_agreement=result.range_agreement)

    def match_strip(self, strip: npt.NDArray[np.uint8]) -> ViewMatchResult:
        """Which view contains a partial panorama (one camera's columns), at any heading.

        Args:
            strip: (height_px, n) uint8, ``8 <= n <= width_px``: contiguous panorama columns (for
                instance ``panorama.project_single_image``).

        Returns:
            The match against every heading; ``view_id`` -1 at or below the threshold.
        """
        ranked = self.strip_candidates(strip)
        if not ranked:
            return ViewMatchResult(view_id=-1, score=0.0)
        best = ranked[0]
        matched = best.view_id if best.score > self.config.new_view_threshold else -1
        return ViewMatchResult(view_id=matched, score=best.score, shift_px=best.shift_px,
                               heading_offset_rad=best.heading_offset_rad, best_view_id=best.view_id)

    def strip_candidates(self, strip: npt.NDArray[np.uint8], *, top_k: int | None = None) -> list[ViewMatchResult]:
        """The views that best contain a partial panorama at any heading, best SSIM first.

        The coarse prefilter (normalised cross-correlation of the strip's descriptor with every
        view's, at every offset) keeps ``top_k`` views (default ``config.top_k``); each gets the
        exact SSIM at the best column offset near its coarse one.

        Args:
            strip: (height_px, n) uint8, ``2 * CROP_PX < n <= width_px``: contiguous panorama columns.
            top_k: How many views to rank.

        Returns:
            Up to ``top_k`` results (``view_id`` and ``best_view_id`` the view, ``score`` its SSIM,
            ``shift_px`` the column where the strip starts in it); empty with no view stored.

        Raises:
            ImageShapeError: the strip is not of the memory's height or too narrow or wide.
        """
        height, n_cols = strip.shape
        if height != self.height_px or not 2 * CROP_PX < n_cols <= self.width_px:
            raise ImageShapeError(f"strip is {strip.shape}, expected ({self.height_px}, 11..{self.width_px})")
        if self._size == 0:
            return []
        hd, wd = self.config.descriptor_height_px, self.config.descriptor_width_px
        step = self.width_px / wd
        n_small = max(1, round(n_cols / step))
        small = cv2.resize(strip.astype(np.float32), (n_small, hd), interpolation=cv2.INTER_AREA)
        small -= small.mean()
        small /= max(float(np.linalg.norm(small)), 1e-6)
        views = self._descriptors[: self._size].reshape(self._size, hd, wd)
        ext = np.concatenate([views, views[:, :, : n_small - 1]], axis=2)
        windows = np.lib.stride_tricks.sliding_window_view(ext, n_small, axis=2)[:, :, :wd]
        num = np.einsum("nhwk,hk->nw", windows, small)
        total = windows.sum(axis=(1, 3))
        energy = np.einsum("nhwk,nhwk->nw", windows, windows) - total * total / (hd * n_small)
        ncc = num / np.sqrt(np.maximum(energy, 1e-12))
        best_offset = ncc.argmax(axis=1)
        coarse = ncc[np.arange(self._size), best_offset]
        k = min(top_k or self.config.top_k, self._size)
        candidates = np.argpartition(-coarse, k - 1)[:k] if k < self._size else np.arange(self._size)
        query = ssim_stats(strip, wrap=False)
        reach = math.ceil(step)
        cols = np.arange(n_cols)
        out = []
        for view_id in candidates.tolist():
            centre = round(best_offset[view_id] * step)
            best = (-2.0, 0)
            for offset in range(centre - reach, centre + reach + 1):
                window = self._panoramas[view_id][:, (offset + cols) % self.width_px]
                score = ssim_from_stats(query, ssim_stats(window, wrap=False))
                if score > best[0]:
                    best = (score, offset % self.width_px)
            out.append(ViewMatchResult(view_id=view_id, score=float(best[0]), shift_px=best[1],
                                       best_view_id=view_id))
        return sorted(out, key=lambda r: (-r.score, r.view_id))

    def candidates(self, panorama: npt.NDArray[np.uint8], *, top_k: int | None = None) -> list[ViewMatchResult]:
        """The views that best match a panorama of unknown heading, best SSIM first (appearance only).

        Args:
            panorama: (height_px, width_px) uint8, any heading.
            top_k: How many views the coarse prefilter keeps (default ``config.top_k``).

        Returns:
            Up to ``top_k`` results (``view_id`` the view, ``score`` its SSIM at the best rotation,
            ``shift_px`` / ``heading_offset_rad`` that rotation); empty with no view stored.

        Raises:
            ImageShapeError: on a panorama of another size.
        """
        pano = self._check(panorama)
        if self._size == 0:
            return []
        coarse, _shift = self.coarse_scores(pano, full_rotation=True)
        k = min(top_k or self.config.top_k, self._size)
        chosen = np.argpartition(-coarse, k - 1)[:k] if k < self._size else np.arange(self._size)
        shifts = self._fine_shifts(pano, chosen, self.width_px // 2)
        query = ssim_stats(pano, wrap=True)
        out = []
        for view_id, shift in zip(chosen.tolist(), shifts.tolist(), strict=True):
            stored = ssim_stats(np.roll(self._panoramas[view_id], -shift, axis=1), wrap=True)
            out.append(ViewMatchResult(view_id=view_id, score=float(ssim_from_stats(query, stored, crop=CROP_PX)),
                                       shift_px=int(shift), heading_offset_rad=shift_to_heading(shift, self.width_px),
                                       best_view_id=view_id))
        return sorted(out, key=lambda r: (-r.score, r.view_id))
