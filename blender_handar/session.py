"""Session folders: what the live recorder writes, what ``handar synth`` writes, what replay, track and bake read.

Layout of a session folder (format ``handar-session``, version 1)::

    session.json          format, version, fps, frame_count, image_size, file layout, complete flag
    calibration.yml       the rig's calibration (keys as ``handar calibrate`` writes them)
    left/000000.jpg ...   left frames  (pattern in session.json "layout"; JPEG, PNG or BMP)
    right/000000.jpg ...  right frames
    frames.jsonl          one line per frame: {"frame": i, "time": seconds since the session started}
    ground_truth.jsonl    synthetic sessions only: one line per frame (see README "Session format")
    tracking.jsonl        written by ``handar track --session``
    scene.json            optional: virtual objects and ground-truth interaction events (synthetic ``interaction``)

``session.json`` is rewritten atomically (temporary file + rename); frames and JSON Lines are appended, so a
session cut short by a crash stays readable up to its last complete frame (``complete`` is then false and
readers count the frames that are really there).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

from .errors import HandARError
from .fileio import JsonLinesWriter, read_jsonl, write_json_atomic

FORMAT = "handar-session"
VERSION = 1
IMAGE_EXTENSIONS = (".jpg", ".png", ".bmp")


class SessionWriter:
    """Write a session frame by frame. ``image_format`` is "jpg" (compact, ~2.6 ms decode), "png" (lossless) or
    "bmp" (lossless and fastest to decode, ~1 ms, but large)."""

    def __init__(self, folder, calibration, fps: float, image_format: str = "jpg", jpeg_quality: int = 95,
                 extra: dict | None = None, overwrite: bool = False):
        if image_format not in ("jpg", "png", "bmp"):
            raise HandARError(f"image format must be jpg, png or bmp, not {image_format!r}")
        self.folder = Path(folder)
        if (self.folder / "session.json").exists() and not overwrite:
            raise HandARError(f"{self.folder} already holds a session (choose another folder or allow overwrite)")
        (self.folder / "left").mkdir(parents=True, exist_ok=True)
        (self.folder / "right").mkdir(parents=True, exist_ok=True)
        self.calibration = calibration
        self.fps = float(fps)
        self.ext = image_format
        self.jpeg_quality = int(jpeg_quality)
        self.extra = dict(extra or {})
        self.frame_count = 0
        self.image_size = tuple(int(v) for v in calibration.image_size)
        calibration.save(self.folder / "calibration.yml")
        self._frames = JsonLinesWriter(self.folder / "frames.jsonl")
        self._started = time.time()
        self._write_header(complete=False)

    @property
    def layout(self) -> dict:
        return {"left": f"left/{{:06d}}.{self.ext}", "right": f"right/{{:06d}}.{self.ext}"}

    def _write_header(self, complete: bool) -> None:
        header = {
            "format": FORMAT, "version": VERSION, "fps": self.fps, "frame_count": self.frame_count,
            "image_size": list(self.image_size), "calibration": "calibration.yml", "layout": self.layout,
            "frames": "frames.jsonl", "complete": complete,
            "created": time.strftime("%Y-%m-%dT%H:%M:%S", time.localtime(self._started)),
        }
        header.update(self.extra)
        write_json_atomic(self.folder / "session.json", header)

    def add(self, left, right, t: float | None = None) -> int:
        """Append one stereo pair (BGR or grayscale uint8 images of the calibrated size). Returns its index."""
        import cv2

        for name, img in (("left", left), ("right", right)):
            h, w = img.shape[:2]
            if (w, h) != self.image_size:
                raise HandARError(f"{name} frame is {w}x{h}, the calibration is {self.image_size[0]}x"
                                  f"{self.image_size[1]}")
        i = self.frame_count
        params = [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality] if self.ext == "jpg" else []
        for name, img in (("left", left), ("right", right)):
            path = self.folder / self.layout[name].format(i)
            if not cv2.imwrite(str(path), img, params):
                raise HandARError(f"cannot write {path}")
        self._frames.write({"frame": i, "time": round(i / self.fps if t is None else float(t), 6)})
        self.frame_count += 1
        if self.frame_count % 30 == 0:  # keep the header's count roughly current for readers of a live session
            self._write_header(complete=False)
        return i

    def update(self, **fields) -> None:
        """Add or change top-level fields of session.json (e.g. "ground_truth": "ground_truth.jsonl")."""
        self.extra.update(fields)
        self._write_header(complete=False)

    def close(self) -> None:
        self._frames.close()
        self._write_header(complete=True)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *exc):
        if exc_type is None:
            self.close()
        else:
            self._frames.close()  # leave complete=false: readable up to the last whole frame


class Session:
    """A session folder opened for reading."""

    def __init__(self, folder):
        self.folder = Path(folder)
        header_path = self.folder / "session.json"
        if not self.folder.is_dir():
            raise HandARError(f"session folder not found: {self.folder}")
        if not header_path.is_file():
            raise HandARError(f"{self.folder} is not a session folder (no session.json)")
        try:
            self.header = json.loads(header_path.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise HandARError(f"{header_path}: not valid JSON") from None
        if not isinstance(self.header, dict) or self.header.get("format") != FORMAT:
            raise HandARError(f"{header_path}: not a {FORMAT} file")
        if int(self.header.get("version", 0)) > VERSION:
            raise HandARError(f"{header_path}: session version {self.header['version']} is newer than this HandAR "
                              f"reads ({VERSION}); update HandAR")
        try:
            self.fps = float(self.header["fps"])
            self.image_size = tuple(int(v) for v in self.header["image_size"])
            self.layout = dict(self.header["layout"])
            self.layout["left"].format(0), self.layout["right"].format(0)
        except (KeyError, TypeError, ValueError, IndexError):
            raise HandARError(f"{header_path}: missing or malformed fps, image_size or layout") from None
        self.frame_count = self._count_frames()

    def _count_frames(self) -> int:
        declared = int(self.header.get("frame_count", 0))
        if self.header.get("complete", False):
            return declared
        n = 0  # cut-short session: count the pairs that are really on disk
        while self.frame_path("left", n).exists() and self.frame_path("right", n).exists():
            n += 1
        return n

    def frame_path(self, side: str, i: int) -> Path:
        return self.folder / self.layout[side].format(i)

    @property
    def calibration_path(self) -> Path:
        return self.folder / self.header.get("calibration", "calibration.yml")

    def calibration(self):
        from .calibration import load_stereo

        return load_stereo(self.calibration_path)

    def times(self) -> list[float]:
        path = self.folder / self.header.get("frames", "frames.jsonl")
        if path.is_file():
            rows = {int(r["frame"]): float(r["time"]) for r in read_jsonl(path)}
            return [rows.get(i, i / self.fps) for i in range(self.frame_count)]
        return [i / self.fps for i in range(self.frame_count)]

    def read_pair(self, i: int):
        import cv2

        if not 0 <= i < self.frame_count:
            raise HandARError(f"frame {i} is outside the session (0..{self.frame_count - 1})")
        out = []
        for side in ("left", "right"):
            path = self.frame_path(side, i)
            img = cv2.imread(str(path), cv2.IMREAD_COLOR)
            if img is None:
                raise HandARError(f"cannot read frame {path}")
            out.append(img)
        return out[0], out[1]

    def optional_jsonl(self, key: str, default_name: str) -> list | None:
        """Rows of an optional JSON Lines file named in session.json (or by its default name), else None."""
        path = self.folder / self.header.get(key, default_name)
        return read_jsonl(path) if path.is_file() else None

    def ground_truth(self) -> list | None:
        return self.optional_jsonl("ground_truth", "ground_truth.jsonl")

    def tracking(self) -> list | None:
        return self.optional_jsonl("tracking", "tracking.jsonl")

    def scene(self) -> dict | None:
        path = self.folder / self.header.get("scene", "scene.json")
        if not path.is_file():
            return None
        try:
            return json.loads(path.read_text(encoding="utf-8"))
        except json.JSONDecodeError:
            raise HandARError(f"{path}: not valid JSON") from None


def is_session(folder: str | os.PathLike) -> bool:
    return (Path(folder) / "session.json").is_file()
