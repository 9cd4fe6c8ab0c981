"""Bus adapter of the perception service: the observation flow and the view queryable.

No domain logic here: the cores (``panorama``, ``views``, ``sectors``) do the work; this module
decides *when* (``ARCHITECTURE.md``, the loop):

- On a ``Mission`` (explore or reach) with a new ``mission_id``: take a look and publish
  ``Observation`` (step 0 the first time, the next step afterwards; ``move`` None).
- On every ``MoveResult``: query ``CameraFrames`` at once (the robot stands still, time stands
  still in lockstep), then wait for the ``LaserScan`` of tick >= the move's final tick; publish
  ``Observation(step + 1, ..., move=result)`` with the latest ``Odometry`` pose. If the scan does
  not come within ``scan_wait_s`` the observation goes out with the latest scan there is (all
  sectors 0.0, i.e. blocked, if there is none), logged as a WARNING.
- The view is the panorama plus the scan's range profile (``profiles``), both aligned with the
  believed heading of the observation (its odometry yaw plus the believed-minus-odometry heading
  of the last ``BeliefState``: the same as odometry until the belief corrects its heading, e.g.
  after re-localising from a kidnapping): a stored view matches only if both agree. A scan older than
  the move's final tick (the timed-out case) gives no profile, so the view is decided, and stored,
  on appearance alone.
- Cameras that give nothing (no reply, ``blackout``, a failed panorama) give ``view_id`` -1,
  ``match_score`` 0 and ``is_new_view`` False; the service never stops for them.
- Every look (the grey panorama and its colour twin, ``panorama.project_rig_lab``) goes into the
  look log (``looks``) with its step and view; the ``BeliefState`` of that step adds the place the
  belief put it at (when localised) and the believed position.
- ``ViewQuery`` -> ``ViewMatch``: the image is the rig's images side by side (as wide as the rig's
  cameras together, as high as one, in order of decreasing mount yaw: projected with the rig's
  calibration at an unknown heading), another 360-degree panorama (width at least 3x its height,
  any size, ``mono8`` or ``bgr8``: the format this service stores, resized to the canvas), or a
  single camera image (narrower; projected with the intrinsics of a rig camera of the same size
  if one was seen, else a pinhole of ``query_camera_hfov_rad``, and matched as a partial panorama
  at every heading). ``view_id`` is the stored view the picture shows (SSIM over the threshold),
  the reply's ``candidates`` the places whose looks match best, with a calibrated probability,
  and ``here`` the picture against the latest look.

The view memory (panoramas and range profiles), the look log and the step counter are saved to
``state_dir`` (``storage``) so a restarted perception continues where it stopped; views restored from a file
without profiles (format 1) keep their ids and match on appearance alone (logged as a WARNING).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import cv2
import numpy as np

from runtime.bus import Bus
from runtime.service import ServiceSpec
from schemas.base import Message, Pose2D
from schemas.belief import BeliefState
from schemas.mission import Mission, MissionKind
from schemas.motion import MoveResult
from schemas.perception import LookCandidate, Observation, ViewMatch, ViewQuery
from schemas.simulator import CameraFrames, CameraRequest, LaserScan, Odometry
from services.perception.config import PerceptionConfig
from services.perception.errors import PerceptionError, ScanError
from services.perception.looks import GoalPicture, LookLog, LookMatch
from services.perception.panorama import (
    PinholeCamera,
    default_vertical_extent,
    image_to_array,
    panorama_from_frames,
    project_rig,
    project_rig_lab,
    project_single_lab,
    to_gray,
    to_lab,
)
from services.perception.profiles import scan_range_profile
from services.perception.sectors import scan_sector_distances
from services.perception.storage import (
    Progress,
    load_looks,
    load_progress,
    load_views,
    save_look,
    save_look_places,
    save_progress,
    save_views,
)
from services.perception.views import ViewMatchResult, ViewMemory

log = logging.getLogger(__name__)

SPEC = ServiceSpec(
    name="perception",
    subscribes=(Mission, MoveResult, LaserScan, Odometry, BeliefState),
    latest_only=(LaserScan, Odometry),
    publishes=(Observation,),
    serves=((ViewQuery, ViewMatch),),
    republish=(Observation,),
)

PANORAMA_ASPECT = 3.0
"""A query image at least this many times wider than high is taken for a 360-degree panorama."""


@dataclass
class _Pending:
    """An observation waiting for its scan: the frames taken, the move (None at a mission start)."""

    frames: CameraFrames | None
    move: MoveResult | None
    required_tick: int
    deadline_s: float


class PerceptionHandler:
    """The perception ``Handler`` (see ``runtime.service``)."""

    def __init__(self, config: PerceptionConfig, bus: Bus, *, clock: Callable[[], float] = time.monotonic):
        self.config = config
        self.bus = bus
        self.clock = clock
        self.memory = ViewMemory(config.views, height_px=config.panorama.height_px,
                                 width_px=config.panorama.width_px)
        self.progress = Progress()
        self.scan: LaserScan | None = None
        self.odom: Odometry | None = None
        self.pending: deque[_Pending] = deque()
        self.rig: list[PinholeCamera] = []
        self.looks = LookLog(config.looks, config.views, height_px=config.panorama.height_px,
                             width_px=config.panorama.width_px)
        self._odom_yaw: dict[int, float] = {}  # odometry heading of the recent observations, by step
        if config.state_dir is not None:
            self._restore(config.state_dir)

    def _restore(self, state_dir: str) -> None:
        try:
            memory = load_views(state_dir, self.config.views, height_px=self.config.panorama.height_px,
                                width_px=self.config.panorama.width_px)
            self.progress = load_progress(state_dir)
        except PerceptionError as exc:
            log.error("perception: %s; starting with an empty view memory", exc)
            return
        try:
            self.looks = load_looks(state_dir, self.config.looks, self.config.views,
                                    height_px=self.config.panorama.height_px, width_px=self.config.panorama.width_px)
        except PerceptionError as exc:
            log.error("perception: %s; starting with an empty look log", exc)
        if memory is not None:
            self.memory = memory
            missing = sum(not memory.has_profile(v) for v in range(len(memory)))
            if missing:
                log.warning("perception: %d of %d restored views have no range profile (older file); they match "
                            "on appearance alone", missing, len(memory))
        log.info("perception: restored %d views, last step %d (mission %d) from %s",
                 len(self.memory), self.progress.step, self.progress.mission_id, state_dir)

    def handle(self, msg: Message) -> Iterable[Message]:
        """Dispatch one message; return the observations that are complete."""
        match msg:
            case LaserScan():
                self.scan = msg
            case Odometry():
                self.odom = msg
            case BeliefState():
                self._annotate(msg)
            case MoveResult():
                if msg.goal_id != self.progress.last_goal_id and all(
                        p.move is None or p.move.goal_id != msg.goal_id for p in self.pending):
                    self._capture(move=msg, required_tick=msg.tick)
            case Mission():
                if msg.kind in (MissionKind.EXPLORE, MissionKind.REACH) and msg.mission_id != self.progress.mission_id:
                    self.progress = dataclasses.replace(self.progress, mission_id=msg.mission_id)
                    self._capture(move=None, required_tick=0)
        return self._flush(self.clock())

    def on_idle(self, now_s: float) -> Iterable[Message]:
        """Publish the observations whose scan did not come in time."""
        return self._flush(self.clock())

    def _capture(self, *, move: MoveResult | None, required_tick: int) -> None:
        frames = self.bus.query(CameraRequest(), CameraFrames, timeout_s=self.config.camera_timeout_s)
        if frames is None:
            log.warning("perception: no camera frames within %.1f s; the view will be -1",
                        self.config.camera_timeout_s)
        self.pending.append(_Pending(frames=frames, move=move, required_tick=required_tick,
                                     deadline_s=self.clock() + self.config.scan_wait_s))

    def _flush(self, now_s: float) -> list[Message]:
        out: list[Message] = []
        while self.pending:
            item = self.pending[0]
            scan_ready = self.scan is not None and self.scan.tick >= item.required_tick
            odom_ready = item.move is not None or self.odom is not None
            if not (scan_ready and odom_ready):
                if now_s < item.deadline_s:
                    break
                log.warning("perception: no scan of tick >= %d within %.1f s (latest %s); publishing anyway",
                            item.required_tick, self.config.scan_wait_s,
                            "none" if self.scan is None else self.scan.tick)
            self.pending.popleft()
            out.append(self._observe(item))
        return out

    def _pose(self, item: _Pending) -> Pose2D:
        if self.odom is not None and (item.move is None or self.odom.tick >= item.move.tick):
            return Pose2D(x_m=self.odom.odom_x_m, y_m=self.odom.odom_y_m, yaw_rad=self.odom.odom_yaw_rad)
        if item.move is not None:
            return item.move.final_odom
        return Pose2D(x_m=0.0, y_m=0.0, yaw_rad=0.0)

    def _profile(self, item: _Pending, yaw_rad: float) -> np.ndarray | None:
        """The range profile of the scan taken where the frames were, None if there is no such scan."""
        if self.scan is None or self.scan.tick < item.required_tick:
            return None
        try:
            return scan_range_profile(self.scan, odom_yaw_rad=yaw_rad, width_px=self.config.panorama.width_px)
        except ScanError as exc:
            log.warning("perception: no range profile from the scan of tick %d: %s", self.scan.tick, exc)
            return None

    def _annotate(self, belief: BeliefState) -> None:
        """The place (if localised) and believed position of the look of ``belief.step``, and the heading offset."""
        odom_yaw = self._odom_yaw.get(belief.step)
        if odom_yaw is not None:
            offset = math.remainder(belief.believed.yaw_rad - odom_yaw, 2 * math.pi)
            self.progress = dataclasses.replace(self.progress, yaw_offset_rad=offset)
        place = belief.current_place_id if belief.localised else -1
        if self.looks.annotate(belief.step, place, (belief.believed.x_m, belief.believed.y_m)) and \
                self.config.state_dir is not None:
            try:
                save_look_places(self.looks, self.config.state_dir)
            except OSError as exc:
                log.error("perception: could not save the look places: %s", exc)

    def _log_look(self, step: int, frames: CameraFrames, pano: np.ndarray, yaw_rad: float, view_id: int) -> None:
        """Add the look (grey and colour panorama) to the log, and save it."""
        if self.config.panorama.method != "calibrated" or len(self.looks) >= self.config.looks.max_looks:
            return
        try:
            images = [image_to_array(cam.image) for cam in frames.cameras]
            lab = project_rig_lab(images, self.rig, config=self.config.panorama, yaw_rad=yaw_rad)
        except PerceptionError as exc:
            log.warning("perception: no colour panorama at tick %d: %s", frames.tick, exc)
            return
        index = self.looks.add(step, pano, lab, view_id=view_id)
        if self.config.state_dir is not None:
            try:
                save_look(self.looks, index, self.config.state_dir)
            except OSError as exc:
                log.error("perception: could not save look %d: %s", index, exc)

    def _view(self, frames: CameraFrames | None, yaw_rad: float, profile: np.ndarray | None,
              step: int = 0) -> ViewMatchResult:
        if frames is None or frames.blackout:
            return ViewMatchResult(view_id=-1, score=0.0)
        try:
            pano = panorama_from_frames(frames, config=self.config.panorama, yaw_rad=yaw_rad)
        except PerceptionError as exc:
            log.warning("perception: no panorama at tick %d: %s", frames.tick, exc)
            return ViewMatchResult(view_id=-1, score=0.0)
        self.rig = [PinholeCamera.from_camera_image(cam) for cam in frames.cameras]
        if self.config.panorama.method == "stitcher":
            result = self.memory.match(pano, profile=profile, full_rotation=True)
            if result.view_id < 0:
                result = ViewMatchResult(view_id=self.memory.add(pano, profile), score=result.score, is_new_view=True)
        else:
            result = self.memory.observe(pano, profile=profile)
        if result.is_new_view and self.config.state_dir is not None:
            try:
                save_views(self.memory, self.config.state_dir)
            except OSError as exc:
                log.error("perception: could not save the view memory: %s", exc)
        self._log_look(step, frames, pano, yaw_rad, result.view_id)
        return result

    def _observe(self, item: _Pending) -> Observation:
        pose = self._pose(item)
        align = pose.yaw_rad + self.progress.yaw_offset_rad
        view = self._view(item.frames, align, self._profile(item, align), step=self.progress.step + 1)
        n = self.config.body.sector_count
        if self.scan is not None:
            sectors = scan_sector_distances(self.scan, odom_yaw_rad=pose.yaw_rad, config=self.config.sectors)
            sector_list = [float(d) for d in sectors]
            tick, stamp = self.scan.tick, self.scan.stamp_ns
        else:
            sector_list = [0.0] * n
            tick = item.move.tick if item.move is not None else (item.frames.tick if item.frames else 0)
            stamp = item.frames.stamp_ns if item.frames is not None else 0
        step = self.progress.step + 1
        last_goal = item.move.goal_id if item.move is not None else self.progress.last_goal_id
        self.progress = Progress(step=step, mission_id=self.progress.mission_id, last_goal_id=last_goal,
                                 yaw_offset_rad=self.progress.yaw_offset_rad)
        self._odom_yaw[step] = pose.yaw_rad
        for old in [k for k in self._odom_yaw if k < step - 16]:
            del self._odom_yaw[old]
        if self.config.state_dir is not None:
            try:
                save_progress(self.progress, self.config.state_dir)
            except OSError as exc:
                log.error("perception: could not save progress: %s", exc)
        log.debug("perception: step %d view %d score %.3f new %s", step, view.view_id, view.score, view.is_new_view)
        return Observation(
            stamp_ns=stamp, step=step, view_id=view.view_id, match_score=_clip_score(view.score),
            is_new_view=view.is_new_view, view_count=len(self.memory), sector_free_m=sector_list, odom=pose,
            heading_offset_rad=view.heading_offset_rad if view.view_id >= 0 else 0.0, move=item.move, tick=tick,
            scan=self.scan,
        )

    def serve(self, request: Message) -> Message:
        """Answer a ``ViewQuery``: which places the image shows (see the module docstring)."""
        if not isinstance(request, ViewQuery):
            raise PerceptionError(f"perception serves ViewQuery, not {type(request).__name__}")
        try:
            picture, kind = self._goal_picture(request)
        except PerceptionError as exc:
            log.warning("perception: view query %dx%d not understood: %s", request.image.width_px,
                        request.image.height_px, exc)
            return ViewMatch(view_id=-1, match_score=0.0, view_count=len(self.memory), look_count=len(self.looks))
        matches = self.looks.match(picture, kind=kind)
        here = self.looks.compare(picture, len(self.looks) - 1, kind=kind, rivals=matches) if len(self.looks) else None
        try:
            view = (self.memory.match(picture.grey, full_rotation=True) if picture.is_panorama
                    else self.memory.match_strip(picture.grey))
        except PerceptionError as exc:
            log.warning("perception: view query not matched against the views: %s", exc)
            view = ViewMatchResult(view_id=-1, score=0.0)
        return ViewMatch(view_id=view.view_id, match_score=_clip_score(view.score),
                         view_count=len(self.memory), candidates=[_candidate(m) for m in matches],
                         here=_candidate(here) if here is not None else None, look_count=len(self.looks),
                         picture=kind)

    def _goal_picture(self, request: ViewQuery) -> tuple[GoalPicture, str]:
        """The query image on the canvas and its kind (``front`` or ``panorama``)."""
        pixels = image_to_array(request.image)
        height, width = pixels.shape[:2]
        cfg = self.config.panorama
        if len(self.rig) > 1 and all(c.height_px == height for c in self.rig) and \
                sum(c.width_px for c in self.rig) == width:
            order = sorted(self.rig, key=lambda c: -((c.yaw_rad + math.pi) % (2 * math.pi)))
            images, at = [], 0
            for cam in order:
                images.append(pixels[:, at:at + cam.width_px])
                at += cam.width_px
            return GoalPicture(project_rig(images, order, config=cfg), project_rig_lab(images, order, config=cfg),
                               is_panorama=True), "panorama"
        if width >= PANORAMA_ASPECT * height:
            size = (cfg.width_px, cfg.height_px)
            grey = np.asarray(cv2.resize(to_gray(pixels), size, interpolation=cv2.INTER_AREA), dtype=np.uint8)
            lab = np.asarray(cv2.resize(to_lab(pixels), size, interpolation=cv2.INTER_AREA), dtype=np.uint8)
            return GoalPicture(grey, lab, is_panorama=True), "panorama"
        camera = next((c for c in self.rig if (c.width_px, c.height_px) == (width, height)), None)
        if camera is None:
            fx = (width / 2.0) / math.tan(self.config.query_camera_hfov_rad / 2.0)
            camera = PinholeCamera(width_px=width, height_px=height, fx_px=fx, fy_px=fx,
                                   cx_px=(width - 1) / 2.0, cy_px=(height - 1) / 2.0)
        else:
            camera = PinholeCamera(width_px=width, height_px=height, fx_px=camera.fx_px, fy_px=camera.fy_px,
                                   cx_px=camera.cx_px, cy_px=camera.cy_px, pitch_rad=camera.pitch_rad)
        extent_cfg = cfg
        if cfg.vertical_half_extent is None and self.rig:
            extent_cfg = cfg.model_copy(update={"vertical_half_extent": default_vertical_extent(self.rig)})
        grey, lab = project_single_lab(pixels, camera, config=extent_cfg)
        if not 2 * 5 < grey.shape[1] <= cfg.width_px:
            raise PerceptionError(f"the picture covers {grey.shape[1]} panorama columns: too few to match")
        return GoalPicture(grey, lab, is_panorama=False), "front"


def _candidate(match: LookMatch) -> LookCandidate:
    return LookCandidate(place_id=match.place_id, view_id=match.view_id, step=match.step,
                         score=_clip_score(match.score), gap=float(np.clip(match.gap, -2.0, 2.0)),
                         probability=float(np.clip(match.probability, 0.0, 1.0)))


def _clip_score(score: float) -> float:
    return float(np.clip(score, -1.0, 1.0))


def build(config: PerceptionConfig, bus: Bus) -> tuple[ServiceSpec, PerceptionHandler]:
    """The spec and handler of the perception service (for ``service_main``)."""
    return SPEC, PerceptionHandler(config, bus)
