"""The per-frame stereo hand tracker (bpy-free): one step serves live preview, replay, bake and ``handar track``.

    tracker = Tracker(calibration)                 # raw pairs (rectified internally, points only)
    result = tracker.process(left, right, t)       # -> FrameResult (result.to_json() is a tracking.jsonl line)
    anchor = result.anchor                         # HandResult or None; anchor.camera_from_palm 4x4 or None

    worker = TrackerThread(source, tracker).start()  # a worker thread; the main thread polls
    worker.latest()                                  # newest FrameResult (thread-safe), or None

Per frame: detect hands in both views (perception), associate them across the rectified pair with a depth gate,
triangulate, fit the palm plane (stereo), build the palm frame (pose), then over time: identities by 3D
nearest-neighbour, posture hysteresis, One Euro smoothing of the pose, roles (anchor = the open hand carrying
content, kept while visible; pointer = the other), and hold-then-lost when a hand disappears.
"""

from __future__ import annotations

import collections
import copy
import dataclasses
import math
import threading
import time

import numpy as np

from .filters import PoseFilter, PoseFilterParams, PostureHysteresis
from .pose import orient_normal, palm_frame, ray_plane, unrectify_points, vnorm
from .perception.detector import SMALLER_THAN_FIRST
from .depthseg import DepthSegmenter, OutlineHand, outline_hands  # noqa: F401  (OutlineHand, outline_hands re-exported)
from .perception.faces import on_face
from .perception.features import cc_stats
from .stereo import StereoRig, StereoSettings, _pts, associate, median, stereo_hand


@dataclasses.dataclass
class TrackerSettings:
    anchor_hand: str = "left"        # which of the user's hands carries content by default: left | right | any
    palm_faces_camera: bool = True   # the anchor's palm faces the camera (looking at your own palm)
    hold_s: float = 0.25             # a lost hand's last pose is held this long ("held") ...
    forget_s: float = 1.0            # ... then reported "lost" (pose null) until this long, then dropped
    anchor_claim_s: float = 1.0      # a lost anchor seen again keeps the other hand from taking its role for this
    #                                  long after it was last open (0: off)
    match_gate_m: float = 0.15       # identity: a detection within this distance of a track's last position
    posture_switch_cost_m: float = 0.05  # identity: extra cost of a detection whose posture differs from a track's
    posture_enter_frames: int = 3    # hysteresis: a new posture must be seen this many frames in a row
    posture_enter_confidence: float = 0.5
    posture_stay_confidence: float = 0.3
    consistent_m: float = 0.025      # the anchor not reading open: its pose is kept (not held) when within this
    consistent_deg: float = 15.0     # distance and angle (normal and +Y) of its last measured pose
    axis_jump_deg: float = 40.0      # +Y turning more than this in one frame: the last +Y is kept (0: off) ...
    axis_jump_frames: int = 15       # ... unless the new direction holds this many frames
    axis_flip_deg: float = 100.0     # the same for a clean open hand (open, 5 fingers; axis_jump_deg spares it):
    #                                  +Y turning more than this in one frame is a misread silhouette (the other
    #                                  hand's fingers at the palm read as its own), not the hand (0: off)
    axis_jump_position: str = "flip"  # a kept +Y jump also keeps the position as a merged silhouette does (the
    #                                  last one on this frame's plane, moved by the palm patch's image motion):
    #                                  "flip" (clean open views beyond axis_flip_deg), "all" or "none"
    merged_motion: bool = True       # merged silhouette: the position follows the palm patch's image motion
    merged_area: float = 1.3         # a silhouette this much larger than the track's usual one has another hand
    #                                  merged in: only its palm plane is used (position and +Y from the last pose)
    span_frames: int = 10            # >0: a still anchor's palm plane leaves out the outline further from its far
    #                                  end than the shortest far-end -> wrist span of its last this many frames
    #                                  (stereo_hand's span_limit_m; the forearm cut moves on a still hand; e2e
    #                                  static3 filtered jitter 0.97/0.86 -> 0.17/0.35 mm/deg, moving sessions =)
    still_tips_r: float = 0.1        # still hand: its fingertips (median) within this many palm radii of where
    #                                  they were at the start of the still run
    rest_tips_r: float = 0.05        # at rest (filter.rest_*): fingertips within this many palm radii of where they
    rest_radius: float = 0.03        # were at the start of the still run, and the palm radius within this share
    web_frames: int = 30             # a track's far end -> palm centre distance: the middle-half mean of the finger
    #                                  webs' measurements (StereoHand.web_far_m) over its last this many frames that
    #                                  showed them (stereo_hand's far_webs; 0: each frame's own)
    size_frames: int = 60            # a track's metric palm radius: the median over its last this many open,
    #                                  unobstructed views (scales the palm-centre rule; 0: this frame's radius)
    smoothing: bool = True
    filter: PoseFilterParams = dataclasses.field(default_factory=PoseFilterParams)
    stereo: StereoSettings = dataclasses.field(default_factory=StereoSettings)
    dense: bool = True               # dense palm disparity + plane (else a plane through the sparse features)
    detector_work_width: int = 256
    segmentation: str = "depth"      # "depth": skin colour learnt from what is near (stereo) and gated by depth;
    #                                  "colour": the detector's own skin model only (single-image perception)
    depth_factor: int = 4            # depth segmentation works at 1/4 resolution (160x120 for 640x480)
    depth_interval: int = 3          # tracking: the depth map (SGBM) is recomputed every this many pairs while
    #                                  hands are tracked (every pair when none are, or in independent mode)
    split_touching: bool = True      # touching hands in the left depth mask are cut apart (Tracker._split_touching)
    pair_by_depth: bool = True       # a left hand the outline association leaves unpaired while the right view holds
    #                                  fewer blobs is paired by its depth-map disparity (Tracker._unpaired_by_depth)
    palm_hint: bool = True           # the anchor's last palm centre guides the detector's palm circle (_palm_hints)
    face_interval: int = 30          # faces (Haar) looked for in the left view every this many pairs (0: never); a
    #                                  face within reach passes the depth gate: it is left out of the near region
    #                                  (DepthSegmenter.masks(exclude=)) and no hand is reported on it. 60 saves
    #                                  ~0.16 ms a pair (~2 %) but lets a face that leans into reach be read as a
    #                                  hand for up to 2 s at 30 fps instead of 1 s: not worth it while 200 pairs/s
    #                                  is out of reach either way
    face_width: int = 160            # ... on a copy this many pixels wide
    face_min: float = 0.2            # ... faces at least this fraction of its width (a face within the gate is bigger)
    right_features: str = "outline"  # right view of the depth-segmented pair: "outline" (the right mask's blob
    #                                  outlines and palm discs, associated with the left hands by their outlines'
    #                                  row shifts; fingertips take their depth from the dense outline samples),
    #                                  "depth" (one hand seen, at most one tracked: no right mask - the left hand's
    #                                  disparity is the median of the depth pass's disparity map over its palm disc,
    #                                  the dense stereo then finds it in the right image itself; else, or when a
    #                                  blob has no such disparity, as "outline") or "full" (the detector's features
    #                                  on the right view too). "depth": handar bench +8-11 % pairs per CPU second
    #                                  (no right colour mask, outline or association: ~0.6-0.8 ms a pair),
    #                                  bench_real_stereo palm depth error median 5.6 -> 2.8 mm; NOT the default: the
    #                                  synthetic held-out static sessions' tracking jitter 0.64 -> 0.91 mm (seed 41),
    #                                  usable 96.7 -> 93.3 % (seed 23) - about what the outline path itself does
    #                                  with its sweep window moved by 0.75 px (the dense sweep's k x k block phase
    #                                  follows d0; commit 6f1c5a5)
    d0_step_px: float = 1.5          # right_features="depth": the disparity the dense sweep is centred on, rounded
    #                                  to this step (the outline association's are 1.5-3 px steps); 0: unrounded
    d0_hold_px: float = 0.0          # ... and kept at the track's last one while within this (px; 0: off)


@dataclasses.dataclass
class HandResult:
    id: int
    role: str                        # "anchor" | "pointer"
    posture: str
    extended_fingers: int
    confidence: float
    palm_center_px: list             # [u, v] in the left input image
    palm_center_m: list              # [x, y, z] left camera (unrectified), metres
    fingertips_m: list               # [[x, y, z], ...] (thumb first when the thumb is known)
    palm_normal: list                # unit, out of the palm's front
    camera_from_palm: list | None    # 4x4 nested list, or None
    state: str                       # "tracking" | "held" | "lost"
    handedness: str = "unknown"
    raw_camera_from_palm: list | None = None  # unfiltered pose of this frame (None when held/lost)

    def to_json(self) -> dict:
        r6 = lambda v: round(float(v), 6)  # noqa: E731
        return {
            "id": int(self.id), "role": self.role, "posture": self.posture,
            "extended_fingers": int(self.extended_fingers), "confidence": round(float(self.confidence), 4),
            "palm_center_px": [round(float(v), 3) for v in self.palm_center_px],
            "palm_center_m": [r6(v) for v in self.palm_center_m],
            "fingertips_m": [[r6(v) for v in p] for p in self.fingertips_m],
            "palm_normal": [r6(v) for v in self.palm_normal],
            "camera_from_palm": None if self.camera_from_palm is None else
            [[r6(v) for v in row] for row in self.camera_from_palm],
            "state": self.state, "handedness": self.handedness,
        }


@dataclasses.dataclass
class FrameResult:
    frame: int
    time: float
    hands: list                      # list[HandResult], anchor first
    timings: dict = dataclasses.field(default_factory=dict)  # stage -> ms

    @property
    def anchor(self) -> HandResult | None:
        return next((h for h in self.hands if h.role == "anchor"), None)

    @property
    def pointer(self) -> HandResult | None:
        return next((h for h in self.hands if h.role == "pointer"), None)

    def to_json(self) -> dict:
        return {"frame": int(self.frame), "time": round(float(self.time), 6),
                "hands": [h.to_json() for h in self.hands]}


@dataclasses.dataclass
class Measurement:
    """One hand's 3D measurement of this frame (left unrectified camera frame)."""
    hand: object                     # perception Hand of the left view
    center: np.ndarray
    normal: np.ndarray
    pose: np.ndarray | None
    fingertips: list
    palm_center_px: tuple
    image_x: float
    radius_m: float | None = None    # this view's metric palm radius (for the track's size), None: do not learn
    area_m2: float | None = None     # this view's silhouette area on the palm's depth (m^2)
    merged: bool = False             # the silhouette is much larger than the track's: another hand merged in
    forced: bool = False             # a palm plane only because the hand is the anchor (it reads closed): the
    #                                  pose is used only when it agrees with the last one


class _Track:
    def __init__(self, tid: int, settings: TrackerSettings):
        self.id = tid
        self.role = "pointer"
        self.hyst = PostureHysteresis(settings.posture_enter_frames, settings.posture_enter_confidence,
                                      settings.posture_stay_confidence)
        self.filter = PoseFilter(settings.filter)
        self.last_seen = None
        self.last: HandResult | None = None
        self.position = None
        self.handedness = "unknown"
        self.image_x = 0.0
        self.posture = "other"
        self.was_anchor = False
        self.last_open = -1e9
        self.created = 0.0
        self.radii = collections.deque(maxlen=max(1, int(settings.size_frames)))
        self.size_frames = int(settings.size_frames)
        self.px = (0.0, 0.0)             # last palm centre in the left image
        self.areas = collections.deque(maxlen=max(1, int(settings.size_frames)))
        self.raw_pose = None             # last measured (unfiltered) pose reported, and its time
        self.raw_time = -1e9
        self.patch = None                # the anchor's grey palm patch of the last frame, and its centre (px)
        self.patch_uv = (0.0, 0.0)
        self.axis_meas = None            # last measured +Y, and for how many frames it has jumped from raw_pose's
        self.axis_jumps = 0
        self.tips_px = None              # last frame's left-view fingertips and palm radius (px)
        self.tips_ref = None             # ... and those of the first frame of the current still run
        self.still = False               # at rest: fingertips within rest_tips_r of tips_ref, radius too (_span_limit)
        self.spans = collections.deque(maxlen=max(1, int(settings.span_frames)))
        self.d0 = None                   # the disparity its dense stereo was centred on last (right_features="depth")
        self.far_webs = collections.deque(maxlen=max(1, int(settings.web_frames)))  # web_far_m of recent frames

    def radius_m(self):
        """The hand's metric palm radius from its recent open, unobstructed views (None until seen)."""
        return median(self.radii) if self.radii and self.size_frames else None


def _order_fingertips(hand, tips3):
    """Fingertips with the thumb first (when the detector named it), then the others in image order from the
    thumb side."""
    idx = list(range(len(tips3)))
    ti = getattr(hand, "thumb_index", None)
    if ti is not None and 0 <= ti < len(idx):
        pts = np.asarray(hand.fingertips, np.float64).reshape(-1, 2)
        others = [i for i in idx if i != ti]
        t = pts[ti]
        others.sort(key=lambda i: vnorm(pts[i] - t))
        idx = [ti] + others
    return [tips3[i] for i in idx]


def _rescued(hand) -> int:
    """The track id of a left-view hand the tracker took back for its anchor (:meth:`Tracker._rescue_anchor`),
    else 0."""
    details = getattr(hand, "details", None)
    return int(details.get("rescued") or 0) if details else 0


class Tracker:
    """Stereo hand tracker. ``calib``: a :class:`~blender_handar.calibration.StereoCalibration`.
    ``rectified_input``: the frames are already rectified (by this calibration's R1/P1, or the calibration is
    itself the identity kind). ``independent``: every pair on its own (no identities, hysteresis, smoothing or
    skin adaptation carried between frames)."""

    def __init__(self, calib, settings: TrackerSettings | None = None, rectified_input: bool = False,
                 independent: bool = False, detector=None):
        self.settings = settings or TrackerSettings()
        self.settings.stereo.palm_faces_camera = self.settings.palm_faces_camera  # one setting for both
        self.rig = StereoRig(calib, rectified_input=rectified_input)
        self.independent = bool(independent)
        own_detector = detector is None
        if detector is None:
            from .perception import HandDetector

            # one person, one skin model: the left detector learns it (also from a face in view), the right one
            # shares it; faces are looked for in the left view only (a face has no partner there to pair with)
            left_det = HandDetector(work_width=self.settings.detector_work_width)
            right_det = HandDetector(work_width=self.settings.detector_work_width, use_faces=False,
                                     skin_model=left_det.skin)
            detector = (left_det, right_det)
        elif not isinstance(detector, (tuple, list)):
            detector = (detector, detector)
        self.detectors = tuple(detector)
        self.segmenter = None
        if self.settings.segmentation == "depth" and own_detector:
            st = self.settings.stereo
            self.segmenter = DepthSegmenter(self.rig, self.settings.depth_factor, st.z_min_m, st.z_max_m,
                                            self.settings.detector_work_width)
            self.segmenter.interval = max(1, int(self.settings.depth_interval))
        self._lock = threading.Lock()
        self.debug = False  # True: keep what perception saw in each pair (masks, 2D hands) in ``last_debug``
        self.last_debug: dict | None = None
        self.reset()

    def reset(self) -> None:
        self._had_hands = False
        self.tracks: list[_Track] = []
        self.next_id = 1
        self.frame = 0
        for d in self.detectors:
            if hasattr(d, "reset"):
                d.reset()
        if getattr(self, "segmenter", None) is not None:
            self.segmenter.hist = None
        self._faces: list = []       # face boxes (x, y, w, h) in the left input image, from the last face look
        self._face_age = None        # pairs since that look (None: none yet)

    # --- per frame ---------------------------------------------------------------------------------------------
    def process(self, left, right, t: float | None = None, frame: int | None = None) -> FrameResult:
        with self._lock:
            if frame is None:
                frame = self.frame
            self.frame = frame + 1
            if t is None:
                t = float(frame) / 30.0
            self._now = float(t)
            if self.independent:
                self.tracks, self.next_id = [], 1
                for d in self.detectors:
                    if hasattr(d, "reset"):
                        d.reset()
                if self.segmenter is not None:
                    self.segmenter.hist = None
            timings = {}
            t0 = time.perf_counter()
            hl = hr = None
            depth_pairs = None
            self._mask_left = None
            if self.segmenter is not None:
                faces = self._faces_without_hands(self._look_for_faces(left, timings))
                depth_right = self.settings.right_features == "depth"
                ms = self.segmenter.masks(left, right, refresh=self.independent or not self._had_hands,
                                          exclude=faces, right_view=not depth_right)
                timings["segment"] = (time.perf_counter() - t0) * 1000.0
                if ms is not None:
                    t_f = time.perf_counter()
                    k = self.segmenter.work_scale
                    if self.settings.split_touching:
                        ms = (self._split_touching(ms[0]), ms[1])
                    hl = [h.scaled(k) for h in self.detectors[0].hands_from_mask(
                        ms[0], palm_hints=self._palm_hints(k)) or []]
                    if faces:  # (cut out of the near region already; no hand is reported on one either)
                        hl = [h for h in hl if not any(on_face(h.palm_center, b) for b in faces)]
                    self._mask_left = None if self.independent else (ms[0], k, None)
                    hl += self._rescue_anchor(self.detectors[0], hl, k)
                    if depth_right and len(hl) == 1 and sum(1 for tr in self.tracks if self._live(tr)) <= 1:
                        # (two hands in view: the right mask - the other hand may be merged into this one's blob)
                        depth_pairs = self._pairs_from_depth(hl, k)
                        if depth_pairs is not None:
                            hr = [p[5] for p in depth_pairs]
                    if (hl and ms[1] is None and depth_pairs is None) or (self.debug and ms[1] is None):
                        ms = (ms[0], self.segmenter.right_mask())
                    if hr is None and self.settings.right_features in ("outline", "depth"):
                        hr = [h.scaled(k) for h in outline_hands(ms[1])] if hl else []
                    elif hr is None:
                        hr = [h.scaled(k) for h in self.detectors[1].hands_from_mask(ms[1]) or []]
                    timings["features"] = (time.perf_counter() - t_f) * 1000.0
                    if not hl or (not hr and depth_pairs is None):
                        hl = hr = None
            depth_masks = None if hl is None else (ms[0], ms[1], k)
            if hl is None:  # colour-only perception (also when nothing near was found)
                depth_pairs = None
                hl = self._detect(0, left, timings)
                hl += self._rescue_anchor(self.detectors[0], hl, 1.0)
                hr = self._detect(1, right, timings)
            if self.debug:
                self.last_debug = self._debug_record(depth_masks, hl, hr)
            t1 = time.perf_counter()
            stereo = []
            prevs = [self._predict(h) for h in hl]  # the tracks these hands most likely continue
            expected = [None if p is None or p.position is None else
                        self.rig.depth_to_disparity(float((self.rig.R1 @ p.position)[2])) for p in prevs]
            if depth_pairs is not None:  # each left hand with its own disparity (no right mask)
                pairs = []
                for i, j, pl, pr, d0, _ in depth_pairs:
                    prev = prevs[i]
                    if prev is not None and prev.d0 is not None and abs(d0 - prev.d0) <= self.settings.d0_hold_px:
                        # the dense stereo's search window stays where it was while the depth map's disparity
                        # moves less than this: its disparity steps (and the samples at the window's ends) then do
                        # not change with the depth map's refresh cycle (a still hand: pose jitter)
                        pr = pr + (d0 - prev.d0) * np.array([1.0, 0.0])
                        d0 = prev.d0
                    pairs.append((i, j, pl, pr, d0))
            else:
                pairs = associate(self.rig, hl, hr, self.settings.stereo, expected=expected)
                if self.settings.pair_by_depth:
                    pairs += self._unpaired_by_depth(hl, hr, pairs, depth_masks, expected)
            self._mask_left = None
            t_rect = 0.0
            for i, j, pl, pr, d0 in pairs:
                prev = prevs[i]  # the track this hand most likely continues: its size and position
                sh = stereo_hand(self.rig, hl[i], hr[j], pl, pr, left, right, self.settings.stereo,
                                 dense=self.settings.dense, d0=d0,
                                 radius_m=None if prev is None else prev.radius_m(),
                                 prior_center=None if prev is None or prev.position is None
                                 else self.rig.R1 @ prev.position,
                                 anchor=prev is not None and prev.role == "anchor",
                                 span_limit_m=self._span_limit(prev, hl[i]),
                                 far_webs=None if prev is None or not self.settings.web_frames
                                 else list(prev.far_webs))
                if sh is not None and prev is not None and sh.web_far_m is not None and self.settings.web_frames:
                    prev.far_webs.append(float(sh.web_far_m))
                if prev is not None and depth_pairs is not None:
                    prev.d0 = d0
                if sh is not None and prev is not None and self.settings.span_frames:
                    if sh.span_m is not None:
                        prev.spans.append(float(sh.span_m))
                    else:
                        prev.spans.clear()
                if sh is not None:
                    stereo.append(sh)
            t2 = time.perf_counter()
            meas = [m for m in (self._measure(sh) for sh in stereo) if m is not None]
            for a in meas:  # a hand's size is learnt from open views with no other hand close by
                if a.radius_m is not None and any(float(vnorm(a.center - b.center)) <= 0.15
                                                  for b in meas if b is not a):
                    a.radius_m = None
            if self.segmenter is not None and self.segmenter.last_cached and ms is not None:
                # a pair segmented with an earlier pair's depth gate sees a hand entering the view only in part
                # (cut by the stale gate): such pairs only update the hands already tracked, they start none
                meas = [m for m in meas if any(tr.position is not None and float(vnorm(
                    m.center - tr.position)) <= self.settings.match_gate_m for tr in self.tracks)]
            # the next pair may reuse this pair's depth when hands were found and none are close to each other
            # (the pointer touching the anchor is split by fresh depth only)
            self._had_hands = bool(meas) and all(
                float(vnorm(a.center - b.center)) > 0.15 for i, a in enumerate(meas) for b in meas[i + 1:])
            t3 = time.perf_counter()
            self._left_img = left
            hands = self._update(meas, float(t))
            self._left_img = None
            t4 = time.perf_counter()
            timings.update({"rectify": t_rect, "stereo": (t2 - t1) * 1000.0, "pose": (t3 - t2) * 1000.0,
                            "filter": (t4 - t3) * 1000.0, "total": (t4 - t0) * 1000.0})
            return FrameResult(frame=int(frame), time=float(t), hands=hands, timings=timings)

    def _pairs_from_depth(self, hl, k: float):
        """``right_features="depth"``: each left hand (input pixels; ``k`` input px per mask px) paired with its
        own disparity - the median of the depth pass's disparity map over its blob (DepthSegmenter.blob_disparity)
        - as (i, i, palm_left_rect, palm_right_rect, disparity, right stand-in) with the right view's palm centre
        that disparity along the row; hands outside the depth gate are left out. None when a hand has no such
        disparity (then the right mask is made and associated as in "outline"). The stand-in (an OutlineHand: the
        left outline moved by the disparity, in input pixels - exact for rectified input) is for overlays: the
        dense stereo matches the hand in the right image itself."""
        rig, st = self.rig, self.settings.stereo
        d_lo, d_hi = rig.depth_to_disparity(st.z_max_m), rig.depth_to_disparity(st.z_min_m)
        Lc = rig.rectify_points("left", [h.palm_center for h in hl])
        out = []
        for i, h in enumerate(hl):
            c = _pts(h, "contour")
            d = self.segmenter.blob_disparity(c / k, np.asarray(h.palm_center, np.float64) / k,
                                              float(h.palm_radius) / k) if len(c) >= 3 else None
            if d is None:
                return None
            if not d_lo * 0.9 <= d <= d_hi * 1.1:
                continue
            if self.settings.d0_step_px > 0:  # (the dense sweep's result moves with its window's phase: see d0_step_px)
                d = round(d / self.settings.d0_step_px) * self.settings.d0_step_px
            pr = np.array([Lc[i, 0] - d, Lc[i, 1]])
            dx = np.array([d, 0.0])
            x, y, w, hh = h.bbox
            stand_in = OutlineHand(np.round(c - dx).astype(np.int32), (int(round(x - d)), y, w, hh), float(h.area),
                                   (float(h.palm_center[0] - d), float(h.palm_center[1])), float(h.palm_radius))
            out.append((i, i, Lc[i], pr, float(d), stand_in))
        return out

    def _unpaired_by_depth(self, hl, hr, pairs, depth_masks, expected) -> list:
        """Left hands the outline association left unpaired while the right view holds fewer blobs than the left
        (the hands touch in the right view only - parallax - and its one blob's outline belongs to both: no row
        shift fits either hand), paired by their depth-map disparity instead (:meth:`_pairs_from_depth`; held-out
        demo seed 64 frames 35-45: the anchor, apart from the other hand's fist in the left view, went unmeasured
        and lost its role). A disparity more than 25 % (and 10 px) away from the hand's track's is not taken (as in
        :func:`associate`). The right stand-ins are appended to ``hr``. Depth segmentation, tracking mode only."""
        if depth_masks is None or self.segmenter is None or self.independent or len(hr) >= len(hl):
            return []
        done = {i for i, *_ in pairs}
        out = []
        for i in range(len(hl)):
            if i in done:
                continue
            got = self._pairs_from_depth([hl[i]], depth_masks[2])
            if not got:
                continue
            _, _, pl, pr, d0, stand_in = got[0]
            e = expected[i]
            if e is not None and abs(d0 - e) > max(10.0, 0.25 * e):
                continue
            hr.append(stand_in)
            out.append((i, len(hr) - 1, pl, pr, d0))
        return out

    def _look_for_faces(self, left, timings) -> list:
        """Face boxes in the left image (OpenCV's Haar cascades, perception.faces, on a copy ``face_width`` px wide,
        faces at least ``face_min`` of its width: a face within the depth gate, <= 0.85 m, is >= 0.22 of it at
        600 px focal length). Looked for on the first pair, then every ``face_interval`` pairs (faces move slowly;
        4-20 ms a look), on every pair in independent mode; [] when ``face_interval`` is 0. The time goes to the
        segment stage."""
        st = self.settings
        if not st.face_interval:
            return []
        if not (self.independent or self._face_age is None or self._face_age + 1 >= st.face_interval):
            self._face_age += 1
            return self._faces
        from .perception.faces import detect_faces

        t0 = time.perf_counter()
        self._faces = detect_faces(left, work_width=int(st.face_width), min_size_frac=float(st.face_min))
        self._face_age = 0
        timings["segment"] = timings.get("segment", 0.0) + (time.perf_counter() - t0) * 1000.0
        return self._faces

    def _faces_without_hands(self, faces) -> list:
        """The face boxes whose central half holds no live track's palm centre: a box there is a hand the cascades
        took for a face, or a hand held in front of the face - either way cutting it out would cut the hand."""
        if not faces or not self.tracks:
            return faces
        pts = [tr.px for tr in self.tracks if tr.last is not None and self._live(tr)]
        return [(x, y, w, h) for (x, y, w, h) in faces
                if not any(x + 0.25 * w <= u <= x + 0.75 * w and y + 0.25 * h <= v <= y + 0.75 * h for (u, v) in pts)]

    def _live(self, tr) -> bool:
        """The track was seen within the hold time (its last position and pose still stand)."""
        return tr.last_seen is not None and self._now - tr.last_seen <= self.settings.hold_s

    def _palm_hints(self, k: float) -> list:
        """The live anchor's last palm centre in left-mask pixels (``k`` input px per mask px), for the detector
        (``hands_from_mask(palm_hints=)``): where the other hand's fist covers the palm, the fingers held together
        are the widest part and took the palm circle (``TrackerSettings.palm_hint``)."""
        if not self.settings.palm_hint or self.independent:
            return []
        return [(tr.px[0] / k, tr.px[1] / k) for tr in self.tracks
                if tr.role == "anchor" and tr.last is not None and self._live(tr)]

    def _split_touching(self, mask):
        """The left depth mask with touching hands cut apart: while two or more tracks are live but the mask
        holds fewer hand-sized blobs, the detector's finger-bridge cut (a part thinner than a finger that joins two
        solid hand-sized pieces: the pointer's fingers on the anchor's thumb, at the same depth, so the depth split
        leaves them joined) runs on it, as it does on single images. Otherwise the mask is returned as it is (the
        cut costs ~0.3 ms a pair; the blob count ~0.03)."""
        import cv2

        live = sum(1 for tr in self.tracks if self._live(tr))
        if live < 2:
            return mask
        det = self.detectors[0]
        if not hasattr(det, "_cut_finger_bridges"):
            return mask
        m01 = (np.asarray(mask) > 0).view(np.uint8)
        _, _, st, _ = cc_stats(m01)
        min_area = max(12.0, float(det.min_area_frac) * m01.size)
        if int(np.count_nonzero(st[1:, cv2.CC_STAT_AREA] >= 4 * min_area)) >= live:
            return mask
        cut = det._cut_finger_bridges(m01)
        return mask if cut is m01 else cut * np.uint8(255)

    def _debug_record(self, depth_masks, hl, hr) -> dict:
        """What perception saw in this pair, in input-image pixels (for :func:`overlay.draw_tracking_debug`):
        the left and right hand masks (work resolution, ``mask_scale`` input pixels per mask pixel; None on the
        colour-only path), the 2D hands of both views and the left view's rejected candidates with the reason."""
        det = self.detectors[0]
        k = 1.0 if depth_masks is None else float(depth_masks[2])
        rejected = []
        if hasattr(det, "rejected_candidates"):
            rejected = [(h if k == 1.0 else h.scaled(k), why) for h, why in det.rejected_candidates()]
        seg = self.segmenter
        return {"depth": depth_masks is not None,
                "cached": bool(depth_masks is not None and seg is not None and seg.last_cached),
                "mask_left": None if depth_masks is None else depth_masks[0],
                "mask_right": None if depth_masks is None else depth_masks[1],
                "mask_scale": k, "hands_left": list(hl), "hands_right": list(hr), "rejected_left": rejected}

    def _predict(self, hand):
        """The track this left-view hand most likely continues (the nearest last image position within 2.5 palm
        radii, seen within the hold time), or None (a new hand, or independent mode)."""
        if self.independent or not self.tracks:
            return None
        rescued = self._rescued_track(hand)
        if rescued is not None:
            return rescued
        p = np.asarray(hand.palm_center, np.float64)
        best, best_d = None, 2.5 * float(hand.palm_radius)
        for tr in self.tracks:
            if tr.last is None or not self._live(tr):
                continue
            d = float(vnorm(p - np.asarray(tr.px, np.float64)))
            if d < best_d:
                best, best_d = tr, d
        return best

    def _rescued_track(self, hand):
        """The track a hand taken back by :meth:`_rescue_anchor` continues (None for any other hand)."""
        tid = _rescued(hand)
        return next((tr for tr in self.tracks if tr.id == tid), None) if tid else None

    def _blob_label(self, uv) -> int:
        """The label of the left depth mask's connected component at a left-image pixel (0: background, or no
        depth mask this frame)."""
        import cv2

        mk = getattr(self, "_mask_left", None)
        if mk is None:
            return 0
        mask, k, lab = mk
        if lab is None:
            lab = cv2.connectedComponents((np.asarray(mask) > 0).view(np.uint8), connectivity=8)[1]
            self._mask_left = (mask, k, lab)
        h, w = lab.shape
        u = min(max(int(round(float(uv[0]) / k)), 0), w - 1)
        v = min(max(int(round(float(uv[1]) / k)), 0), h - 1)
        return int(lab[v, u])

    def _rescue_anchor(self, det, hl, k: float) -> list:
        """The anchor's own blob when the left detector dropped it as "smaller than the first hand" (the pointer's
        fist covers part of the anchor's palm: its palm circle shrinks, or jumps towards the fingers, next to the
        pointer's): while no reported hand continues the anchor, a candidate is taken back (one at most) when its
        palm centre is within 2.5 palm radii of the anchor's last one, or lies in the same blob of the left depth
        mask as that centre while no reported hand does (touching hands merged into one blob: not taken back). Its
        pose is used only when it agrees with the anchor's last one (``forced``), else the last pose is held as
        before. ``k``: the scale from the detector's reported hands to the left image."""
        if self.independent or not self.tracks:
            return []
        anchor = next((tr for tr in self.tracks if tr.role == "anchor" and tr.last is not None and self._live(tr)),
                      None)
        if anchor is None or any(self._predict(h) is anchor for h in hl):
            return []
        s = float(getattr(det, "_last_scale", 1.0) or 1.0)
        best, best_d = None, None
        blob = None
        for cand in getattr(det, "last_candidates", None) or []:
            hand, _score, why = cand
            if why != SMALLER_THAN_FIRST:
                continue  # rejected on its own (noise, a face, a low score): not a hand
            f = k / s
            h = copy.copy(hand) if abs(f - 1.0) < 1e-12 else hand.scaled(f)  # (a copy: the mark below)
            if self._predict(h) is not anchor:
                if blob is None:
                    blob = self._blob_label(anchor.px)
                    if blob and any(self._blob_label(o.palm_center) == blob for o in hl):
                        blob = 0
                if not blob or self._blob_label(h.palm_center) != blob:
                    continue
            d = float(vnorm(np.asarray(h.palm_center, np.float64) - np.asarray(anchor.px, np.float64)))
            if best is None or d < best_d:
                best, best_d = h, d
        if best is None:
            return []
        best.details = dict(getattr(best, "details", None) or {}, rescued=anchor.id)
        return [best]

    def _span_limit(self, tr, hand):
        """The still anchor's shortest recent far end -> wrist span (m), else None (and its spans forgotten when
        the hand moves)."""
        if tr is None or not self.settings.span_frames:
            return None
        tips = np.asarray(hand.fingertips, np.float64).reshape(-1, 2)
        still = False
        ref = tr.tips_ref if tr.tips_ref is not None else tr.tips_px
        if ref is not None and len(tips) >= 3 and len(tips) == len(ref[0]):
            d = np.linalg.norm(tips[:, None, :] - ref[0][None, :, :], axis=2).min(axis=1)
            still = median(d) <= self.settings.still_tips_r * ref[1]
            # at rest (the pose filter's rest parameters): tighter, and the palm no bigger or smaller (a hand
            # moving towards the camera spreads its fingertips by little)
            tr.still = bool(median(d) <= self.settings.rest_tips_r * ref[1]
                            and abs(float(hand.palm_radius) - ref[1]) <= self.settings.rest_radius * ref[1])
        else:
            tr.still = False
        if not still:
            tr.spans.clear()
            tr.tips_ref = (tips, float(hand.palm_radius)) if len(tips) >= 3 else None
            return None
        if tr.tips_ref is None:
            tr.tips_ref = ref
        if tr.role != "anchor" or len(tr.spans) < 3:
            return None
        return float(min(tr.spans))

    def _detect(self, k, image, timings):
        det = self.detectors[k]
        t0 = time.perf_counter()
        hands = det.detect(image)
        el = (time.perf_counter() - t0) * 1000.0
        stage = getattr(det, "last_timings", None)
        if isinstance(stage, dict) and "segment" in stage:
            timings["segment"] = timings.get("segment", 0.0) + float(stage["segment"])
            timings["features"] = timings.get("features", 0.0) + el - float(stage["segment"])
        else:
            timings["segment"] = timings.get("segment", 0.0) + el
            timings.setdefault("features", 0.0)
        return list(hands or [])

    def _measure(self, sh) -> Measurement | None:
        rig, st = self.rig, self.settings
        R1 = rig.R1
        center = unrectify_points(sh.palm_center, R1)
        hand = sh.left
        tips = [None if p is None else unrectify_points(p, R1) for p in sh.fingertips]
        normal = pose = None
        if sh.plane_normal is not None:
            n_rect = np.asarray(sh.plane_normal, np.float64)
            # +Y: towards the middle finger's base, from the left view's features lifted onto the palm plane
            ydir = self._towards_middle(sh, n_rect)
            normal = orient_normal(unrectify_points(n_rect, R1), center, st.palm_faces_camera)
            if ydir is not None:
                y = unrectify_points(ydir, R1)
                try:
                    pose = palm_frame(center, normal, y)
                except ValueError:
                    pose = None
        if normal is None:
            normal = -center / max(vnorm(center), 1e-9)  # unknown: towards the camera
        fingertips = [p for p in _order_fingertips(hand, tips) if p is not None]
        # a hand taken back for the anchor, or whose palm circle the anchor's last centre placed (the other hand
        # covers part of it): its pose is used only when it agrees with the last one
        rescued = bool(_rescued(hand)) or bool((getattr(hand, "details", None) or {}).get("palm_hint"))
        learn = sh.radius_m if getattr(hand, "posture", None) == "open" and sh.plane_normal is not None \
            and not rescued else None
        zf = float(sh.palm_center[2]) / float(rig.f)
        return Measurement(hand=hand, center=center, normal=normal, pose=pose, fingertips=fingertips,
                           palm_center_px=tuple(float(v) for v in hand.palm_center),
                           image_x=float(hand.palm_center[0]), radius_m=learn,
                           area_m2=float(getattr(hand, "area", 0.0)) * zf * zf,
                           forced=rescued or (getattr(hand, "posture", None) != "open"
                                              and int(hand.extended_fingers) < 3))

    def _towards_middle(self, sh, n_rect):
        """Direction (rectified frame) from the palm centre towards the middle finger's base: the detector's
        wrist->fingers direction lifted onto the palm plane (stereo), else the mean of the fingertips."""
        if sh.axis is not None:
            return sh.axis
        rig = self.rig
        hand = sh.left
        tips = np.asarray(sh.fingertips_left_rect, np.float64).reshape(-1, 2)
        ti = getattr(hand, "thumb_index", None)
        keep = [i for i in range(len(tips)) if i != ti]
        if not keep:
            return None
        X = ray_plane(rig.ray(tips[keep].mean(axis=0)), sh.palm_center, n_rect)
        if X is None:
            return None
        v = X - sh.palm_center
        return v if vnorm(v) > 1e-6 else None

    # --- over time ---------------------------------------------------------------------------------------------
    def _update(self, meas: list, t: float) -> list:
        st = self.settings
        # identities: the best one-to-one assignment (few hands: exhaustive) of measurements to tracks within the
        # gate; cost = 3D distance + a penalty when the posture differs from the track's (the other hand often
        # comes close to the anchor to interact with its content)
        import itertools

        cost = {}
        for ti, tr in enumerate(self.tracks):
            for mi, m in enumerate(meas):
                d = float(vnorm(m.center - tr.position))
                if d <= st.match_gate_m:
                    cost[ti, mi] = d + (st.posture_switch_cost_m if m.hand.posture != tr.posture else 0.0)
        assign = {}
        best_key = None
        nt, nm = len(self.tracks), len(meas)
        for k in range(min(nt, nm), 0, -1):
            for tis in itertools.combinations(range(nt), k):
                for mis in itertools.permutations(range(nm), k):
                    if all((a, b) in cost for a, b in zip(tis, mis)):
                        c = sum(cost[a, b] for a, b in zip(tis, mis))
                        key = (-k, c)
                        if best_key is None or key < best_key:
                            best_key = key
                            assign = {b: self.tracks[a] for a, b in zip(tis, mis)}
            if assign:
                break
        anchor = next((tr for tr in self.tracks if tr.role == "anchor"), None)
        if anchor is not None and anchor.raw_pose is not None and all(tr is not anchor for tr in assign.values()):
            # the anchor got no measurement, but one agrees with its last measured pose (position, palm normal and
            # +Y: _consistent): that is the anchor - the other hand's track that took it by distance and posture
            # jumped onto the anchor (held-out demo seed 64 frame 52: the pointer's track, 99 mm away, took the
            # anchor's open view from the anchor's track whose last view read "other")
            agree = [(float(vnorm(m.center - anchor.raw_pose[:3, 3])), mi) for mi, m in enumerate(meas)
                     if self._consistent(anchor, m, t)]
            if agree:
                assign[min(agree)[1]] = anchor
        for mi, m in enumerate(meas):
            if mi not in assign:
                tr = _Track(self.next_id, st)
                tr.created = t
                self.next_id += 1
                self.tracks.append(tr)
                assign[mi] = tr
        seen = {}
        for mi, m in enumerate(meas):
            tr = assign[mi]
            seen[id(tr)] = m
            tr.last_seen = t
            tr.position = m.center
            tr.image_x = m.image_x
            tr.px = m.palm_center_px
            tr.tips_px = (np.asarray(m.hand.fingertips, np.float64).reshape(-1, 2), float(m.hand.palm_radius))
            hd = getattr(m.hand, "handedness", "unknown")
            if hd in ("left", "right"):
                tr.handedness = hd
            tr.posture = tr.hyst.update(m.hand.posture, float(getattr(m.hand, "confidence", 1.0)))
            if tr.areas and m.area_m2 and len(tr.areas) >= 3 and \
                    m.area_m2 > st.merged_area * median(tr.areas):
                m.merged = True  # the other hand (or something else) merged into this one's silhouette
            elif m.radius_m is not None:  # learn the hand's size from clean open views
                tr.radii.append(float(m.radius_m))
                tr.areas.append(float(m.area_m2))
        # roles: the anchor keeps its role while visible (or held)
        anchor = next((tr for tr in self.tracks if tr.role == "anchor"), None)
        if anchor is not None and t - anchor.last_seen > st.hold_s:
            anchor.role = "pointer"  # lost: no longer carries content
            anchor.was_anchor = True
            anchor = None
        if anchor is not None and (id(anchor) not in seen or seen[id(anchor)].hand.posture != "open"):
            # the anchor is out of sight or not open: a hand that appeared since it was last open, open and with
            # a pose, takes over at once (most likely the anchor itself, re-detected beyond the identity gate)
            # (only when the anchor itself is out of sight: a newcomer next to a visible anchor is the other hand)
            newcomers = [tr for tr in self.tracks if tr is not anchor and id(tr) in seen
                         and id(anchor) not in seen and tr.created > anchor.last_open
                         and seen[id(tr)].hand.posture == "open" and seen[id(tr)].pose is not None]
            # ... and so does the hand that carried the content before this anchor took it (the anchor's own track,
            # after the other hand's track took the role over in a merge, or while the anchor's was lost): open
            # with a pose while the anchor is out of sight (held-out demo seed 64 frames 53-59: the pointer's track
            # held the role after leaving the view while the former anchor was tracked open in plain view)
            returning = [tr for tr in self.tracks if tr is not anchor and tr.was_anchor and id(tr) in seen
                         and id(anchor) not in seen and seen[id(tr)].hand.posture == "open"
                         and seen[id(tr)].pose is not None]
            if newcomers or returning:
                anchor.role = "pointer"
                anchor.was_anchor = False
                anchor = None
                cands = returning or newcomers
            else:
                cands = []
        else:
            cands = None
        if anchor is None:
            if cands is None or not cands:
                cands = [tr for tr in self.tracks if id(tr) in seen and tr.posture == "open"
                         and seen[id(tr)].pose is not None]
            if st.anchor_claim_s > 0:
                # the anchor keeps its role while visible: one that lost it moments ago (out of sight for longer
                # than the hold time) and is seen again, not yet open (fingers behind the other hand, or closing),
                # still claims it - the other hand does not take the content over until the anchor has been away
                # or closed for anchor_claim_s since it was last open (held-out demo seed 64 frames 42-: the
                # pointer's fist read open took the content 134 mm away)
                # (a former anchor missed in this one frame - seen within the hold time - claims it as well: the
                # other hand's track reading open next to it took the role at the first frame the anchor's
                # detection failed; held-out demo seed 64 frame 48)
                former = [tr for tr in self.tracks if tr.was_anchor and (id(tr) in seen or self._live(tr))
                          and t - tr.last_open <= st.anchor_claim_s]
                if former:
                    cands = [tr for tr in cands if tr in former]
            if cands:
                anchor = min(cands, key=self._anchor_preference)
                anchor.role = "anchor"
                anchor.last_open = t
        out = []
        for tr in list(self.tracks):
            age = t - tr.last_seen
            m = seen.get(id(tr))
            if m is not None:
                m = self._stabilise_axis(tr, m, t)
                if m.forced and m.pose is not None and not self._consistent(tr, m, t):
                    m = dataclasses.replace(m, pose=None)
            if (m is not None and tr.role == "anchor" and (m.hand.posture != "open" or _rescued(m.hand))
                    and tr.last is not None
                    and tr.last.camera_from_palm is not None and t - tr.last_open <= st.hold_s
                    and not self._consistent(tr, m, t)):
                # the anchor seen but not open (partly hidden, or closing): its palm pose from this view is not
                # reliable; hold the last open pose briefly
                # (in the role it has now: it may have taken the role this frame)
                res = dataclasses.replace(tr.last, state="held", role=tr.role, raw_camera_from_palm=None,
                                          posture=tr.posture, extended_fingers=int(m.hand.extended_fingers),
                                          palm_center_px=list(m.palm_center_px))
            elif m is not None:
                res = self._result(tr, m, t)
                if m.hand.posture == "open" and m.pose is not None:
                    tr.last_open = t
            elif age <= st.hold_s and tr.last is not None:
                res = dataclasses.replace(tr.last, state="held", role=tr.role, raw_camera_from_palm=None)
            elif age <= st.forget_s and tr.last is not None:
                res = dataclasses.replace(tr.last, state="lost", camera_from_palm=None, raw_camera_from_palm=None,
                                          role="anchor" if tr.was_anchor or tr.role == "anchor"
                                          else tr.role)
            else:
                self.tracks.remove(tr)
                continue
            out.append(res)
        # one anchor at most in the output: a lost former anchor is reported as lost anchor only if no new anchor
        if any(r.role == "anchor" and r.state != "lost" for r in out):
            for r in out:
                if r.role == "anchor" and r.state == "lost":
                    r.role = "pointer"
        if not self.independent and self.settings.merged_motion:
            for tr in self.tracks:
                if tr.role == "anchor" and tr.last is not None and tr.last_seen == t:
                    self._remember_patch(tr, tr.last)
        out.sort(key=lambda r: (r.role != "anchor", r.state != "tracking", r.id))
        return out

    def _consistent(self, tr, m, t) -> bool:
        """A measured pose that agrees with the track's last measured one (within the hold time): the anchor
        partly hidden behind the other hand still shows its palm plane and far end, so a pose close to the last
        one is kept (tracking) instead of held."""
        st = self.settings
        dt = t - tr.raw_time
        if m.pose is None or tr.raw_pose is None or dt > 2 * st.hold_s:
            return False
        P, Q = np.asarray(m.pose), tr.raw_pose
        return (float(vnorm(P[:3, 3] - Q[:3, 3])) <= st.consistent_m + 0.1 * dt
                and float(P[:3, 2] @ Q[:3, 2]) >= math.cos(math.radians(st.consistent_deg))
                and float(P[:3, 1] @ Q[:3, 1]) >= math.cos(math.radians(st.consistent_deg)))

    def _stabilise_axis(self, tr, m, t):
        """+Y (towards the middle finger) turning by more than ``axis_jump_deg`` from one frame to the next is the
        detector's wrist->fingers direction failing (the other hand merged into the silhouette), not the hand:
        keep the last +Y (put onto this frame's palm plane) until the new direction has held for
        ``axis_jump_frames`` frames. A clean open view (5 fingers) is trusted up to ``axis_flip_deg``: beyond that
        (+Y flipped) it is the other hand's fingers at the palm read as this one's far end (demo seed 63 frames
        52-57, the pointer open at the anchor's palm: +Y turned 150-180 deg in one frame)."""
        st = self.settings
        P = m.pose
        if P is None:
            return m
        P = np.asarray(P, np.float64)
        y_meas = P[:3, 1].copy()
        ref = tr.raw_pose
        if ref is None or t - tr.raw_time > st.hold_s:
            tr.axis_meas, tr.axis_jumps = y_meas, 0
            return m
        if m.merged:
            # the palm plane of this frame, +Y of the last pose, and the last position moved by the image motion of
            # the palm (phase correlation of the palm patch): the merged silhouette's centre and direction belong
            # to neither hand
            return self._keep_last(tr, m, P, ref)
        clean = (m.hand.posture == "open" and int(m.hand.extended_fingers) >= 5)
        limit = st.axis_flip_deg if clean else st.axis_jump_deg
        if not limit:
            tr.axis_meas, tr.axis_jumps = y_meas, 0
            return m
        if float(y_meas @ ref[:3, 1]) >= math.cos(math.radians(limit)):
            tr.axis_meas, tr.axis_jumps = y_meas, 0
            return m
        # a jump: count how long the new direction has held (against the previous measured one)
        same = tr.axis_meas is not None and float(y_meas @ tr.axis_meas) >= math.cos(math.radians(limit))
        tr.axis_jumps = tr.axis_jumps + 1 if same else 1
        tr.axis_meas = y_meas
        if tr.axis_jumps >= st.axis_jump_frames:
            return m
        if st.axis_jump_position == "all" or (st.axis_jump_position == "flip" and clean):
            # the centre rule measured along the wrong direction (from the wrong far end): the position too
            return self._keep_last(tr, m, P, ref)
        try:
            pose = palm_frame(P[:3, 3], P[:3, 2], ref[:3, 1])
        except ValueError:
            return m
        return dataclasses.replace(m, pose=pose)

    def _keep_last(self, tr, m, P, ref):
        """The measurement with this frame's palm plane, the last pose's +Y and its position on this plane, moved by
        the palm patch's image motion when known."""
        n = P[:3, 2]
        c = ref[:3, 3] - float((ref[:3, 3] - P[:3, 3]) @ n) * n
        moved = self._patch_motion(tr, P[:3, 3], n)
        if moved is not None:
            c = moved
        try:
            pose = palm_frame(c, n, ref[:3, 1])
        except ValueError:
            return m
        return dataclasses.replace(m, pose=pose, center=c)

    def _patch_motion(self, tr, point, normal):
        """The anchor's palm centre moved by the image motion of its palm patch since the last frame (phase
        correlation of the left view around the last centre), on the plane (point, normal) of this frame; None
        when unknown or unsure."""
        import cv2

        img = getattr(self, "_left_img", None)
        if img is None or tr.patch is None:
            return None
        cur = self._grey_patch(img, tr.patch_uv)
        if cur is None or cur.shape != tr.patch.shape:
            return None
        win = cv2.createHanningWindow(cur.shape[::-1], cv2.CV_32F)
        (dx, dy), response = cv2.phaseCorrelate(tr.patch, cur, win)
        if response < 0.05 or math.hypot(dx, dy) > 0.5 * cur.shape[0]:
            return None
        return ray_plane(self._ray_of((tr.patch_uv[0] + dx, tr.patch_uv[1] + dy)), point, normal)

    def _px_of(self, X):
        """Pixel of the left INPUT image (raw, or rectified with ``rectified_input``) of a point in the unrectified
        left camera frame."""
        import cv2

        rig = self.rig
        if rig.rectified_input:
            return rig.project(rig.R1 @ np.asarray(X, np.float64))[0]
        c = rig.calib
        return cv2.projectPoints(np.asarray(X, np.float64).reshape(1, 1, 3), np.zeros(3), np.zeros(3),
                                 c.K1, c.D1)[0].reshape(2)

    def _ray_of(self, uv):
        """Ray (unrectified left camera frame) through a pixel of the left input image."""
        import cv2

        rig = self.rig
        if rig.rectified_input:
            return rig.ray(uv) @ rig.R1  # rectified ray -> unrectified (R1^T r)
        c = rig.calib
        return np.append(cv2.undistortPoints(np.asarray(uv, np.float64).reshape(1, 1, 2), c.K1, c.D1).reshape(2), 1.0)

    @staticmethod
    def _grey_patch(img, uv, half: int = 48):
        import cv2

        u, v = int(round(uv[0])), int(round(uv[1]))
        h, w = img.shape[:2]
        if u - half < 0 or v - half < 0 or u + half > w or v + half > h:
            return None
        p = img[v - half:v + half, u - half:u + half]
        return (cv2.cvtColor(p, cv2.COLOR_BGR2GRAY) if p.ndim == 3 else p).astype(np.float32)

    def _remember_patch(self, tr, res):
        """The anchor's palm patch of this frame, around its palm centre (for :meth:`_patch_motion`)."""
        img = getattr(self, "_left_img", None)
        tr.patch = None
        if img is None or res.raw_camera_from_palm is None:
            return
        uv = self._px_of(np.asarray(res.raw_camera_from_palm, np.float64)[:3, 3])
        tr.patch = self._grey_patch(img, uv)
        tr.patch_uv = (float(uv[0]), float(uv[1]))

    def _anchor_preference(self, tr):
        side = self.settings.anchor_hand
        if side not in ("left", "right"):
            return (0, -0.0)
        if tr.handedness == side:
            return (0, 0.0)
        if tr.handedness != "unknown":
            return (2, 0.0)
        # head-mounted view: the user's left hand appears on the left of the image
        return (1, tr.image_x if side == "left" else -tr.image_x)

    def _result(self, tr: _Track, m: Measurement, t: float) -> HandResult:
        st = self.settings
        pose = m.pose
        if pose is not None:
            tr.raw_pose, tr.raw_time = np.asarray(pose, np.float64), t
        center, normal = m.center, m.normal
        if pose is not None and st.smoothing and not self.independent:
            pose = tr.filter(pose, t, still=tr.still)
            center, normal = pose[:3, 3], pose[:3, 2]
        elif st.smoothing and not self.independent:
            tr.filter.pos(center, t)
        hand = m.hand
        res = HandResult(
            id=tr.id, role=tr.role, posture=tr.posture, extended_fingers=int(hand.extended_fingers),
            confidence=float(getattr(hand, "confidence", 0.0)), palm_center_px=list(m.palm_center_px),
            palm_center_m=[float(v) for v in center], fingertips_m=[[float(v) for v in p] for p in m.fingertips],
            palm_normal=[float(v) for v in normal],
            camera_from_palm=None if pose is None else np.asarray(pose).tolist(), state="tracking",
            handedness=tr.handedness, raw_camera_from_palm=None if m.pose is None else np.asarray(m.pose).tolist())
        tr.last = res
        return res


class TrackerThread:
    """Run a tracker on a frame source in a worker thread; the main thread reads :meth:`latest`.

    ``source`` yields frames: objects with ``left``, ``right``, ``time`` (and optionally ``index``) such as
    :class:`~blender_handar.sources.StereoFrame`, or ``(left, right, t)`` tuples. ``on_result`` (optional) is
    called in the worker thread with each FrameResult (e.g. to write tracking.jsonl)."""

    def __init__(self, source, tracker: Tracker, on_result=None):
        self.source = source
        self.tracker = tracker
        self.on_result = on_result
        self._lock = threading.Lock()
        self._latest = None
        self._stop = threading.Event()
        self._thread = None
        self.error: BaseException | None = None
        self.count = 0

    def start(self) -> "TrackerThread":
        self._thread = threading.Thread(target=self._run, name="handar-tracker", daemon=True)
        self._thread.start()
        return self

    def _run(self):
        try:
            for fr in self.source:
                if self._stop.is_set():
                    break
                if isinstance(fr, tuple):
                    left, right, t = fr[:3]
                    idx = None
                else:
                    left, right, t, idx = fr.left, fr.right, fr.time, getattr(fr, "index", None)
                res = self.tracker.process(left, right, t, frame=idx)
                with self._lock:
                    self._latest = res
                    self.count += 1
                if self.on_result is not None:
                    self.on_result(res)
        except BaseException as exc:  # reported to the main thread via .error
            self.error = exc

    def latest(self) -> FrameResult | None:
        with self._lock:
            return self._latest

    def stop(self, timeout: float | None = 2.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def join(self, timeout: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout)
