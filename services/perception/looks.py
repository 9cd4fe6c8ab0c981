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
(``panorama.project_single_lab``) and searched at every heading, a panorama at every rotation,
against a *coarse colour signature* of every look: its L*a*b* panorama averaged down to
``signature_rows`` x ``signature_cols`` cells (a* and b* scaled by ``chroma_gain``: hue tells racks
of equal brightness apart) and smoothed over three cells around the circle. Fine structure is what
a picture taken a few centimetres away no longer shares: between the racks of warehouse_large the
SSIM of two panoramas 0.1 m apart is 0.58, as low as 1.6 m apart (0.51), while the signature's
distance grows with the distance (RMS 2.4 for the same spot at another heading, 12 at 0.1 m, 43 at
1.6 m, 88-130 in the neighbouring look-alike aisles). The score of a look is
``exp(-distance / signature_scale)`` at the best heading. A score alone says little (a front
picture of a rack face matches every rack face): what tells is how much better a look matches than
the best look farther than ``distinct_m`` from it (the *gap*), that best look's score taken as at
least ``LookConfig.*_rival_floor``: the calibration was measured on logs covering a whole building,
whose best rival is typically that good (the median), while a log covering a part of it (a short
exploration, a goal not seen yet) has few rivals and would make gaps too large (measured on
warehouse_mini after two steps: a panorama scored 0.32 at 1.3 m from its spot against rivals of
0.12, a gap of 0.20 and a probability of 0.85). The score and the gap are mapped to
the probability that the look was taken within 1 m of the picture by a logistic
``1 / (1 + exp(-(a + b * score + c * gap)))`` measured by ``cogmap bench recognition``
(``LookConfig.*_calibration``). One candidate per place (its best look).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from services.perception.config import LookConfig, ViewMemoryConfig
from services.perception.errors import ImageShapeError
from services.perception.views import ViewMemory

U8Array = npt.NDArray[np.uint8]
F32Array = npt.NDArray[np.float32]


@dataclass(frozen=True, slots=True)
class LookMatch:
    """One look compared with a goal picture.

    Attributes:
        index: The look's index in the log.
        step: Its observation step.
        place_id: The belief's place at that step, -1 if unknown.
        view_id: Its view id, -1 if none.
        score: ``exp(-signature distance / signature_scale)`` at the best heading, (0, 1].
        gap: ``score`` minus the best score of a look farther than ``distinct_m`` (``gaps``).
        probability: Calibrated probability that the look was taken within 1 m of the picture.
    """

    index: int
    step: int
    place_id: int
    view_id: int
    score: float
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


def signature(lab: U8Array, *, rows: int, cols: int, chroma_gain: float, width_px: int) -> F32Array:
    """The coarse colour signature of an L*a*b* panorama or strip, shape (rows, c, 3) float32.

    ``c`` is ``cols`` for a whole panorama (``width_px`` wide), else the strip's share of it (at
    least 1). Each cell is
    the mean of its pixels (chroma scaled by ``chroma_gain``), then averaged with its two
    neighbours along the columns (around the circle for a panorama, clamped at a strip's ends).
    """
    f = lab.astype(np.float32)
    f[:, :, 1:] = (f[:, :, 1:] - 128.0) * chroma_gain + 128.0
    circular = lab.shape[1] == width_px
    width = cols if circular else max(1, round(lab.shape[1] * cols / width_px))
    small = np.asarray(cv2.resize(f, (width, rows), interpolation=cv2.INTER_AREA), dtype=np.float32).reshape(
        rows, width, 3)
    if width < 3:
        return small
    if circular:
        left, right = np.roll(small, 1, axis=1), np.roll(small, -1, axis=1)
    else:
        left = np.concatenate([small[:, :1], small[:, :-1]], axis=1)
        right = np.concatenate([small[:, 1:], small[:, -1:]], axis=1)
    return np.asarray((left + small + right) / 3.0, dtype=np.float32)


def signature_distances(query: F32Array, stored: F32Array) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """RMS distance of a query signature to each stored one at its best circular column shift.

    Args:
        query: (rows, k, 3): a panorama's (``k`` = the stored width) or a strip's.
        stored: (n, rows, c, 3) panorama signatures.

    Returns:
        ``(distance, shift)``, shape (n,) each: ``stored[:, :, shift:shift + k]`` (circular) is where
        the query fits best.
    """
    n, rows, c, _ = stored.shape
    k = query.shape[1]
    ext = np.concatenate([stored, stored[:, :, : k - 1]], axis=2) if k > 1 else stored
    windows = np.lib.stride_tricks.sliding_window_view(ext, k, axis=2)[:, :, :c]  # (n, rows, c, 3, k)
    diff = windows - np.moveaxis(query, 1, -1)[None, :, None, :, :]
    msd = np.mean(diff * diff, axis=(1, 3, 4))  # (n, c)
    shift = np.argmin(msd, axis=1)
    return np.sqrt(msd[np.arange(n), shift]).astype(np.float64), shift.astype(np.int64)


def calibrated(score: float, gap: float, coefficients: tuple[float, float, float]) -> float:
    """``1 / (1 + exp(-(a + b * score + c * gap)))``: the probability of a match from its score and gap."""
    a, b, c = coefficients
    z = a + b * score + c * gap
    return float(1.0 / (1.0 + math.exp(-z))) if z > -50 else 0.0


def gaps(scores: npt.ArrayLike, xy: npt.ArrayLike, *, distinct_m: float,
         rival_floor: float = 0.0) -> npt.NDArray[np.float64]:
    """Each score minus the best score of a look farther than ``distinct_m`` from it (at least ``rival_floor``).

    Args:
        scores: Shape (k,), the candidates' scores.
        xy: Shape (k, 2), their positions (NaN: unknown, far from every other).
        distinct_m: Two looks farther apart than this are distinct places.
        rival_floor: The rival's score is taken as at least this (``LookConfig.*_rival_floor``).

    Returns:
        Shape (k,); where no look is that far, the score minus (the lowest score - 0.05), or minus
        ``rival_floor`` if that is higher.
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
    return s - np.maximum(np.where(np.isfinite(rival), rival, floor), rival_floor)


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
        self._sig = np.zeros((16, config.signature_rows, config.signature_cols, 3), np.float32)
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
            self._sig = np.concatenate([self._sig, np.zeros_like(self._sig)])
        self._lab[index] = lab
        self._sig[index] = self.signature(lab)
        self.steps.append(int(step))
        self.view_ids.append(int(view_id))
        self.place_ids.append(int(place_id))
        self.xy.append((float(xy[0]), float(xy[1])))
        return index

    def annotate(self, step: int, place_id: int, xy: tuple[float, float]) -> bool:
        """Set the place and believed position of the look of ``step`` (the latest such); whether that changed them.

        False when there is no such look, or it already had them (a goal picture's query filed them
        before the same ``BeliefState`` came): nothing new to save.
        """
        for i in range(len(self.steps) - 1, -1, -1):
            if self.steps[i] == step:
                new = (int(place_id), (float(xy[0]), float(xy[1])))
                if (self.place_ids[i], self.xy[i]) == new:
                    return False
                self.place_ids[i], self.xy[i] = new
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

    def signature(self, lab: U8Array) -> F32Array:
        """The coarse colour signature of a panorama or strip of this canvas (``signature``)."""
        cfg = self.config
        return signature(lab, rows=cfg.signature_rows, cols=cfg.signature_cols, chroma_gain=cfg.chroma_gain,
                         width_px=self.width_px)

    def scores(self, picture: GoalPicture, indices: npt.NDArray[np.int64] | None = None) -> npt.NDArray[np.float64]:
        """``exp(-distance / signature_scale)`` of the picture against looks (all by default), shape (k,)."""
        stored = self._sig[: len(self)] if indices is None else self._sig[indices]
        if len(stored) == 0:
            return np.zeros(0)
        distance, _shift = signature_distances(self.signature(picture.lab), stored)
        return np.exp(-distance / self.config.signature_scale)

    def coefficients(self, kind: str) -> tuple[float, float, float]:
        """The calibration of a picture kind (``front`` or ``panorama``)."""
        return self.config.front_calibration if kind == "front" else self.config.panorama_calibration

    def rival_floor(self, kind: str) -> float:
        """The lowest rival score a gap is taken against for a picture kind (``LookConfig``)."""
        return self.config.front_rival_floor if kind == "front" else self.config.panorama_rival_floor

    def match(self, picture: GoalPicture, *, kind: str) -> list[LookMatch]:
        """The looks that best match a goal picture, one per place (looks without a place each stand alone).

        Args:
            picture: The picture on the canvas.
            kind: ``"front"`` or ``"panorama"``: which calibration applies.

        Returns:
            At most ``config.candidates`` matches, best score first, with their probability
            (``calibrated``, the gap taken over the ``top_k`` best looks).
        """
        if len(self) == 0:
            return []
        score = self.scores(picture)
        order = np.argsort(-score, kind="stable")[: self.config.top_k]
        top = [(int(i), float(score[i])) for i in order]
        all_gaps = gaps([t for _, t in top], [self.xy[i] for i, _ in top], distinct_m=self.config.distinct_m,
                        rival_floor=self.rival_floor(kind))
        coefficients = self.coefficients(kind)
        out: list[LookMatch] = []
        seen: set[int] = set()
        for (index, value), gap in zip(top, all_gaps.tolist(), strict=True):
            place = self.place_ids[index]
            if place >= 0 and place in seen:
                continue
            seen.add(place)
            out.append(LookMatch(index=index, step=self.steps[index], place_id=place, view_id=self.view_ids[index],
                                 score=value, gap=float(gap), probability=calibrated(value, float(gap), coefficients)))
            if len(out) >= self.config.candidates:
                break
        return out

    def compare(self, picture: GoalPicture, index: int, *, kind: str,
                rivals: list[LookMatch] | None = None) -> LookMatch:
        """The goal picture against one look (the latest: a fresh look at a candidate place).

        Args:
            picture: The picture on the canvas.
            index: The look.
            kind: ``"front"`` or ``"panorama"``.
            rivals: The picture's matches (``match``): the gap is taken against those farther than
                ``distinct_m`` from the look (none: against nothing, a gap of 0.05), and at least
                against the kind's ``rival_floor``.
        """
        if not 0 <= index < len(self):
            raise IndexError(f"look {index} does not exist ({len(self)} looks)")
        value = float(self.scores(picture, np.array([index]))[0])
        others = [m for m in rivals or [] if m.index != index]
        gap = float(gaps([value, *[m.score for m in others]], [self.xy[index], *[self.xy[m.index] for m in others]],
                         distinct_m=self.config.distinct_m, rival_floor=self.rival_floor(kind))[0])
        return LookMatch(index=index, step=self.steps[index], place_id=self.place_ids[index],
                         view_id=self.view_ids[index], score=value, gap=gap,
                         probability=calibrated(value, gap, self.coefficients(kind)))

    def arrays(self) -> tuple[U8Array, U8Array]:
        """All grey (n, H, W) and colour (n, H, W, 3) panoramas (for storage)."""
        n = len(self)
        return np.ascontiguousarray(self._grey.panoramas()), np.ascontiguousarray(self._lab[:n])
