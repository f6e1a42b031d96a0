"""Frame sources: one interface that yields timestamped stereo pairs (left, right) from

=================  =====================================================================================
``cameras``        two camera devices (``cv2.VideoCapture(i)``, ``cv2.VideoCapture(j)``)
``sbs-camera``     one side-by-side stereo device; each frame is split into a left and a right half
``videos``         two video files (left, right)
``sbs-video``      one side-by-side video file
``images``         left/right image globs (``'DIR/left*.jpg'``), paired in natural sort order
``session``        a recorded session folder (:mod:`blender_handar.session`)
=================  =====================================================================================

Every source has ``read() -> StereoFrame | None`` (``None`` at the end), iteration, ``poll()`` (non-blocking:
the newest pair not yet returned, or ``None``), ``image_size`` (width, height of ONE image), ``fps``, ``is_live``,
``frame_count`` (``None`` for live sources), ``stats``, ``close()`` and is a context manager. Build one with
:func:`open_source` from a :class:`SourceSpec`, or from command-line options with :func:`add_source_arguments` +
:func:`source_from_args`.

Cameras and video files go through the same :class:`CaptureSource`: a background thread grabs the frames of both
captures first (``grab()`` left, ``grab()`` right) and only then decodes them (``retrieve()``), so the two frames
of a pair are as close in time as the hardware allows, stamps the pair with ``time.monotonic()`` and puts it into
a small queue. Live (cameras, or videos with ``live=True``): the queue drops its OLDEST pair when full and
``read()`` returns the newest pair, so the consumer never works on stale frames and never waits for the camera
longer than one frame period. Offline (videos by default): the queue blocks instead, every frame is delivered
in order (decoding runs ahead of the consumer on the other core).

:class:`Rectifier` undistorts and rectifies pairs with maps computed once (``cv2.initUndistortRectifyMap``) and
``cv2.remap`` per pair; ``open_source(spec, calibration=...)`` applies it to every pair.

This module imports OpenCV lazily so that command-line parsers can use :func:`add_source_arguments` cheaply.
"""

from __future__ import annotations

import collections
import dataclasses
import glob
import os
import re
import threading
import time
from typing import Iterator

import numpy as np

from .errors import HandARError

IMAGE_EXTENSIONS = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp", ".pgm", ".ppm", ".pnm", ".jp2")
VIDEO_EXTENSIONS = (".mp4", ".m4v", ".avi", ".mkv", ".mov", ".webm", ".mpg", ".mpeg", ".wmv", ".ogv", ".flv",
                    ".mjpg", ".mjpeg", ".ts", ".mts", ".y4m", ".h264", ".264")
KINDS = ("cameras", "sbs-camera", "videos", "sbs-video", "images", "session", "files")
DEFAULT_IMAGE_FPS = 30.0


@dataclasses.dataclass
class StereoFrame:
    """One stereo pair. ``time`` is seconds since the source started: measured with ``time.monotonic()`` when the
    pair was grabbed for live sources, the media time (``index / fps``) for video files read offline, the recorded
    time for sessions. ``index`` counts the pairs the source produced: for a live source a gap in the indices is a
    dropped pair. ``wall_time`` (``time.time()`` at grab) is set for camera/video captures."""

    index: int
    time: float
    left: np.ndarray
    right: np.ndarray
    wall_time: float | None = None

    @property
    def image_size(self) -> tuple[int, int]:
        h, w = self.left.shape[:2]
        return w, h


@dataclasses.dataclass
class SourceSpec:
    """What to open. ``kind`` is one of :data:`KINDS`:

    - ``cameras``: ``left``, ``right`` device indices; ``sbs-camera``: ``device``
    - ``videos``: ``left``, ``right`` video paths; ``sbs-video``: ``path``
    - ``images``: ``left``, ``right`` globs (a folder means all images in it; a plain file is one image)
    - ``session``: ``path`` (session folder)
    - ``files``: ``left``, ``right`` are detected as image globs or video files (what ``--left/--right`` take)

    Options: ``fps`` (image globs: nominal rate, default 30; videos: override the file's rate; cameras: requested
    rate), ``live`` (video files read like a camera: drop-oldest queue; cameras are always live), ``pace`` (deliver
    no faster than ``fps``), ``size`` (requested camera resolution (w, h) per camera, or of the whole
    side-by-side frame), ``queue_size``.
    """

    kind: str
    left: str | int | None = None
    right: str | int | None = None
    path: str | None = None
    device: int | None = None
    fps: float | None = None
    live: bool | None = None
    pace: bool = False
    size: tuple[int, int] | None = None
    queue_size: int | None = None

    def describe(self) -> str:
        k = self.kind
        if k == "cameras":
            return f"camera devices {self.left} (left) and {self.right} (right)"
        if k == "sbs-camera":
            return f"side-by-side camera device {self.device}"
        if k == "sbs-video":
            return f"side-by-side video {self.path}"
        if k == "session":
            return f"session {self.path}"
        return f"{k} {self.left} (left) and {self.right} (right)"


# --------------------------------------------------------------------------------------------------------------
# base class


class FrameSource:
    """Common interface of all frame sources (see the module docstring)."""

    kind: str = "?"
    description: str = ""
    is_live: bool = False
    image_size: tuple[int, int] = (0, 0)
    fps: float = 0.0
    frame_count: int | None = None
    calibration = None  # a session's own calibration (StereoCalibration), else None

    def __init__(self):
        self._closed = False
        self.ended = False
        self.delivered = 0

    def read(self) -> StereoFrame | None:
        """The next pair (offline: in order; live: the newest), or ``None`` at the end of the source."""
        raise NotImplementedError

    def _next_index(self) -> int | None:
        """For sources read in order (globs, sessions): the index of the next pair, or None at the end."""
        if self._closed:
            raise HandARError("frame source is closed")
        if self._next >= self.frame_count:
            self.ended = True
            return None
        return self._next

    def poll(self) -> StereoFrame | None:
        """Never blocks on a camera: the newest pair not yet returned, or ``None`` if there is none yet (check
        :attr:`ended` to tell "nothing new" from "finished"). For offline sources this is :meth:`read`."""
        return self.read()

    @property
    def stats(self) -> dict:
        return {"delivered": self.delivered, "dropped": 0}

    def close(self) -> None:
        self._closed = True

    @property
    def closed(self) -> bool:
        return self._closed

    def __iter__(self) -> Iterator[StereoFrame]:
        while True:
            frame = self.read()
            if frame is None:
                return
            yield frame

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self):
        w, h = self.image_size
        return (f"<{type(self).__name__} {self.description} {w}x{h} @ {self.fps:g} fps"
                f"{' live' if self.is_live else ''}>")


# --------------------------------------------------------------------------------------------------------------
# image globs


def _natural_key(s: str):
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", s)]


def _looks_like_glob(pattern: str) -> bool:
    return any(c in pattern for c in "*?[")


def expand_images(pattern: str) -> list[str]:
    """Files matched by an image glob (natural sort order: img2 before img10). A folder means every image in
    it, a plain file path is that one image. No match -> HandARError."""
    pattern = os.path.expanduser(str(pattern))
    if os.path.isdir(pattern):
        paths = [p for p in glob.glob(os.path.join(glob.escape(pattern), "*"))
                 if os.path.splitext(p)[1].lower() in IMAGE_EXTENSIONS]
    else:
        paths = glob.glob(pattern) if _looks_like_glob(pattern) else ([pattern] if os.path.exists(pattern) else [])
    paths = sorted((p for p in paths if os.path.isfile(p)), key=_natural_key)
    if not paths:
        raise HandARError(f"no file matches {pattern!r}")
    return paths


def _imread(path: str) -> np.ndarray:
    import cv2

    img = cv2.imread(path, cv2.IMREAD_COLOR)
    if img is None:
        raise HandARError(f"cannot read image {path} (missing, corrupt or not an image)")
    return img


class ImagePairSource(FrameSource):
    """Left/right image globs, paired in natural sort order. Times are ``index / fps`` (nominal)."""

    kind = "images"

    def __init__(self, left: str, right: str, fps: float | None = None):
        super().__init__()
        self.left_paths = expand_images(left)
        self.right_paths = expand_images(right)
        nl, nr = len(self.left_paths), len(self.right_paths)
        if nl != nr:
            raise HandARError(f"left and right differ in count: {nl} files match {left!r}, {nr} match {right!r}")
        self.fps = float(fps or DEFAULT_IMAGE_FPS)
        if self.fps <= 0:
            raise HandARError(f"fps must be positive, not {self.fps:g}")
        self.frame_count = nl
        self.description = f"image pairs {left} + {right}"
        self._first_shape = None
        self._first = self._load(0)  # size of the source, and an early error for a bad first pair
        self._first_shape = self._first[0].shape[:2]
        self.image_size = self._first_shape[1], self._first_shape[0]
        self._next = 0

    def _load(self, i: int):
        lp, rp = self.left_paths[i], self.right_paths[i]
        left, right = _imread(lp), _imread(rp)
        if left.shape[:2] != right.shape[:2]:
            raise HandARError(f"left and right images differ in size: {lp} is {_wh(left)}, {rp} is {_wh(right)}")
        if self._first_shape is not None and left.shape[:2] != self._first_shape:
            h, w = self._first_shape
            raise HandARError(f"{lp} is {_wh(left)}, the first pair is {w}x{h}: all pairs must have one size")
        return left, right

    def read(self) -> StereoFrame | None:
        i = self._next_index()
        if i is None:
            return None
        if i == 0 and self._first is not None:
            (left, right), self._first = self._first, None
        else:
            left, right = self._load(i)
        self._next += 1
        self.delivered += 1
        return StereoFrame(i, i / self.fps, left, right)


def _wh(img) -> str:
    return f"{img.shape[1]}x{img.shape[0]}"


# --------------------------------------------------------------------------------------------------------------
# session folders


class SessionSource(FrameSource):
    """A recorded session folder; times come from its frames.jsonl. ``calibration`` loads the session's own."""

    kind = "session"

    def __init__(self, folder):
        from .session import Session

        super().__init__()
        self.session = Session(folder)
        self.fps = self.session.fps
        self.image_size = self.session.image_size
        self.frame_count = self.session.frame_count
        self.times = self.session.times()
        self.description = f"session {self.session.folder}"
        self._next = 0
        self._calibration = None

    @property
    def calibration(self):
        if self._calibration is None:
            self._calibration = self.session.calibration()
        return self._calibration

    def read(self) -> StereoFrame | None:
        i = self._next_index()
        if i is None:
            return None
        left, right = self.session.read_pair(i)
        for side, img in (("left", left), ("right", right)):
            if (img.shape[1], img.shape[0]) != tuple(self.image_size):
                raise HandARError(f"{self.session.frame_path(side, i)} is {_wh(img)}, session.json says "
                                  f"{self.image_size[0]}x{self.image_size[1]}")
        self._next += 1
        self.delivered += 1
        return StereoFrame(i, self.times[i], left, right)


# --------------------------------------------------------------------------------------------------------------
# cameras and video files (threaded capture)


class FrameQueue:
    """A small queue between the capture thread and the consumer. ``drop_oldest``: a put on a full queue discards
    the oldest item (counted in ``dropped``); otherwise put blocks until there is room or the queue is closed."""

    EMPTY = object()
    END = object()

    def __init__(self, maxsize: int, drop_oldest: bool):
        if maxsize < 1:
            raise ValueError("queue size must be at least 1")
        self.maxsize = int(maxsize)
        self.drop_oldest = drop_oldest
        self.dropped = 0
        self._items: collections.deque = collections.deque()
        self._cond = threading.Condition()
        self._finished = False  # producer is done
        self._closed = False  # consumer is gone

    def put(self, item) -> bool:
        with self._cond:
            if self.drop_oldest:
                while len(self._items) >= self.maxsize:
                    self._items.popleft()
                    self.dropped += 1
            else:
                while len(self._items) >= self.maxsize and not self._closed:
                    self._cond.wait(0.1)
            if self._closed:
                return False
            self._items.append(item)
            self._cond.notify_all()
            return True

    def get(self, timeout: float | None = None, newest: bool = False):
        """An item, :attr:`EMPTY` on timeout, or :attr:`END` when the producer finished and the queue is empty.
        ``newest``: skip to the newest item (the skipped ones count as dropped)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            while not self._items and not self._finished:
                if deadline is None:
                    self._cond.wait(0.25)
                else:
                    remaining = deadline - time.monotonic()
                    if remaining <= 0:
                        return self.EMPTY
                    self._cond.wait(remaining)
            if not self._items:
                return self.END
            while newest and len(self._items) > 1:
                self._items.popleft()
                self.dropped += 1
            item = self._items.popleft()
            self._cond.notify_all()
            return item

    def finish(self) -> None:
        with self._cond:
            self._finished = True
            self._cond.notify_all()

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._items.clear()
            self._cond.notify_all()

    def __len__(self):
        return len(self._items)


class _quiet_opencv:
    """Silence OpenCV's own log lines (e.g. "can't open camera by index") while we report our own one-liner."""

    def __enter__(self):
        import cv2

        self.level = cv2.getLogLevel()
        cv2.setLogLevel(0)

    def __exit__(self, *exc):
        import cv2

        cv2.setLogLevel(self.level)


def _open_capture(target, size=None, fps=None, buffer_size=None):
    """cv2.VideoCapture for a device index or a video path, or a HandARError one-liner."""
    import cv2

    if isinstance(target, (int, np.integer)):
        with _quiet_opencv():
            cap = cv2.VideoCapture(int(target))
            if not cap.isOpened():
                cap.release()
                raise HandARError(f"cannot open camera device {int(target)}")
            if size:
                cap.set(cv2.CAP_PROP_FRAME_WIDTH, int(size[0]))
                cap.set(cv2.CAP_PROP_FRAME_HEIGHT, int(size[1]))
            if fps:
                cap.set(cv2.CAP_PROP_FPS, float(fps))
            if buffer_size:
                cap.set(cv2.CAP_PROP_BUFFERSIZE, int(buffer_size))  # driver buffers (V4L2 honours it)
        return cap
    path = os.path.expanduser(str(target))
    if not os.path.isfile(path):
        raise HandARError(f"video file not found: {path}")
    with _quiet_opencv():
        cap = cv2.VideoCapture(path)
        if not cap.isOpened():
            cap.release()
            raise HandARError(f"cannot open video {path} (not a video OpenCV can decode)")
    return cap


class CaptureSource(FrameSource):
    """Two captures (``left`` and ``right``) or one side-by-side capture (``right=None, sbs=True``) of camera
    devices (int) or video files (path), read by a background thread.

    ``live`` (default: True for cameras, False for files): drop-oldest queue of ``queue_size`` (default 1) pairs;
    ``read()`` returns the newest pair, waiting at most for the next one; times are ``time.monotonic()`` at grab
    relative to the first grab. Offline: blocking queue (default 4 pairs read ahead), every frame in order, times
    ``index / fps``. ``pace``: the thread delivers no faster than ``fps`` (play a file in real time).
    ``frame_timeout`` (live cameras): seconds without a new pair before ``read()`` raises HandARError.
    """

    def __init__(self, left, right=None, *, sbs: bool = False, live: bool | None = None, pace: bool = False,
                 fps: float | None = None, size: tuple[int, int] | None = None, queue_size: int | None = None,
                 frame_timeout: float = 5.0, buffer_size: int | None = None):
        super().__init__()
        if (right is None) != bool(sbs):
            raise ValueError("give left and right, or one side-by-side capture with sbs=True")
        self.targets = [left] if sbs else [left, right]
        self.sbs = bool(sbs)
        self.is_camera = isinstance(left, (int, np.integer))
        self.kind = ("sbs-camera" if sbs else "cameras") if self.is_camera else ("sbs-video" if sbs else "videos")
        self.is_live = True if (self.is_camera and live is None) else bool(live)
        self.pace = bool(pace)
        self.frame_timeout = float(frame_timeout)
        names = [f"camera {t}" if self.is_camera else str(t) for t in self.targets]
        self.description = (f"side-by-side {names[0]}" if sbs else f"{names[0]} (left) + {names[1]} (right)")
        self._names = names
        self._caps = []
        self._thread = None
        self._stop = threading.Event()
        self._error: BaseException | None = None
        self._queue = FrameQueue(int(queue_size or (1 if self.is_live else 4)), drop_oldest=self.is_live)
        self.grabbed = 0
        self.failed_grabs = 0
        self._skew_max = 0.0
        self._skew_sum = 0.0
        self.buffer_size = buffer_size
        try:
            self._open(size, fps)
        except BaseException:
            self._release()
            raise

    # -- opening ---------------------------------------------------------------------------------------------
    def _open(self, size, fps):
        import cv2

        cap_size = None
        if size:
            cap_size = (int(size[0]), int(size[1]))
        for t in self.targets:
            self._caps.append(_open_capture(t, cap_size, fps if self.is_camera else None, self.buffer_size))
        rate = self._caps[0].get(cv2.CAP_PROP_FPS)
        rate = float(rate) if np.isfinite(rate) and rate > 0 else 0.0
        # files: --fps overrides the file's rate; cameras: the rate the driver reports after the request
        self.fps = float((rate or fps) if self.is_camera else (fps or rate)) or DEFAULT_IMAGE_FPS
        if not self.is_camera:
            counts = [int(c.get(cv2.CAP_PROP_FRAME_COUNT)) for c in self._caps]
            if len(counts) == 2 and min(counts) > 0 and counts[0] != counts[1]:
                raise HandARError(f"left and right videos differ in frame count: {self.targets[0]} has "
                                  f"{counts[0]}, {self.targets[1]} has {counts[1]}")
            if not self.is_live:
                self.frame_count = min(counts) if min(counts) > 0 else None
        # the first pair is read here, synchronously: it proves the device/file delivers, and gives the size
        self._t0 = None
        first = self._grab_pair(0)
        if first is None:
            raise HandARError(f"{self.description} delivered no frame")
        self.image_size = first.image_size
        self._queue.put(first)
        self._thread = threading.Thread(target=self._run, name=f"handar-capture {self.description}", daemon=True)
        self._thread.start()

    # -- capture thread -------------------------------------------------------------------------------------
    def _grab_pair(self, k: int) -> StereoFrame | None:
        t_start = time.monotonic()
        ok = [cap.grab() for cap in self._caps]  # grab every capture first: frames as close in time as possible
        t_grab = time.monotonic()
        wall = time.time()
        if not all(ok):
            return None
        images = []
        for cap in self._caps:  # then decode
            ok, img = cap.retrieve()
            if not ok or img is None:
                return None
            if img.ndim == 2:
                import cv2

                img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
            images.append(img)
        if self.sbs:
            full = images[0]
            half = full.shape[1] // 2
            images = [np.ascontiguousarray(full[:, :half]), np.ascontiguousarray(full[:, half:2 * half])]
        left, right = images
        if left.shape != right.shape:
            raise HandARError(f"left and right frames differ in size: {self._names[0]} gives {_wh(left)}, "
                              f"{self._names[1]} gives {_wh(right)}")
        if self._t0 is None:
            self._t0 = t_grab
        skew = t_grab - t_start if len(self._caps) == 2 else 0.0
        self._skew_max = max(self._skew_max, skew)
        self._skew_sum += skew
        self.grabbed += 1
        t = (t_grab - self._t0) if (self.is_live or self.is_camera) else k / self.fps
        return StereoFrame(k, t, left, right, wall_time=wall)

    def _run(self):
        k = 1
        failures = 0
        try:
            while not self._stop.is_set():
                if self.pace:
                    delay = self._t0 + k / self.fps - time.monotonic()
                    if delay > 0 and self._stop.wait(delay):
                        break
                frame = self._grab_pair(k)
                if frame is None:
                    if self.is_camera and not self._stop.is_set():
                        failures += 1
                        self.failed_grabs += 1
                        if failures * 0.05 >= self.frame_timeout:
                            raise HandARError(f"{self.description} stopped delivering frames")
                        self._stop.wait(0.05)
                        continue
                    break  # end of the video
                failures = 0
                if frame.image_size != self.image_size:
                    raise HandARError(f"{self.description}: frame {k} is {frame.image_size[0]}x"
                                      f"{frame.image_size[1]}, the first was {self.image_size[0]}x"
                                      f"{self.image_size[1]}")
                if not self._queue.put(frame):
                    break
                k += 1
        except HandARError as exc:
            self._error = exc
        except Exception as exc:  # cv2.error and friends: report, never kill the consumer silently
            self._error = HandARError(f"{self.description}: capture failed: {exc}")
        finally:
            self._queue.finish()

    # -- consumer side --------------------------------------------------------------------------------------
    def _take(self, timeout, newest):
        if self._closed:
            raise HandARError("frame source is closed")
        item = self._queue.get(timeout=timeout, newest=newest)
        if item is FrameQueue.END:
            self.ended = True
            if self._error is not None:
                raise self._error
            return None
        if item is FrameQueue.EMPTY:
            return FrameQueue.EMPTY
        self.delivered += 1
        return item

    def read(self, timeout: float | None = None) -> StereoFrame | None:
        if timeout is None and self.is_camera:
            timeout = self.frame_timeout
        item = self._take(timeout, newest=self.is_live)
        if item is FrameQueue.EMPTY:
            raise HandARError(f"no frame from {self.description} for {timeout:g} s")
        return item

    def poll(self) -> StereoFrame | None:
        item = self._take(0.0, newest=True)
        return None if item is FrameQueue.EMPTY else item

    @property
    def dropped(self) -> int:
        return self._queue.dropped

    @property
    def stats(self) -> dict:
        n = max(self.grabbed, 1)
        return {"grabbed": self.grabbed, "delivered": self.delivered, "dropped": self._queue.dropped,
                "queued": len(self._queue), "failed_grabs": self.failed_grabs,
                "grab_skew_ms_max": round(self._skew_max * 1e3, 3),
                "grab_skew_ms_mean": round(self._skew_sum / n * 1e3, 3)}

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        self._queue.close()
        if self._thread is not None:
            self._thread.join(timeout=10.0)
        self._release()

    def _release(self):
        if self._thread is not None and self._thread.is_alive():
            return  # a camera stuck in grab(): releasing under it would crash; the daemon thread dies with us
        for cap in self._caps:
            cap.release()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass


# --------------------------------------------------------------------------------------------------------------
# rectification


class Rectifier:
    """Undistort + rectify stereo pairs for a :class:`~blender_handar.calibration.StereoCalibration`.

    The maps are computed once here (``cv2.initUndistortRectifyMap`` via ``calibration.rectify_maps()``), each
    pair costs two ``cv2.remap``. When the calibration says the pair is already rectified
    (``calibration.is_rectified()``), pairs pass through untouched. A frame whose size is not the calibration's
    image size raises a HandARError.
    """

    def __init__(self, calibration, interpolation: int | None = None):
        import cv2

        from .calibration import StereoCalibration

        if not isinstance(calibration, StereoCalibration):
            raise HandARError("rectification needs a stereo calibration (K1, D1, K2, D2, R, T), this has one camera")
        self.calibration = calibration
        self.image_size = tuple(int(v) for v in calibration.image_size)
        self.interpolation = cv2.INTER_LINEAR if interpolation is None else interpolation
        self.passthrough = bool(calibration.is_rectified())
        self.maps = None if self.passthrough else calibration.rectify_maps()

    def check_size(self, size, what: str = "frame") -> None:
        w, h = (int(v) for v in size)
        if (w, h) != self.image_size:
            raise HandARError(f"{what} size {w}x{h} does not match the calibration's image size "
                              f"{self.image_size[0]}x{self.image_size[1]}")

    def apply(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        import cv2

        self.check_size((left.shape[1], left.shape[0]), "left frame")
        self.check_size((right.shape[1], right.shape[0]), "right frame")
        if self.passthrough:
            return left, right
        (l1, l2), (r1, r2) = self.maps
        return (cv2.remap(left, l1, l2, self.interpolation),
                cv2.remap(right, r1, r2, self.interpolation))

    def __call__(self, frame: StereoFrame) -> StereoFrame:
        left, right = self.apply(frame.left, frame.right)
        return dataclasses.replace(frame, left=left, right=right)

    @property
    def rectified_calibration(self):
        """The calibration of the pairs this rectifier outputs: already rectified (K = P1[:, :3], no
        distortion, R = I, T = (-baseline, 0, 0)), so a second Rectifier passes them through."""
        from .calibration import StereoCalibration

        if self.passthrough:
            return self.calibration
        cal = self.calibration
        return StereoCalibration.rectified_identity(np.asarray(cal.P1, np.float64)[:, :3],
                                                    cal.rectified_baseline_m, self.image_size)


class RectifiedSource(FrameSource):
    """A source whose pairs go through a :class:`Rectifier` (size checked when opened and on every pair)."""

    def __init__(self, source: FrameSource, rectifier: Rectifier):
        super().__init__()
        self.source = source
        self.rectifier = rectifier
        try:
            rectifier.check_size(source.image_size, f"{source.description}: frame")
        except HandARError:
            source.close()
            raise
        for name in ("kind", "is_live", "image_size", "fps", "frame_count"):
            setattr(self, name, getattr(source, name))
        self.description = f"{source.description}, rectified"

    @property
    def ended(self):
        return getattr(self.source, "ended", False)

    @ended.setter
    def ended(self, value):
        pass

    @property
    def calibration(self):
        return self.rectifier.rectified_calibration

    def _wrap(self, frame):
        if frame is None:
            return None
        self.delivered += 1
        return self.rectifier(frame)

    def read(self) -> StereoFrame | None:
        return self._wrap(self.source.read())

    def poll(self) -> StereoFrame | None:
        return self._wrap(self.source.poll())

    @property
    def stats(self) -> dict:
        return self.source.stats

    def close(self) -> None:
        self._closed = True
        self.source.close()


# --------------------------------------------------------------------------------------------------------------
# factory and command-line helpers


def detect_file_kind(pattern: str) -> str:
    """"images" for a glob, a folder or an image file; "videos" for a video file; HandARError if nothing is
    there."""
    p = os.path.expanduser(str(pattern))
    if _looks_like_glob(p) or os.path.isdir(p):
        return "images"
    ext = os.path.splitext(p)[1].lower()
    if ext in IMAGE_EXTENSIONS:
        return "images"
    if not os.path.exists(p):
        hint = " (for camera devices use --cameras I J or --sbs-camera I)" if p.isdigit() else ""
        raise HandARError(f"no file matches {pattern!r}{hint}")
    return "videos"


def open_source(spec, calibration=None) -> FrameSource:
    """Open a frame source from a :class:`SourceSpec` (or a dict of its fields). ``calibration`` (a
    StereoCalibration, or a path to a calibration file) rectifies every pair."""
    if isinstance(spec, dict):
        spec = SourceSpec(**spec)
    kind = spec.kind
    if kind not in KINDS:
        raise HandARError(f"unknown source kind {kind!r} (one of {', '.join(KINDS)})")
    if kind == "files":
        if spec.left is None or spec.right is None:
            raise HandARError("give both --left and --right")
        kinds = {detect_file_kind(spec.left), detect_file_kind(spec.right)}
        if len(kinds) != 1:
            raise HandARError(f"--left {spec.left!r} and --right {spec.right!r} must both be video files or both "
                              f"image globs")
        kind = kinds.pop()
    opts = dict(fps=spec.fps, pace=spec.pace, size=spec.size, queue_size=spec.queue_size)
    if kind == "images":
        src = ImagePairSource(str(spec.left), str(spec.right), fps=spec.fps)
    elif kind == "session":
        src = SessionSource(spec.path if spec.path is not None else spec.left)
    elif kind == "videos":
        src = CaptureSource(str(spec.left), str(spec.right), live=bool(spec.live), **opts)
    elif kind == "sbs-video":
        src = CaptureSource(str(spec.path if spec.path is not None else spec.left), sbs=True, live=bool(spec.live),
                            **opts)
    elif kind == "cameras":
        src = CaptureSource(int(spec.left), int(spec.right), live=True if spec.live is None else spec.live, **opts)
    else:  # sbs-camera
        dev = spec.device if spec.device is not None else spec.left
        src = CaptureSource(int(dev), sbs=True, live=True if spec.live is None else spec.live, **opts)
    if calibration is not None:
        if isinstance(calibration, (str, os.PathLike)):
            from .calibration import load_stereo

            try:
                calibration = load_stereo(calibration)
            except BaseException:
                src.close()
                raise
        try:
            rectifier = Rectifier(calibration)
        except BaseException:
            src.close()
            raise
        src = RectifiedSource(src, rectifier)
    return src


ALL_ARGUMENT_KINDS = ("files", "sbs", "session", "cameras", "sbs-camera")


def _size_arg(text: str) -> tuple[int, int]:
    import argparse

    m = re.fullmatch(r"\s*(\d+)\s*[xX,]\s*(\d+)\s*", text)
    if not m:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, not {text!r}")
    return int(m.group(1)), int(m.group(2))


def add_source_arguments(parser, kinds=ALL_ARGUMENT_KINDS, required: bool = True) -> None:
    """Add the frame-source options to an argparse parser:
    ``--left L --right R | --sbs VIDEO | --session DIR | --cameras I J | --sbs-camera I`` (restricted to
    ``kinds``, a subset of :data:`ALL_ARGUMENT_KINDS`) plus ``--fps``, ``--live``, ``--pace`` and, with cameras,
    ``--camera-size``. Use :func:`source_from_args` to open what the user chose."""
    kinds = tuple(kinds)
    unknown = set(kinds) - set(ALL_ARGUMENT_KINDS)
    if unknown:
        raise ValueError(f"unknown source argument kinds: {sorted(unknown)}")
    g = parser.add_argument_group("frame source" + (" (choose one)" if required else ""))
    if "files" in kinds:
        g.add_argument("--left", metavar="L", help="left images: a glob in quotes ('DIR/left*.jpg'), a folder, or a "
                                                   "video file")
        g.add_argument("--right", metavar="R", help="right images: a glob, a folder, or a video file (like --left)")
    if "sbs" in kinds:
        g.add_argument("--sbs", metavar="VIDEO", help="one side-by-side stereo video (left half | right half)")
    if "session" in kinds:
        g.add_argument("--session", metavar="DIR", help="a recorded session folder")
    if "cameras" in kinds:
        g.add_argument("--cameras", metavar=("I", "J"), type=int, nargs=2, help="two camera devices (left, right)")
    if "sbs-camera" in kinds:
        g.add_argument("--sbs-camera", metavar="I", type=int, help="one side-by-side stereo camera device")
    g.add_argument("--fps", type=float, help=f"frame rate of image globs (default {DEFAULT_IMAGE_FPS:g}); overrides "
                                             f"a video's rate; requested rate of cameras")
    if {"files", "sbs"} & set(kinds):
        g.add_argument("--live", action="store_true",
                       help="read video files like a camera: newest pair only, older pairs dropped")
        g.add_argument("--pace", action="store_true", help="deliver pairs no faster than the video's frame rate (or --fps): real-time replay")
    if {"cameras", "sbs-camera"} & set(kinds):
        g.add_argument("--camera-size", metavar="WxH", type=_size_arg,
                       help="requested camera resolution (of each camera; of the whole frame for --sbs-camera)")
    parser.set_defaults(_source_required=required)


def spec_from_args(args) -> SourceSpec | None:
    """The :class:`SourceSpec` chosen by :func:`add_source_arguments` options (HandARError for a bad choice;
    None when nothing was chosen and the source is optional)."""
    left, right = getattr(args, "left", None), getattr(args, "right", None)
    chosen = []
    if left is not None or right is not None:
        chosen.append("--left/--right")
    for opt in ("sbs", "session", "cameras", "sbs_camera"):
        if getattr(args, opt, None) is not None:
            chosen.append("--" + opt.replace("_", "-"))
    if len(chosen) > 1:
        raise HandARError(f"choose one frame source, not {' and '.join(chosen)}")
    common = dict(fps=getattr(args, "fps", None), pace=bool(getattr(args, "pace", False)),
                  live=True if getattr(args, "live", False) else None, size=getattr(args, "camera_size", None))
    if common["fps"] is not None and common["fps"] <= 0:
        raise HandARError(f"--fps must be positive, not {common['fps']:g}")
    if not chosen:
        if not getattr(args, "_source_required", True):
            return None
        options = []
        if hasattr(args, "left"):
            options.append("--left L --right R")
        options += [f"--{o.replace('_', '-')} {m}" for o, m in (("sbs", "VIDEO"), ("session", "DIR"),
                                                                 ("cameras", "I J"), ("sbs_camera", "I"))
                    if hasattr(args, o)]
        raise HandARError(f"choose a frame source: {' | '.join(options)}")
    what = chosen[0]
    if what == "--left/--right":
        if left is None or right is None:
            raise HandARError("--left and --right go together: give both")
        return SourceSpec("files", left=left, right=right, **common)
    if what == "--sbs":
        return SourceSpec("sbs-video", path=args.sbs, **common)
    if what == "--session":
        return SourceSpec("session", path=args.session, **common)
    if what == "--cameras":
        return SourceSpec("cameras", left=args.cameras[0], right=args.cameras[1], **common)
    return SourceSpec("sbs-camera", device=args.sbs_camera, **common)


def source_from_args(args, calibration=None) -> FrameSource | None:
    """Open the frame source chosen on the command line (see :func:`add_source_arguments`)."""
    spec = spec_from_args(args)
    return None if spec is None else open_source(spec, calibration=calibration)
