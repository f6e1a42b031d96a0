"""Frame sources: image globs, sessions, threaded capture of video files (the same class that reads cameras),
side-by-side splitting, drop-oldest live reading, rectification, bad input, and the `handar sources` command."""

from __future__ import annotations

import argparse
import json
import threading
import time

import cv2
import numpy as np
import pytest

from blender_handar.calibration import StereoCalibration, load_stereo
from blender_handar.errors import HandARError
from blender_handar.session import Session, SessionWriter
from blender_handar.sources import (CaptureSource, FrameQueue, ImagePairSource, Rectifier, SessionSource,
                                    SourceSpec, StereoFrame, add_source_arguments, open_source, source_from_args,
                                    spec_from_args)

W, H = 96, 64  # one camera's image in the test videos
N = 30  # frames per test video
FPS = 30.0
BITS = 8


# ---------------------------------------------------------------------------------------------- test videos


def code_image(k: int, side: int) -> np.ndarray:
    """A frame carrying its number k as 8 black/white blocks, on a background that tells left from right."""
    img = np.full((H, W, 3), (60, 90, 120) if side == 0 else (120, 90, 60), np.uint8)
    for b in range(BITS):
        x = 4 + b * 11
        img[16:40, x:x + 10] = 255 if (k >> b) & 1 else 0
    return img


def decode(img: np.ndarray) -> int:
    k = 0
    for b in range(BITS):
        x = 4 + b * 11
        if img[20:36, x + 2:x + 8].mean() > 128:
            k |= 1 << b
    return k


def side_of(img: np.ndarray) -> int:
    b, _, r = img[50:60, 4:20].reshape(-1, 3).mean(axis=0)
    return 0 if r > b else 1


def write_video(path, frames, fps=FPS):
    h, w = frames[0].shape[:2]
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (w, h))
    assert vw.isOpened()
    for f in frames:
        vw.write(f)
    vw.release()
    return str(path)


@pytest.fixture(scope="module")
def videos(tmp_path_factory):
    d = tmp_path_factory.mktemp("videos")
    lefts = [code_image(k, 0) for k in range(N)]
    rights = [code_image(k, 1) for k in range(N)]
    out = {
        "left": write_video(d / "left.avi", lefts),
        "right": write_video(d / "right.avi", rights),
        "sbs": write_video(d / "sbs.avi", [np.hstack([a, b]) for a, b in zip(lefts, rights)]),
        "short": write_video(d / "short.avi", rights[:N - 5]),
        "big": write_video(d / "big.avi", [cv2.resize(f, (2 * W, 2 * H)) for f in rights]),
    }
    (d / "notavideo.avi").write_bytes(b"this is not a video" * 10)
    out["bad"] = str(d / "notavideo.avi")
    out["dir"] = d
    return out


def check_pair(frame: StereoFrame):
    """Left and right of one pair carry the same frame number, and are the right sides."""
    kl, kr = decode(frame.left), decode(frame.right)
    assert side_of(frame.left) == 0 and side_of(frame.right) == 1
    assert kl == kr, f"pair {frame.index} mixes left frame {kl} with right frame {kr}"
    return kl


# ---------------------------------------------------------------------------------------------- image globs


def test_image_globs_on_real_pairs(data_dir):
    d = data_dir / "opencv_stereo"
    with open_source(SourceSpec("files", left=str(d / "left*.jpg"), right=str(d / "right*.jpg"))) as src:
        assert isinstance(src, ImagePairSource)
        assert src.image_size == (640, 480) and src.frame_count == 13 and not src.is_live and src.fps == 30
        frames = list(src)
        assert src.read() is None and src.ended
    assert [f.index for f in frames] == list(range(13))
    assert [f.time for f in frames] == pytest.approx([i / 30 for i in range(13)])
    # natural order, pairs matched by position; BGR uint8 even though the JPEGs are grey
    names = [p.split("/")[-1] for p in src.left_paths]
    assert names[:2] == ["left01.jpg", "left02.jpg"] and names[-1] == "left14.jpg"
    assert frames[9].left.shape == (480, 640, 3) and frames[9].left.dtype == np.uint8
    assert np.array_equal(frames[9].left, cv2.imread(str(d / "left11.jpg"), cv2.IMREAD_COLOR))
    assert np.array_equal(frames[9].right, cv2.imread(str(d / "right11.jpg"), cv2.IMREAD_COLOR))


def test_glob_natural_sort_and_folder(tmp_path):
    for k in (10, 2, 1):
        cv2.imwrite(str(tmp_path / f"l{k}.png"), code_image(k, 0))
        cv2.imwrite(str(tmp_path / f"r{k}.png"), code_image(k, 1))
    src = ImagePairSource(str(tmp_path / "l*.png"), str(tmp_path / "r*.png"), fps=10)
    assert [check_pair(f) for f in src] == [1, 2, 10]
    assert src.fps == 10
    (tmp_path / "L").mkdir()
    (tmp_path / "R").mkdir()
    for k in (3, 11):
        cv2.imwrite(str(tmp_path / "L" / f"{k}.png"), code_image(k, 0))
        cv2.imwrite(str(tmp_path / "R" / f"{k}.png"), code_image(k, 1))
    (tmp_path / "L" / "notes.txt").write_text("not an image")
    (tmp_path / "R" / "notes.txt").write_text("not an image")
    assert [check_pair(f) for f in open_source({"kind": "files", "left": str(tmp_path / "L"),
                                                "right": str(tmp_path / "R")})] == [3, 11]


def test_glob_errors(tmp_path, data_dir):
    d = data_dir / "opencv_stereo"
    with pytest.raises(HandARError, match=r"no file matches '.*nothing\*\.jpg'"):
        ImagePairSource(str(tmp_path / "nothing*.jpg"), str(d / "right*.jpg"))
    with pytest.raises(HandARError, match=r"differ in count: 13 files .* 9 match"):
        ImagePairSource(str(d / "left*.jpg"), str(d / "right0*.jpg"))
    # sizes differ
    cv2.imwrite(str(tmp_path / "a1.png"), code_image(1, 0))
    cv2.imwrite(str(tmp_path / "b1.png"), cv2.resize(code_image(1, 1), (2 * W, 2 * H)))
    with pytest.raises(HandARError, match=r"differ in size: .*a1.png is 96x64, .*b1.png is 192x128"):
        ImagePairSource(str(tmp_path / "a*.png"), str(tmp_path / "b*.png"))
    # an unreadable image in the middle of a glob: named when its pair is read
    for k in (1, 2, 3):
        cv2.imwrite(str(tmp_path / f"c{k}.png"), code_image(k, 0))
        cv2.imwrite(str(tmp_path / f"e{k}.png"), code_image(k, 1))
    (tmp_path / "e2.png").write_bytes(b"\x89PNG garbage")
    src = ImagePairSource(str(tmp_path / "c*.png"), str(tmp_path / "e*.png"))
    assert check_pair(src.read()) == 1
    with pytest.raises(HandARError, match=r"cannot read image .*e2\.png"):
        src.read()
    # a later pair of another size
    cv2.imwrite(str(tmp_path / "f1.png"), code_image(1, 0))
    cv2.imwrite(str(tmp_path / "g1.png"), code_image(1, 1))
    cv2.imwrite(str(tmp_path / "f2.png"), cv2.resize(code_image(2, 0), (2 * W, 2 * H)))
    cv2.imwrite(str(tmp_path / "g2.png"), cv2.resize(code_image(2, 1), (2 * W, 2 * H)))
    src = ImagePairSource(str(tmp_path / "f*.png"), str(tmp_path / "g*.png"))
    src.read()
    with pytest.raises(HandARError, match=r"f2\.png is 192x128, the first pair is 96x64"):
        src.read()


# ---------------------------------------------------------------------------------------------- sessions


def test_session_source(tmp_path):
    cal = StereoCalibration.rectified_identity(np.array([[80.0, 0, 48], [0, 80, 32], [0, 0, 1]]), 0.06, (W, H))
    times = [0.0, 0.04, 0.09, 0.13]
    with SessionWriter(tmp_path / "s", cal, fps=25, image_format="png") as w:
        for k, t in enumerate(times):
            w.add(code_image(k, 0), code_image(k, 1), t=t)
    src = open_source(SourceSpec("session", path=str(tmp_path / "s")))
    assert isinstance(src, SessionSource)
    assert src.image_size == (W, H) and src.fps == 25 and src.frame_count == 4 and not src.is_live
    frames = list(src)
    assert [check_pair(f) for f in frames] == [0, 1, 2, 3]
    assert [f.time for f in frames] == pytest.approx(times)
    assert src.calibration.is_rectified() and src.calibration.image_size == (W, H)


def test_session_errors(tmp_path):
    with pytest.raises(HandARError, match="session folder not found"):
        open_source(SourceSpec("session", path=str(tmp_path / "missing")))
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "session.json").write_text("{ not json")
    with pytest.raises(HandARError, match="not valid JSON"):
        open_source(SourceSpec("session", path=str(tmp_path / "bad")))


# ---------------------------------------------------------------------------------------------- video files


def test_two_videos_offline_every_frame_in_order(videos):
    src = open_source(SourceSpec("files", left=videos["left"], right=videos["right"]))
    assert isinstance(src, CaptureSource) and src.kind == "videos"
    assert src.image_size == (W, H) and src.fps == pytest.approx(FPS) and src.frame_count == N
    assert not src.is_live
    frames = []
    for f in src:
        frames.append(f)
        time.sleep(0.002)  # a consumer slower than decoding: offline mode still drops nothing
    assert [f.index for f in frames] == list(range(N))
    assert [check_pair(f) for f in frames] == list(range(N))
    assert [f.time for f in frames] == pytest.approx([k / FPS for k in range(N)])
    assert src.stats["dropped"] == 0 and src.stats["delivered"] == N and src.stats["grabbed"] == N
    assert all(f.wall_time is not None for f in frames)
    src.close()
    assert not src.running and all(not cap.isOpened() for cap in src._caps)


def test_sbs_video_is_split_in_halves(videos):
    with open_source(SourceSpec("sbs-video", path=videos["sbs"])) as src:
        assert src.image_size == (W, H) and src.frame_count == N and src.kind == "sbs-video"
        frames = list(src)
    assert [check_pair(f) for f in frames] == list(range(N))
    assert frames[0].left.flags["C_CONTIGUOUS"] and frames[0].right.shape == (H, W, 3)


def test_live_file_drops_oldest_and_never_mixes_pairs(videos):
    src = CaptureSource(videos["left"], videos["right"], live=True)
    assert src.is_live and src.frame_count is None
    got = []
    while (f := src.read()) is not None:
        got.append(f)
        time.sleep(0.01)  # slow consumer: decoding runs ahead, the queue drops old pairs
    src.close()
    codes = [check_pair(f) for f in got]  # never a mix of two frame numbers
    assert codes == [f.index for f in got]
    assert all(b > a for a, b in zip(codes, codes[1:])), "newest-first must still be in order"
    stats = src.stats
    assert stats["grabbed"] == N and stats["dropped"] > 0
    assert stats["delivered"] + stats["dropped"] == N
    assert len(got) == stats["delivered"] < N
    times = [f.time for f in got]
    assert times[0] >= 0.0 and all(b > a for a, b in zip(times, times[1:]))  # time.monotonic at grab


def test_live_read_returns_newest_pair(videos):
    src = CaptureSource(videos["left"], videos["right"], live=True, pace=True, fps=100, queue_size=2)
    first = src.read()  # the newest pair at this moment (the reader may already be past frame 0)
    deadline = time.monotonic() + 5
    while src.grabbed < N and time.monotonic() < deadline:  # let the reader finish the file
        time.sleep(0.005)
    newest = src.read()
    assert first.index < N - 1 and newest.index == N - 1 and check_pair(newest) == N - 1
    assert src.read() is None and src.ended
    assert src.stats["dropped"] == N - 2 and src.stats["delivered"] == 2
    src.close()


def test_poll_never_blocks(videos):
    src = CaptureSource(videos["sbs"], sbs=True, live=True, pace=True, fps=20)
    seen, nothing_new = [], 0
    t_end = time.monotonic() + 0.6
    while time.monotonic() < t_end:
        f = src.poll()
        if f is None:
            nothing_new += 1
        else:
            seen.append(check_pair(f))
        time.sleep(0.002)
    src.close()
    # the pairs come every 50 ms; a poll that waited for the next one would (almost) never come back empty
    assert len(seen) >= 5 and seen == sorted(set(seen))
    assert nothing_new > 4 * len(seen)


def test_pace_plays_at_fps(videos):
    n, fps = 12, 60.0
    src = CaptureSource(videos["left"], videos["right"], pace=True, fps=fps)
    t = time.monotonic()
    frames = [src.read() for _ in range(n)]
    elapsed = time.monotonic() - t
    src.close()
    assert [check_pair(f) for f in frames] == list(range(n))
    assert elapsed >= 0.8 * (n - 1) / fps  # paced, not as fast as it decodes
    assert [f.time for f in frames] == pytest.approx([k / fps for k in range(n)])


def test_close_mid_stream_joins_thread_and_releases(videos):
    for live in (False, True):
        src = CaptureSource(videos["left"], videos["right"], live=live)
        src.read()
        t = time.monotonic()
        src.close()
        assert time.monotonic() - t < 2.0
        assert not src.running and all(not cap.isOpened() for cap in src._caps)
        with pytest.raises(HandARError, match="closed"):
            src.read()
        src.close()  # twice is fine


def test_video_errors(videos):
    with pytest.raises(HandARError, match=r"video file not found: .*nope\.avi"):
        open_source(SourceSpec("videos", left=str(videos["dir"] / "nope.avi"), right=videos["right"]))
    with pytest.raises(HandARError, match=r"cannot open video .*notavideo\.avi"):
        open_source(SourceSpec("videos", left=videos["bad"], right=videos["right"]))
    with pytest.raises(HandARError, match=r"differ in frame count: .* has 30, .*short\.avi has 25"):
        open_source(SourceSpec("videos", left=videos["left"], right=videos["short"]))
    with pytest.raises(HandARError, match=r"differ in size: .* gives 96x64, .*big\.avi gives 192x128"):
        open_source(SourceSpec("videos", left=videos["left"], right=videos["big"]))
    with pytest.raises(HandARError, match="both be video files or both image globs"):
        open_source(SourceSpec("files", left=videos["left"], right=str(videos["dir"] / "*.png")))
    with pytest.raises(HandARError, match="no file matches"):
        open_source(SourceSpec("files", left=videos["left"], right=str(videos["dir"] / "missing.mp4")))


def test_camera_that_cannot_be_opened():
    with pytest.raises(HandARError, match=r"^cannot open camera device 7$"):
        open_source(SourceSpec("cameras", left=7, right=8))
    with pytest.raises(HandARError, match=r"^cannot open camera device 7$"):
        open_source(SourceSpec("sbs-camera", device=7))
    assert threading.active_count() == 1 or all(not t.name.startswith("handar-capture")
                                                for t in threading.enumerate())


def test_frame_queue_drop_oldest_and_blocking():
    q = FrameQueue(2, drop_oldest=True)
    for i in range(5):
        assert q.put(i)
    assert q.dropped == 3 and q.get(newest=True) == 4 and q.dropped == 4
    assert q.get(timeout=0.01) is FrameQueue.EMPTY
    q.finish()
    assert q.get() is FrameQueue.END
    b = FrameQueue(1, drop_oldest=False)
    assert b.put("a")
    result = []
    t = threading.Thread(target=lambda: result.append(b.put("b")))
    t.start()
    time.sleep(0.05)
    assert t.is_alive()  # blocked: the queue is full and nothing is dropped
    assert b.get() == "a"
    t.join(1)
    assert result == [True] and b.get() == "b" and b.dropped == 0
    assert b.put("c")
    t = threading.Thread(target=lambda: result.append(b.put("d")))
    t.start()
    b.close()  # the consumer leaves: a blocked producer returns
    t.join(1)
    assert not t.is_alive() and result[-1] is False


# ---------------------------------------------------------------------------------------------- rectification


def _rig(size=(320, 240)):
    K1 = np.array([[300.0, 0, 165], [0, 302, 118], [0, 0, 1]])
    K2 = np.array([[310.0, 0, 152], [0, 309, 124], [0, 0, 1]])
    R = cv2.Rodrigues(np.array([0.02, -0.04, 0.03]))[0]
    T = np.array([-0.08, 0.004, 0.002])
    return StereoCalibration(K1, np.array([[-0.2, 0.08, 0.001, -0.001, 0.0]]), K2,
                             np.array([[-0.15, 0.05, 0.0, 0.002, 0.0]]), R, T, size)


def test_rectifier_aligns_rows_with_maps_computed_once(monkeypatch):
    cal = _rig()
    calls = []
    original = StereoCalibration.rectify_maps
    monkeypatch.setattr(StereoCalibration, "rectify_maps", lambda self, *a: calls.append(1) or original(self, *a))
    rect = Rectifier(cal)
    assert not rect.passthrough
    # bright dots at the raw (distorted) projections of 3D points, in both cameras
    pts = np.array([[x, y, z] for x, y, z in [(-0.2, -0.15, 1.0), (0.15, -0.1, 1.2), (0.0, 0.0, 0.8),
                                             (-0.12, 0.12, 1.5), (0.2, 0.14, 1.1), (0.05, -0.18, 0.9)]])
    w, h = cal.image_size
    raw = []
    for K, D, rvec, tvec in ((cal.K1, cal.D1, np.zeros(3), np.zeros(3)),
                             (cal.K2, cal.D2, cv2.Rodrigues(cal.R)[0], cal.T)):
        px, _ = cv2.projectPoints(pts, rvec, tvec, K, D)
        img = np.zeros((h, w, 3), np.uint8)
        for x, y in px.reshape(-1, 2):
            cv2.circle(img, (int(round(x * 16)), int(round(y * 16))), 3 * 16, (255, 255, 255), -1, cv2.LINE_AA, 4)
        raw.append((img, px.reshape(-1, 2)))
    for _ in range(3):
        frame = rect(StereoFrame(0, 0.0, raw[0][0], raw[1][0]))
    assert len(calls) == 1  # maps once, not per pair
    # expected rectified positions of the dots
    expect_l = cv2.undistortPoints(raw[0][1].reshape(-1, 1, 2), cal.K1, cal.D1, R=cal.R1, P=cal.P1).reshape(-1, 2)
    expect_r = cv2.undistortPoints(raw[1][1].reshape(-1, 1, 2), cal.K2, cal.D2, R=cal.R2, P=cal.P2).reshape(-1, 2)
    assert np.abs(expect_l[:, 1] - expect_r[:, 1]).max() < 0.01  # sanity: rows agree in the rectified geometry
    for img, expect in ((frame.left, expect_l), (frame.right, expect_r)):
        n, _, _, centroids = cv2.connectedComponentsWithStats((img[:, :, 0] > 60).astype(np.uint8))
        assert n - 1 == len(pts)
        found = centroids[1:]
        for e in expect:
            assert np.linalg.norm(found - e, axis=1).min() < 0.6
    # and the remap really is per side: the right image with the left map would be off
    (l1, l2), _ = rect.maps
    wrong = cv2.remap(raw[1][0], l1, l2, cv2.INTER_LINEAR)
    assert not np.array_equal(wrong, frame.right)


def test_rectifier_passthrough_and_size_check():
    K = np.array([[80.0, 0, 48], [0, 80, 32], [0, 0, 1]])
    cal = StereoCalibration.rectified_identity(K, 0.06, (W, H))
    rect = Rectifier(cal)
    assert rect.passthrough and rect.maps is None
    left, right = code_image(1, 0), code_image(1, 1)
    out_l, out_r = rect.apply(left, right)
    assert out_l is left and out_r is right
    with pytest.raises(HandARError, match=r"left frame size 192x128 does not match the calibration's image size "
                                          r"96x64"):
        rect.apply(cv2.resize(left, (2 * W, 2 * H)), cv2.resize(right, (2 * W, 2 * H)))
    rc = Rectifier(_rig((W, H))).rectified_calibration
    assert rc.is_rectified() and rc.image_size == (W, H)


def test_open_source_with_calibration(videos, tmp_path):
    cal = _rig((W, H))
    with open_source(SourceSpec("sbs-video", path=videos["sbs"]), calibration=cal) as src:
        frames = list(src)
        assert src.calibration.is_rectified()
    assert len(frames) == N and frames[0].left.shape == (H, W, 3)
    assert not np.array_equal(frames[0].left, code_image(0, 0))  # remapped
    cal.save(tmp_path / "wrong.yml")
    wrong = _rig((640, 480))
    with pytest.raises(HandARError, match="frame size 96x64 does not match the calibration's image size 640x480"):
        open_source(SourceSpec("videos", left=videos["left"], right=videos["right"]), calibration=wrong)
    with open_source(SourceSpec("videos", left=videos["left"], right=videos["right"]),
                     calibration=str(tmp_path / "wrong.yml")) as src:  # a path is loaded
        assert src.read().left.shape == (H, W, 3)
    assert threading.active_count() == 1 or all(not t.name.startswith("handar-capture") or not t.is_alive()
                                                for t in threading.enumerate())


# ---------------------------------------------------------------------------------------------- argument helpers


def _parser(**kw):
    p = argparse.ArgumentParser()
    add_source_arguments(p, **kw)
    return p


def test_source_arguments(videos, data_dir):
    p = _parser()
    d = data_dir / "opencv_stereo"
    spec = spec_from_args(p.parse_args(["--left", str(d / "left*.jpg"), "--right", str(d / "right*.jpg")]))
    assert spec.kind == "files"
    with source_from_args(p.parse_args(["--left", videos["left"], "--right", videos["right"], "--live"])) as src:
        assert src.kind == "videos" and src.is_live
    assert spec_from_args(p.parse_args(["--cameras", "0", "1", "--camera-size", "640x480"])) == \
        SourceSpec("cameras", left=0, right=1, size=(640, 480))
    assert spec_from_args(p.parse_args(["--sbs-camera", "2"])).device == 2
    assert spec_from_args(p.parse_args(["--sbs", "x.mp4", "--pace", "--fps", "15"])) == \
        SourceSpec("sbs-video", path="x.mp4", fps=15.0, pace=True)
    assert spec_from_args(p.parse_args(["--session", "S"])) == SourceSpec("session", path="S")
    with pytest.raises(HandARError, match="--left and --right go together"):
        spec_from_args(p.parse_args(["--left", "a*.jpg"]))
    with pytest.raises(HandARError, match="choose one frame source, not --left/--right and --session"):
        spec_from_args(p.parse_args(["--left", "a", "--right", "b", "--session", "S"]))
    with pytest.raises(HandARError, match=r"choose a frame source: --left L --right R \| --sbs VIDEO"):
        spec_from_args(p.parse_args([]))
    # the subset `handar track` uses
    t = _parser(kinds=("files", "sbs", "session"))
    with pytest.raises(SystemExit):
        t.parse_args(["--cameras", "0", "1"])
    with pytest.raises(HandARError, match=r"^choose a frame source: --left L --right R \| --sbs VIDEO \| "
                                          r"--session DIR$"):
        spec_from_args(t.parse_args([]))
    assert spec_from_args(_parser(required=False).parse_args([])) is None


# ---------------------------------------------------------------------------------------------- handar sources


def _one_line_error(r, pattern):
    import re

    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert re.search(pattern, lines[0]), lines[0]


def test_cli_help(handar):
    r = handar("sources", "--help")
    assert r.returncode == 0
    for opt in ("--left", "--right", "--sbs", "--session", "--cameras", "--sbs-camera", "--calib", "--save"):
        assert opt in r.stdout


def test_cli_probes_real_globs(handar, data_dir):
    d = data_dir / "opencv_stereo"
    r = handar("sources", "--left", d / "left*.jpg", "--right", d / "right*.jpg")
    assert r.returncode == 0, r.stderr
    assert "640x480" in r.stdout and "pairs:       13" in r.stdout and "read:        13 pairs" in r.stdout
    r = handar("sources", "--left", d / "left*.jpg", "--right", d / "right*.jpg", "--json", "--frames", "5")
    out = json.loads(r.stdout)
    assert out["image_size"] == [640, 480] and out["frame_count"] == 13 and out["pairs_read"] == 5
    assert out["times"] == pytest.approx([i / 30 for i in range(5)], abs=1e-6) and out["indices"] == [0, 1, 2, 3, 4]


def test_cli_live_video_and_save_session(handar, videos, tmp_path):
    r = handar("sources", "--sbs", videos["sbs"], "--live", "--pace", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["live"] and out["frame_count"] is None and out["kind"] == "sbs-video"
    assert out["pairs_read"] + out["stats"]["dropped"] == N
    cal = _rig((W, H))
    cal.save(tmp_path / "rig.yml")
    r = handar("sources", "--left", videos["left"], "--right", videos["right"], "--calib", tmp_path / "rig.yml",
               "--save", tmp_path / "rec", "--format", "png")
    assert r.returncode == 0, r.stderr
    assert f"saved:       {N} pairs" in r.stdout
    s = Session(tmp_path / "rec")
    assert s.frame_count == N and s.image_size == (W, H) and s.header["complete"]
    assert s.calibration().is_rectified()  # the stored pairs are rectified: their calibration says so
    assert s.times() == pytest.approx([k / FPS for k in range(N)], abs=1e-6)
    # raw copy with the original calibration, then re-read that session through the session source
    r = handar("sources", "--sbs", videos["sbs"], "--calib", tmp_path / "rig.yml", "--save", tmp_path / "raw",
               "--save-raw", "--format", "png", "--json")
    assert r.returncode == 0, r.stderr
    raw = Session(tmp_path / "raw")
    assert not raw.calibration().is_rectified()
    left, right = raw.read_pair(7)
    assert decode(left) == decode(right) == 7
    r = handar("sources", "--session", tmp_path / "raw", "--save", tmp_path / "copy", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["pairs_read"] == N and Session(tmp_path / "copy").frame_count == N
    np.testing.assert_allclose(load_stereo(tmp_path / "copy" / "calibration.yml").K1, cal.K1)


def test_cli_bad_input_subprocess(handar, videos, data_dir, tmp_path):
    """Through the real `handar` process: exit 2, one line, no traceback, no OpenCV log noise."""
    d = data_dir / "opencv_stereo"
    _one_line_error(handar("sources", "--cameras", "7", "8"), r"^handar sources: error: cannot open camera device 7$")
    _one_line_error(handar("sources", "--left", tmp_path / "none*.jpg", "--right", d / "right*.jpg"),
                    r"no file matches")
    _rig((640, 480)).save(tmp_path / "rig640.yml")
    _one_line_error(handar("sources", "--sbs", videos["sbs"], "--calib", tmp_path / "rig640.yml"),
                    r"frame size 96x64 does not match the calibration's image size 640x480")


class _Result:
    def __init__(self, returncode, stderr):
        self.returncode, self.stderr = returncode, stderr


@pytest.fixture
def handar_inproc(capfd):
    """`handar` run in this process (same dispatcher and error handling, without a Python start per case);
    capfd also catches what OpenCV writes to the C-level stderr."""
    from blender_handar import cli

    def run(*args):
        capfd.readouterr()
        try:
            code = cli.main([str(a) for a in args])
        except SystemExit as exc:
            code = exc.code
        return _Result(code, capfd.readouterr().err)

    return run


def test_cli_bad_input(handar_inproc, videos, data_dir, tmp_path):
    handar = handar_inproc
    d = data_dir / "opencv_stereo"
    _one_line_error(handar("sources", "--sbs-camera", "7"), r"cannot open camera device 7$")
    _one_line_error(handar("sources", "--left", d / "left*.jpg", "--right", d / "right0*.jpg"), r"differ in count")
    _one_line_error(handar("sources", "--left", d / "left*.jpg"), r"--left and --right go together")
    _one_line_error(handar("sources"), r"choose a frame source")
    _one_line_error(handar("sources", "--session", tmp_path / "nope"), r"session folder not found")
    _one_line_error(handar("sources", "--left", videos["left"], "--right", videos["big"]), r"differ in size")
    _one_line_error(handar("sources", "--sbs", videos["bad"]), r"cannot open video")
    _one_line_error(handar("sources", "--sbs", videos["sbs"], "--fps", "-3"), r"--fps must be positive")
    _one_line_error(handar("sources", "--sbs", videos["sbs"], "--frames", "0"), r"--frames must be at least 1")
    _one_line_error(handar("sources", "--cameras", "0"), r"expected 2 arguments")
    (tmp_path / "corrupt.yml").write_text("%YAML:1.0\nK1: [unterminated\n")
    _one_line_error(handar("sources", "--sbs", videos["sbs"], "--calib", tmp_path / "corrupt.yml"),
                    r"corrupt\.yml")
    _one_line_error(handar("sources", "--left", d / "left*.jpg", "--right", d / "right*.jpg", "--save",
                           tmp_path / "out"), r"--save needs --calib")
    assert not (tmp_path / "out").exists()
    _one_line_error(handar("sources", "--sbs", videos["sbs"], "--cameras", "0", "1"), r"choose one frame source")


def test_cli_snapshot(handar, data_dir, tmp_path):
    d = data_dir / "opencv_stereo"
    r = handar("sources", "--left", d / "left*.jpg", "--right", d / "right*.jpg", "--frames", "2", "--snapshot",
               tmp_path / "snap.png")
    assert r.returncode == 0, r.stderr
    snap = cv2.imread(str(tmp_path / "snap.png"))
    assert snap.shape == (480, 1280, 3)
    assert (snap[32, 100] == (0, 255, 0)).all() and (snap[100, 640] == (0, 0, 255)).all()  # lines drawn
    left = cv2.imread(str(d / "left01.jpg"))
    assert np.array_equal(snap[330:350, 100:300], left[330:350, 100:300])  # the first pair itself, between lines


def test_cli_ctrl_c_keeps_the_recording(root, videos, tmp_path):
    """A live recording is stopped with Ctrl-C: the session is closed, complete and readable."""
    import os
    import signal
    import subprocess
    import sys

    cal = StereoCalibration.rectified_identity(np.array([[80.0, 0, 48], [0, 80, 32], [0, 0, 1]]), 0.06, (W, H))
    cal.save(tmp_path / "rig.yml")
    env = dict(os.environ, PYTHONPATH=str(root))
    p = subprocess.Popen([sys.executable, "-m", "blender_handar", "sources", "--sbs", videos["sbs"], "--live",
                          "--pace", "--fps", "10", "--calib", str(tmp_path / "rig.yml"), "--save",
                          str(tmp_path / "rec"), "--json"], cwd=root, env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 20
    while not (tmp_path / "rec" / "frames.jsonl").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.6)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=20)
    assert p.returncode == 0 and "Traceback" not in err, err
    result = json.loads(out)
    assert result["interrupted"] and 0 < result["pairs_read"] < N
    s = Session(tmp_path / "rec")
    assert s.header["complete"] and s.frame_count == result["pairs_read"]
    for i in range(s.frame_count):
        left, right = s.read_pair(i)
        assert decode(left) == decode(right) == result["indices"][i]


def test_camera_path_with_files_standing_in(videos, monkeypatch):
    """The camera code path (device indices) on real captures of the test videos: live, monotonic time stamps,
    and a camera that stops delivering (here: the file ends) is reported, not taken for the end of the stream."""
    import blender_handar.sources as sources

    real_open = sources._open_capture
    files = {0: videos["left"], 1: videos["right"]}
    monkeypatch.setattr(sources, "_open_capture", lambda target, *a: real_open(files[target]))
    src = open_source(SourceSpec("cameras", left=0, right=1, fps=60), calibration=None)
    assert src.is_live and src.frame_count is None and src.kind == "cameras"
    src.frame_timeout = 0.3
    got = []
    with pytest.raises(HandARError, match=r"camera 0 \(left\) \+ camera 1 \(right\) stopped delivering frames"):
        while True:
            f = src.read()
            got.append(f)
            time.sleep(0.005)
    src.close()
    assert got and [check_pair(f) for f in got] == [f.index for f in got]
    assert all(b.time > a.time for a, b in zip(got, got[1:]))
    assert src.stats["failed_grabs"] > 0 and not src.running


def test_rectifier_on_real_pairs(data_dir):
    """OpenCV's real chessboard pairs, through the glob source and the Rectifier with a stereo calibration made
    here: matching corners end up on the same row (the raw pairs are several pixels apart)."""
    d = data_dir / "opencv_stereo"
    obj = np.zeros((54, 3), np.float32)
    obj[:, :2] = np.mgrid[0:9, 0:6].T.reshape(-1, 2) * 0.025
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 1e-3)

    def corners(img):
        g = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        ok, c = cv2.findChessboardCorners(g, (9, 6), cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
        return cv2.cornerSubPix(g, c, (11, 11), (-1, -1), crit)[:, 0] if ok else None

    frames = list(open_source(SourceSpec("images", left=str(d / "left*.jpg"), right=str(d / "right*.jpg"))))
    found = [(corners(f.left), corners(f.right)) for f in frames]
    found = [(a, b) for a, b in found if a is not None and b is not None]
    assert len(found) >= 10
    size = (640, 480)
    objs = [obj] * len(found)
    _, K1, D1, _, _ = cv2.calibrateCamera(objs, [a for a, _ in found], size, None, None)
    _, K2, D2, _, _ = cv2.calibrateCamera(objs, [b for _, b in found], size, None, None)
    _, K1, D1, K2, D2, R, T, _, _ = cv2.stereoCalibrate(objs, [a for a, _ in found], [b for _, b in found], K1, D1,
                                                        K2, D2, size, flags=cv2.CALIB_FIX_INTRINSIC)
    rect = Rectifier(StereoCalibration(K1, D1, K2, D2, R, T, size))
    raw_dy = np.mean([np.abs(a[:, 1] - b[:, 1]).mean() for a, b in found])
    dys = []
    for f in frames:
        g = rect(f)
        a, b = corners(g.left), corners(g.right)
        if a is not None and b is not None:
            dys.append(np.abs(a[:, 1] - b[:, 1]).mean())
    assert len(dys) >= 10
    assert raw_dy > 2.0 and np.mean(dys) < 0.5, (raw_dy, np.mean(dys))


def test_empty_video_is_an_error(tmp_path):
    path = tmp_path / "empty.avi"
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), FPS, (W, H))
    vw.release()
    if not path.exists() or path.stat().st_size == 0:
        path.write_bytes(b"")
    with pytest.raises(HandARError, match=r"empty\.avi"):
        open_source(SourceSpec("sbs-video", path=str(path)))
