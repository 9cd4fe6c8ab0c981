"""The look log: every panorama perception took, where the belief placed it, and goal pictures matched against it.

Pure: no I/O, no clock, no logging (``storage`` saves and loads it). The view memory (``views``)
keeps one panorama per *distinct* view, which is what the belief needs; a view spans a few square
metres (measured on warehouse_large: 73 views for 237 m², a goal picture's best view lies within
1 m of it in 56 % of the cases). A goal picture needs the finer grain of every look: the log keeps
each observation's grey panorama (the one the view memory saw) and its colour panorama (CIE
L*a*b*, ``panorama.project_rig_lab``), the observation step, the view id perception gave it and
the place the belief put it at (``annotate``, from the ``BeliefState`` of that step; -1 until the
belief says, or when it was not localised).

Matching a goal picture (``match``): a front camera image is projected onto the canvas
(``panorama.project_single_lab``) and searched at every heading, a panorama at every rotation.
The grey panoramas rank the looks (the view memory's coarse prefilter and SSIM, ``ViewMemory``
over the looks), then the colour SSIM re-scores the best ``top_k`` at the grey shift: the mean of
the SSIM of L* and of a* and b* scaled by ``chroma_gain`` (hue tells racks of equal brightness
apart; measured on warehouse_large, the best look is within 1 m of a front picture in 78 % of the
cases against 65 % in grey, 90 % against 78 % for a panorama). A score alone says little
(a front picture of a rack face matches every rack face): what tells is how much better a look
matches than the best look farther than ``distinct_m`` from it (the *gap*). The score and the gap
are mapped to the probability that the look was taken within 1 m of the picture by a logistic
``1 / (1 + exp(-(a + b * score + c * gap)))`` measured by ``cogmap bench recognition``
(``LookConfig.*_calibration``; on warehouse_large the area under the ROC curve is 0.65 with the
score alone and 0.90 with the gap). One candidate per place (its best look).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from services.perception.config import LookConfig, ViewMemoryConfig
from services.perception.errors import ImageShapeError
from services.perception.ssim import CROP_PX, ssim_from_stats, ssim_stats
from services.perception.views import ViewMatchResult, ViewMemory

U8Array = npt.NDArray[np.uint8]


@dataclass(frozen=True, slots=True)
class LookMatch:
    """One look compared with a goal picture.

    Attributes:
        index: The look's index in the log.
        step: Its observation step.
        place_id: The belief's place at that step, -1 if unknown.
        view_id: Its view id, -1 if none.
        score: Colour SSIM at the best heading, [-1, 1].
        grey_score: Grey SSIM at that heading.
        gap: ``score`` minus the best score of a look farther than ``distinct_m`` (``gaps``).
        probability: Calibrated probability that the look was taken within 1 m of the picture.
    """

    index: int
    step: int
    place_id: int
    view_id: int
    score: float
    grey_score: float
    gap: float
    probability: float


@dataclass(frozen=True, slots=True)
class GoalPicture:
    """A goal picture on the canvas: a strip of columns (one camera) or a whole panorama, grey and colour.

    Attributes:
        grey: (height_px, n) uint8.
        lab: (height_px, n, 3) uint8, L*a*b*.
        is_panorama: ``n`` is the whole canvas width (columns wrap around).
    """

    grey: U8Array
    lab: U8Array
    is_panorama: bool


def _lab_stats(lab: U8Array, chroma_gain: float, wrap: bool) -> list:
    planes = lab.astype(np.float32)
    planes[:, :, 1:] = (planes[:, :, 1:] - 128.0) * chroma_gain + 128.0
    return [ssim_stats(planes[:, :, c], wrap=wrap) for c in range(3)]


def colour_ssim(a: U8Array, b: U8Array, *, chroma_gain: float, wrap: bool) -> float:
    """Mean SSIM of the L*, a* and b* planes of two equal-size L*a*b* images, chroma scaled by ``chroma_gain``."""
    sa, sb = _lab_stats(a, chroma_gain, wrap), _lab_stats(b, chroma_gain, wrap)
    crop = CROP_PX
    return float(np.mean([ssim_from_stats(x, y, crop=crop) for x, y in zip(sa, sb, strict=True)]))


def calibrated(score: float, gap: float, coefficients: tuple[float, float, float]) -> float:
    """``1 / (1 + exp(-(a + b * score + c * gap)))``: the probability of a match from its score and gap."""
    a, b, c = coefficients
    z = a + b * score + c * gap
    return float(1.0 / (1.0 + math.exp(-z))) if z > -50 else 0.0


def gaps(scores: npt.ArrayLike, xy: npt.ArrayLike, *, distinct_m: float) -> npt.NDArray[np.float64]:
    """Each score minus the best score of a look farther than ``distinct_m`` from it.

    Args:
        scores: Shape (k,), the candidates' scores.
        xy: Shape (k, 2), their positions (NaN: unknown, far from every other).
        distinct_m: Two looks farther apart than this are distinct places.

    Returns:
        Shape (k,); where no look is that far, the score minus (the lowest score - 0.05).
    """
    s = np.asarray(scores, dtype=np.float64)
    p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if s.size == 0:
        return s
    with np.errstate(invalid="ignore"):
        d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
    far = ~(d <= distinct_m)
    np.fill_diagonal(far, False)
    rival = np.where(far, s[None, :], -np.inf).max(axis=1)
    floor = s.min() - 0.05
    return s - np.where(np.isfinite(rival), rival, floor)


class LookLog:
    """Every look's grey and colour panorama, step, view and place (grown by ``add``; index = order).

    Args:
        config: Prefilter width, colour gain, calibration.
        views: The view memory's configuration (descriptor size for the grey prefilter).
        height_px: Canvas height.
        width_px: Canvas width.
    """

    def __init__(self, config: LookConfig, views: ViewMemoryConfig, *, height_px: int, width_px: int):
        self.config = config
        self.height_px = height_px
        self.width_px = width_px
        self._grey = ViewMemory(views.model_copy(update={"top_k": config.top_k}), height_px=height_px,
                                width_px=width_px)
        self._lab = np.zeros((16, height_px, width_px, 3), np.uint8)
        self.steps: list[int] = []
        self.view_ids: list[int] = []
        self.place_ids: list[int] = []
        self.xy: list[tuple[float, float]] = []

    def __len__(self) -> int:
        return len(self.steps)

    def add(self, step: int, grey: U8Array, lab: U8Array, *, view_id: int = -1, place_id: int = -1,
            xy: tuple[float, float] = (math.nan, math.nan)) -> int:
        """Log one look (its place and believed position, if known yet); returns its index.

        Raises:
            ImageShapeError: panoramas of another size than the canvas.
        """
        if lab.shape != (self.height_px, self.width_px, 3):
            raise ImageShapeError(f"colour panorama is {lab.shape}, expected ({self.height_px}, {self.width_px}, 3)")
        index = self._grey.add(grey)
        if index == self._lab.shape[0]:
            self._lab = np.concatenate([self._lab, np.zeros_like(self._lab)])
        self._lab[index] = lab
        self.steps.append(int(step))
        self.view_ids.append(int(view_id))
        self.place_ids.append(int(place_id))
        self.xy.append((float(xy[0]), float(xy[1])))
        return index

    def annotate(self, step: int, place_id: int, xy: tuple[float, float]) -> bool:
        """Set the place and believed position of the look of ``step`` (the latest such); whether there was one."""
        for i in range(len(self.steps) - 1, -1, -1):
            if self.steps[i] == step:
                self.place_ids[i] = int(place_id)
                self.xy[i] = (float(xy[0]), float(xy[1]))
                return True
            if self.steps[i] < step:
                return False
        return False

    def grey(self, index: int) -> U8Array:
        """The grey panorama of look ``index``."""
        return self._grey.panorama(index)

    def lab(self, index: int) -> U8Array:
        """The colour panorama of look ``index`` (read-only view)."""
        if not 0 <= index < len(self):
            raise IndexError(f"look {index} does not exist ({len(self)} looks)")
        out = self._lab[index]
        out.flags.writeable = False
        return out

    def _rescore(self, picture: GoalPicture, ranked: list[ViewMatchResult],
                 lab_of: list[U8Array]) -> list[tuple[int, float, float]]:
        cfg = self.config
        out = []
        cols = np.arange(picture.grey.shape[1])
        for r, lab in zip(ranked, lab_of, strict=True):
            if picture.is_panorama:
                stored = np.roll(lab, -r.shift_px, axis=1)
                score = colour_ssim(picture.lab, stored, chroma_gain=cfg.chroma_gain, wrap=True)
            else:
                window = lab[:, (r.shift_px + cols) % self.width_px]
                score = colour_ssim(picture.lab, window, chroma_gain=cfg.chroma_gain, wrap=False)
            out.append((r.view_id, score, r.score))
        return out

    def coefficients(self, kind: str) -> tuple[float, float, float]:
        """The calibration of a picture kind (``front`` or ``panorama``)."""
        return self.config.front_calibration if kind == "front" else self.config.panorama_calibration

    def match(self, picture: GoalPicture, *, kind: str) -> list[LookMatch]:
        """The looks that best match a goal picture, one per place (looks without a place each stand alone).

        Args:
            picture: The picture on the canvas.
            kind: ``"front"`` or ``"panorama"``: which calibration applies.

        Returns:
            At most ``config.candidates`` matches, best colour score first, with their probability
            (``calibrated``, the gap taken over every look the prefilter passed).
        """
        if len(self) == 0:
            return []
        ranked = (self._grey.candidates(picture.grey) if picture.is_panorama
                  else self._grey.strip_candidates(picture.grey))
        scored = self._rescore(picture, ranked, [self._lab[r.view_id] for r in ranked])
        scored.sort(key=lambda t: -t[1])
        kept: list[tuple[int, float, float]] = []
        seen: set[int] = set()
        for index, score, grey_score in scored:
            place = self.place_ids[index]
            if place >= 0 and place in seen:
                continue
            seen.add(place)
            kept.append((index, score, grey_score))
        all_xy = [self.xy[i] for i, _, _ in scored]
        all_gaps = gaps([t[1] for t in scored], all_xy, distinct_m=self.config.distinct_m)
        gap_of = {i: float(g) for (i, _, _), g in zip(scored, all_gaps, strict=True)}
        coefficients = self.coefficients(kind)
        return [LookMatch(index=i, step=self.steps[i], place_id=self.place_ids[i], view_id=self.view_ids[i],
                          score=float(score), grey_score=float(grey), gap=gap_of[i],
                          probability=calibrated(score, gap_of[i], coefficients))
                for i, score, grey in kept[: self.config.candidates]]

    def compare(self, picture: GoalPicture, index: int, *, kind: str,
                rivals: list[LookMatch] | None = None) -> LookMatch:
        """The goal picture against one look (the latest: a fresh look at a candidate place).

        Args:
            picture: The picture on the canvas.
            index: The look.
            kind: ``"front"`` or ``"panorama"``.
            rivals: The picture's matches (``match``): the gap is taken against those farther than
                ``distinct_m`` from the look (none: against nothing, a gap of 0.05).
        """
        if not 0 <= index < len(self):
            raise IndexError(f"look {index} does not exist ({len(self)} looks)")
        single = ViewMemory(self._grey.config, height_px=self.height_px, width_px=self.width_px,
                            panoramas=self.grey(index)[None])
        ranked = single.candidates(picture.grey) if picture.is_panorama else single.strip_candidates(picture.grey)
        [(_i, score, grey_score)] = self._rescore(picture, ranked[:1], [self._lab[index]])
        others = [m for m in rivals or [] if m.index != index]
        gap = float(gaps([score, *[m.score for m in others]], [self.xy[index], *[self.xy[m.index] for m in others]],
                         distinct_m=self.config.distinct_m)[0]) if others else 0.05
        return LookMatch(index=index, step=self.steps[index], place_id=self.place_ids[index],
                         view_id=self.view_ids[index], score=float(score), grey_score=float(grey_score), gap=gap,
                         probability=calibrated(score, gap, self.coefficients(kind)))

    def arrays(self) -> tuple[U8Array, U8Array]:
        """All grey (n, H, W) and colour (n, H, W, 3) panoramas (for storage)."""
        n = len(self)
        return np.ascontiguousarray(self._grey.panoramas()), np.ascontiguousarray(self._lab[:n])
