"""Bus adapter of the perception service: the observation flow and the view queryable.

No domain logic here: the cores (``panorama``, ``views``, ``sectors``) do the work; this module
decides *when* (``ARCHITECTURE.md``, the loop):

- On a ``Mission`` (explore or reach) with a new ``mission_id``: take a look and publish
  ``Observation`` (step 0 the first time, the next step afterwards; ``move`` None).
- On every ``MoveResult`` of tick ``k``: take the ``LaserScan`` and ``Odometry`` of tick ``k`` (every
  tick's are kept for a while, not only the latest), wait until the simulator has moved on to tick
  ``k + 1`` (motion answers the tick of a result with a last, zero ``Twist``; then, in lockstep, time
  stands still and the robot is at rest), query ``CameraFrames`` then, and publish
  ``Observation(step + 1, ..., move=result)`` with the odometry pose of tick ``k``. So what is
  observed never depends on which message happened to arrive first. If the scan does
  not come within ``scan_wait_s`` the observation goes out with the latest scan there is (all
  sectors 0.0, i.e. blocked, if there is none), logged as a WARNING; a scan whose tick went back
  (the simulator restarted from an older checkpoint) is taken at once. Both timers are fault
  timers, generous enough (10 s) that a loaded machine never reaches them: what is observed is
  decided by ticks and message order, not by the wall clock.
- A restarted perception that is handed the result it observed last (motion re-publishes it) before
  it has published anything observes it again under the same step: the belief either already has
  that step (a repeat, not learned twice) or never got it (the loop goes on).
- Every observation names the mission it was taken under (``Observation.mission_id``).
- The view is the panorama plus the scan's range profile (``profiles``), both aligned with the
  believed heading of the observation (its odometry yaw plus the believed-minus-odometry heading
  of the last ``BeliefState``: the same as odometry until the belief corrects its heading, e.g.
  after re-localising from a kidnapping): a stored view matches only if both agree. A scan older than
  the move's final tick (the timed-out case) gives no profile, so the view is decided, and stored,
  on appearance alone.
- Views come from whatever cameras the rig has (``CameraFrames`` says): cameras that do not go
  all around give a partial panorama (the gaps filled along each row); a rig without cameras
  gives views of the scan's range profile alone (``ViewMemory.observe_profile``), and no looks.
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
import hashlib
import logging
import math
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import cv2
import numpy as np

from runtime.bus import Bus
from runtime.files import describe_os_error
from runtime.service import ServiceSpec
from schemas.base import Message, Pose2D
from schemas.belief import BeliefState
from schemas.errors import ServiceFailure
from schemas.geometry import wrap_angle
from schemas.mission import Mission, MissionKind
from schemas.motion import MoveResult
from schemas.perception import (
    LookCandidate,
    Observation,
    ViewDigest,
    ViewDigestRequest,
    ViewDigests,
    ViewMatch,
    ViewQuery,
)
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
    publishes=(Observation,),
    serves=((ViewQuery, ViewMatch), (ViewDigestRequest, ViewDigests)),
    republish=(Observation,),
)

PANORAMA_ASPECT = 3.0
HISTORY_TICKS = 64
"""Scans and odometry kept per tick (an observation takes those of its move's final tick)."""
"""A query image at least this many times wider than high is taken for a 360-degree panorama."""


@dataclass
class _Pending:
    """An observation waiting for its scan and odometry: the move (None at a mission start)."""

    move: MoveResult | None
    deadline_s: float
    repeat: bool = False
    latest: bool = False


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
        self._published = False  # anything observed since this process started
        self._scans: dict[int, LaserScan] = {}
        self._odoms: dict[int, Odometry] = {}
        self._rewound_from: int | None = None  # the last tick before the simulator's tick went back
        self.looks = LookLog(config.looks, config.views, height_px=config.panorama.height_px,
                             width_px=config.panorama.width_px)
        self._odom_yaw: dict[int, float] = {}  # odometry heading of the recent observations, by step
        self._views_saved = 0  # views this process saved: the first save writes every segment, later ones the last
        if config.state_dir is not None:
            self._restore(config.state_dir)

    def _restore(self, state_dir: str) -> None:
        try:
            memory = load_views(state_dir, self.config.views, height_px=self.config.panorama.height_px,
                                width_px=self.config.panorama.width_px)
            self.progress = load_progress(state_dir)
        except PerceptionError as exc:
            raise ServiceFailure(f"{exc}; move the state folder {state_dir} aside to start with no views") from exc
        try:
            self.looks = load_looks(state_dir, self.config.looks, self.config.views,
                                    height_px=self.config.panorama.height_px, width_px=self.config.panorama.width_px)
        except PerceptionError as exc:
            raise ServiceFailure(f"{exc}; move the state folder {state_dir} aside to start with no looks") from exc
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
                if self.scan is not None and msg.tick < self.scan.tick:
                    self._tick_went_back(msg.tick)
                self.scan = msg
                self._keep(self._scans, msg)
            case Odometry():
                if self.odom is not None and msg.tick < self.odom.tick:
                    self._tick_went_back(msg.tick)
                self.odom = msg
                self._keep(self._odoms, msg)
            case BeliefState():
                self._annotate(msg)
            case MoveResult():
                known = any(p.move is not None and p.move.goal_id == msg.goal_id for p in self.pending)
                if msg.goal_id != self.progress.last_goal_id and not known:
                    self._capture(move=msg)
                elif msg.goal_id == self.progress.last_goal_id and not self._published and not known \
                        and self.progress.step >= 0:
                    log.info("perception: move %d was observed before a restart; observing it again as step %d",
                             msg.goal_id, self.progress.step)
                    self._capture(move=msg, repeat=True)
            case Mission():
                if msg.kind in (MissionKind.EXPLORE, MissionKind.REACH) and msg.mission_id != self.progress.mission_id:
                    self.progress = dataclasses.replace(self.progress, mission_id=msg.mission_id)
                    self._capture(move=None)
        return self._flush(self.clock())

    @staticmethod
    def _keep(history: dict[int, LaserScan] | dict[int, Odometry], msg: LaserScan | Odometry) -> None:
        history[msg.tick] = msg  # type: ignore[assignment]
        if len(history) > HISTORY_TICKS:
            for tick in sorted(history)[: len(history) - HISTORY_TICKS]:
                del history[tick]

    def _tick_went_back(self, tick: int) -> None:
        """The simulator restarted from an older checkpoint: what waits takes the latest sensors now."""
        log.warning("perception: the simulator's tick went back to %d (it restarted)", tick)
        self._rewound_from = max([tick, *self._scans, *self._odoms, self._rewound_from or 0])
        for history in (self._scans, self._odoms):
            for old in [t for t in history if t > tick]:
                del history[old]
        for item in self.pending:
            item.latest = True

    def on_idle(self, now_s: float) -> Iterable[Message]:
        """Publish the observations whose scan did not come in time."""
        return self._flush(self.clock())

    def _capture(self, *, move: MoveResult | None, repeat: bool = False) -> None:
        self.pending.append(_Pending(move=move, deadline_s=self.clock() + self.config.scan_wait_s, repeat=repeat))

    def _sensors(self, item: _Pending) -> tuple[LaserScan | None, Odometry | None] | None:
        """The scan and odometry ``item`` is observed with, None while they (or the robot's rest) are awaited."""
        k = item.move.tick if item.move is not None else 0
        if self._rewound_from is not None and self.scan is not None and self.scan.tick < k <= self._rewound_from:
            item.latest = True  # a result from before the simulator restarted: its tick will not come again
        if item.move is None or item.latest:
            return (self.scan, self.odom) if self.scan is not None and self.odom is not None else None
        scan, odom = self._scans.get(k), self._odoms.get(k)
        moved_on = max(self._scans, default=-1) > k or max(self._odoms, default=-1) > k
        return (scan, odom) if scan is not None and odom is not None and moved_on else None

    def _frames(self) -> CameraFrames | None:
        frames = self.bus.query(CameraRequest(), CameraFrames, timeout_s=self.config.camera_timeout_s)
        if frames is None:
            log.warning("perception: no camera frames within %.1f s; the view will be -1",
                        self.config.camera_timeout_s)
        return frames

    def _flush(self, now_s: float) -> list[Message]:
        out: list[Message] = []
        while self.pending:
            item = self.pending[0]
            sensors = self._sensors(item)
            if sensors is None:
                if now_s < item.deadline_s:
                    break
                needed = item.move.tick if item.move is not None else 0
                log.warning("perception: no scan of tick %d within %.1f s (latest %s); publishing anyway",
                            needed, self.config.scan_wait_s, "none" if self.scan is None else self.scan.tick)
                sensors = (self.scan, self.odom)
            self.pending.popleft()
            out.append(self._observe(item, self._frames(), *sensors))
        return out

    @staticmethod
    def _pose(item: _Pending, odom: Odometry | None) -> Pose2D:
        if odom is not None and (item.move is None or odom.tick >= item.move.tick):
            return Pose2D(x_m=odom.odom_x_m, y_m=odom.odom_y_m, yaw_rad=odom.odom_yaw_rad)
        if item.move is not None:
            return item.move.final_odom
        return Pose2D(x_m=0.0, y_m=0.0, yaw_rad=0.0)

    def _profile(self, item: _Pending, scan: LaserScan | None, yaw_rad: float) -> np.ndarray | None:
        """The range profile of the scan taken where the frames were, None if there is no such scan."""
        if scan is None or (item.move is not None and scan.tick < item.move.tick):
            return None
        try:
            return scan_range_profile(scan, odom_yaw_rad=yaw_rad, width_px=self.config.panorama.width_px)
        except ScanError as exc:
            log.warning("perception: no range profile from the scan of tick %d: %s", scan.tick, exc)
            return None

    def _annotate(self, belief: BeliefState) -> None:
        """The place (if localised) and believed position of the look of ``belief.step``, and the heading offset."""
        odom_yaw = self._odom_yaw.get(belief.step)
        if odom_yaw is not None:
            offset = wrap_angle(belief.believed.yaw_rad - odom_yaw)
            self.progress = dataclasses.replace(self.progress, yaw_offset_rad=offset)
        place = belief.current_place_id if belief.localised else -1
        self._place_look(belief.step, place, (belief.believed.x_m, belief.believed.y_m))

    def _place_look(self, step: int, place_id: int, xy: tuple[float, float]) -> None:
        """File the belief's place and position on the look of ``step``, and save the look places if they changed."""
        if self.looks.annotate(step, place_id, xy) and self.config.state_dir is not None:
            try:
                save_look_places(self.looks, self.config.state_dir)
            except OSError as exc:
                raise ServiceFailure(describe_os_error(exc, f"cannot save the look places to {self.config.state_dir}")
                                     ) from exc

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
                raise ServiceFailure(describe_os_error(exc, f"cannot save look {index} to {self.config.state_dir}")
                                     ) from exc

    def _save_new_view(self, result: ViewMatchResult) -> None:
        if result.is_new_view and self.config.state_dir is not None:
            try:
                self._views_saved = save_views(self.memory, self.config.state_dir, from_view=self._views_saved)
            except OSError as exc:
                raise ServiceFailure(describe_os_error(exc, f"cannot save the view memory to {self.config.state_dir}")
                                     ) from exc

    def _view(self, frames: CameraFrames | None, yaw_rad: float, profile: np.ndarray | None,
              step: int = 0) -> ViewMatchResult:
        if frames is not None and not frames.cameras:  # a rig without cameras: the view is the range profile
            result = self.memory.observe_profile(profile) if profile is not None else ViewMatchResult(-1, 0.0)
            self._save_new_view(result)
            return result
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
        self._save_new_view(result)
        self._log_look(step, frames, pano, yaw_rad, result.view_id)
        return result

    def _observe(self, item: _Pending, frames: CameraFrames | None, scan: LaserScan | None,
                 odom: Odometry | None) -> Observation:
        pose = self._pose(item, odom)
        align = pose.yaw_rad + self.progress.yaw_offset_rad
        step = self.progress.step if item.repeat else self.progress.step + 1
        view = self._view(frames, align, self._profile(item, scan, align), step=step)
        n = self.config.body.sector_count
        if scan is not None:
            sectors = scan_sector_distances(scan, odom_yaw_rad=pose.yaw_rad, config=self.config.sectors)
            sector_list = [float(d) for d in sectors]
            tick, stamp = scan.tick, scan.stamp_ns
        else:
            sector_list = [0.0] * n
            tick = item.move.tick if item.move is not None else (frames.tick if frames else 0)
            stamp = frames.stamp_ns if frames is not None else 0
        self._published = True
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
                raise ServiceFailure(describe_os_error(exc, f"cannot save the progress to {self.config.state_dir}")
                                     ) from exc
        log.debug("perception: step %d view %d score %.3f new %s", step, view.view_id, view.score, view.is_new_view)
        return Observation(
            stamp_ns=stamp, step=step, view_id=view.view_id, match_score=_clip_score(view.score),
            is_new_view=view.is_new_view, view_count=len(self.memory), sector_free_m=sector_list, odom=pose,
            heading_offset_rad=view.heading_offset_rad if view.view_id >= 0 else 0.0, move=item.move, tick=tick,
            scan=scan, mission_id=max(-1, self.progress.mission_id),
        )

    def serve(self, request: Message) -> Message:
        """Answer a ``ViewQuery`` or a ``ViewDigestRequest``.

        A ``ViewQuery``: which places the image shows (see the module docstring). A
        ``ViewDigestRequest``: every stored view's id and the SHA-256 of its panorama and range profile.
        """
        if isinstance(request, ViewDigestRequest):
            panoramas, profiles = self.memory.panoramas(), self.memory.profiles()
            return ViewDigests(views=[
                ViewDigest(view_id=v, sha256=hashlib.sha256(np.ascontiguousarray(panoramas[v]).tobytes()
                                                            + np.ascontiguousarray(profiles[v]).tobytes()).hexdigest())
                for v in range(len(self.memory))])
        if not isinstance(request, ViewQuery):
            raise PerceptionError(f"perception serves ViewQuery, not {type(request).__name__}")
        if request.at_step >= 0:  # the asker's BeliefState may reach the handler after its query
            self._place_look(request.at_step, request.at_place_id, (request.at_x_m, request.at_y_m))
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
