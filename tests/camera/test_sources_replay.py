"""Recording, frame sources and replay: reproduction of the features, and bad sources."""

from __future__ import annotations

import csv
import shutil

import cv2
import numpy as np
import pytest

import camera.sources as sources_mod
from camera import (
    CameraSensor,
    FrameFaults,
    ImageFolderSource,
    PinholeCamera,
    Recorder,
    Renderer,
    RenderStyle,
    Tracker,
    VideoFileSource,
    natural_key,
    open_source,
    read_features_csv,
    track_source,
    write_features_csv,
)
from camera.sources import DeviceSource
from vsbase.errors import FrameSourceError, ParameterError

CAM = PinholeCamera.looking_down((0.0, 0.0), height_m=0.5, scale_px_per_m=1800.0, fps=500.0)
N_FRAMES = 120
OCCLUDED = (0.1, 0.12)          # frames 50..59


def _record(path, n=N_FRAMES):
    """Record a noisy synthetic run; return the live features (n, 2), validity and truth."""
    sensor = CameraSensor(CAM, style=RenderStyle(marker_radius_m=4.5 / 1800.0, noise_sigma=2.0),
                          faults=FrameFaults(occlusions_s=(OCCLUDED,)))
    sensor.reset(np.random.default_rng(11))
    live, valid, truth = [], [], []
    with Recorder(path, CAM.fps, (CAM.width, CAM.height)) as rec:
        for k in range(n):
            t = k / CAM.fps
            p = np.array([0.012 * np.cos(2 * np.pi * 2 * t), 0.01 * np.sin(2 * np.pi * 3 * t)])
            m = sensor.capture(t, p[None])
            rec.write(m.frame, t, sensor.last_true_uv_px, p)
            live.append(m.uv_px)
            valid.append(m.valid)
            truth.append(sensor.last_true_uv_px)
    return np.array(live), np.array(valid), np.array(truth)


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    d = tmp_path_factory.mktemp("rec")
    out = {}
    for ext in ("avi", "mp4"):
        path = d / f"run.{ext}"
        out[ext] = (path,) + _record(path)
    return out


# lossless FFV1: the decoded frames are the rendered ones, so the features are identical
# (requirement 0.05 px); mp4v: compression error of a few grey levels at the disc edge
# (requirement 0.3 px; measured ~0.03 px).
@pytest.mark.parametrize("ext, tol_px", [("avi", 0.05), ("mp4", 0.3)])
def test_replay_reproduces_the_recorded_features(recordings, tmp_path, ext, tol_px):
    path, live, valid, truth = recordings[ext]
    with open_source(path) as src:
        assert isinstance(src, VideoFileSource)
        assert src.fps == pytest.approx(500.0) and src.frame_size == (128, 128)
        table = track_source(src, Tracker())
    assert len(table) == N_FRAMES
    np.testing.assert_array_equal(table.frame, np.arange(N_FRAMES))
    np.testing.assert_allclose(table.t_s, np.arange(N_FRAMES) / 500.0, atol=1e-12)  # from the sidecar
    np.testing.assert_array_equal(table.valid, valid)
    assert (~table.valid).sum() == 10                             # the occlusion window
    assert all(table.reason[k].startswith("no blob") for k in range(50, 60))
    err = np.linalg.norm(table.uv_px[valid] - live[valid], axis=1)
    assert err.max() <= tol_px
    if ext == "avi":
        assert err.max() == 0.0                                   # lossless: bit-identical frames
    np.testing.assert_allclose(table.u_true_px, truth[:, 0], atol=1e-6)
    s = table.summary
    assert s["frames"] == N_FRAMES and s["valid"] == N_FRAMES - 10
    assert s["decode_s"] > 0 and s["track_s"] > 0 and s["track_fps"] > 0
    assert s["reasons"] == {"no blob above the threshold": 10}
    assert s["rms_error_px"] <= tol_px
    # features.csv: the required columns first, NaN for invalid frames, round trip
    out = write_features_csv(tmp_path / "features.csv", table)
    with out.open() as fh:
        header = next(csv.reader(fh))
    assert header[:5] == ["frame", "t_s", "u_px", "v_px", "valid"]
    back = read_features_csv(out)
    np.testing.assert_array_equal(back.valid, table.valid)
    np.testing.assert_allclose(back.uv_px, table.uv_px, atol=1e-6, equal_nan=True)
    np.testing.assert_allclose(back.t_s, table.t_s, rtol=1e-9)


def test_video_without_sidecar_uses_the_container_rate(recordings, tmp_path):
    path = tmp_path / "copy.avi"
    shutil.copy(recordings["avi"][0], path)
    with VideoFileSource(path) as src:
        assert src.truth is None and src.fps == pytest.approx(500.0)
        table = track_source(src)
    np.testing.assert_allclose(table.t_s, np.arange(N_FRAMES) / 500.0, atol=1e-12)
    assert "rms_error_px" not in table.summary
    with VideoFileSource(path, fps=100.0) as src:                # --fps overrides
        assert [t for _, t, _ in src][:3] == [0.0, 0.01, 0.02]


def test_source_can_be_iterated_twice(recordings):
    with VideoFileSource(recordings["avi"][0]) as src:
        a = sum(1 for _ in src)
        b = sum(1 for _ in src)
    assert a == b == N_FRAMES


# ----------------------------------------------------------------------------- bad sources


def _raises(fn, path, what):
    with pytest.raises(FrameSourceError) as ei:
        src = fn()
        for _ in src:
            pass
    msg = str(ei.value)
    assert str(path) in msg and what in msg, msg
    assert isinstance(ei.value, ParameterError)                   # CLI exit 2


def test_missing_file(tmp_path):
    p = tmp_path / "nope.mp4"
    _raises(lambda: open_source(p), p, "no such file")


def test_empty_file(tmp_path):
    p = tmp_path / "empty.mp4"
    p.touch()
    _raises(lambda: open_source(p), p, "empty")


def test_text_file_named_mp4(tmp_path):
    p = tmp_path / "notes.mp4"
    p.write_text("this is not a video\n" * 50)
    _raises(lambda: open_source(p), p, "cannot be opened as a video")


@pytest.mark.parametrize("ext, what", [("mp4", "cannot be opened"), ("avi", "truncated")])
def test_truncated_video(recordings, tmp_path, ext, what):
    data = recordings[ext][0].read_bytes()
    p = tmp_path / f"cut.{ext}"
    p.write_bytes(data[: len(data) // 2])
    _raises(lambda: open_source(p), p, what)


def test_truncated_video_with_sidecar(recordings, tmp_path):
    src_path = recordings["avi"][0]
    p = tmp_path / "run.avi"
    p.write_bytes(src_path.read_bytes()[: src_path.stat().st_size // 2])
    shutil.copy(src_path.with_name("run.frames.csv"), tmp_path / "run.frames.csv")
    _raises(lambda: open_source(p), p, "truncated")


def test_sidecar_with_wrong_row_count(recordings, tmp_path):
    p = tmp_path / "run.avi"
    shutil.copy(recordings["avi"][0], p)
    lines = recordings["avi"][0].with_name("run.frames.csv").read_text().splitlines()
    (tmp_path / "run.frames.csv").write_text("\n".join(lines[:-5]) + "\n")
    _raises(lambda: open_source(p), p, "sidecar")


def test_video_with_no_usable_frame_rate(recordings, tmp_path, monkeypatch):
    """FFmpeg substitutes 25 fps for a missing rate; a capture that reports 0 must be refused."""
    p = tmp_path / "norate.avi"
    shutil.copy(recordings["avi"][0], p)

    real = cv2.VideoCapture

    class NoRate:                 # a wrapper: subclassing cv2.VideoCapture segfaults at exit
        def __init__(self, *args):
            self._cap = real(*args)

        def get(self, prop):
            return 0.0 if prop == cv2.CAP_PROP_FPS else self._cap.get(prop)

        def __getattr__(self, name):
            return getattr(self._cap, name)

    monkeypatch.setattr(sources_mod.cv2, "VideoCapture", NoRate)
    _raises(lambda: open_source(p), p, "no usable frame rate")
    with open_source(p, fps=200.0) as src:                        # --fps rescues it
        assert src.fps == 200.0


def _write_folder(d, names, sizes=None):
    d.mkdir()
    for k, name in enumerate(names):
        w, h = (sizes or {}).get(name, (32, 24))
        img = np.full((h, w), 10 + k, np.uint8)
        cv2.imwrite(str(d / name), img)
    return d


def test_image_folder_natural_order_and_gaps(tmp_path):
    d = _write_folder(tmp_path / "imgs", ["frame10.png", "frame2.png", "frame1.png", "frame3.png"])
    (d / "notes.txt").write_text("ignored")
    with open_source(d, fps=100.0) as src:
        assert isinstance(src, ImageFolderSource)
        assert [f.name for f in src.files] == ["frame1.png", "frame2.png", "frame3.png", "frame10.png"]
        items = list(src)
    assert [i for i, _, _ in items] == [0, 1, 2, 3]
    np.testing.assert_allclose([t for _, t, _ in items], [0.0, 0.01, 0.02, 0.09])   # 10 − 1 frames
    assert [int(f[0, 0]) for _, _, f in items] == [12, 11, 13, 10]   # written in the listed order
    assert len(src.warnings) == 1 and "6 frame(s) missing between frame3.png and frame10.png" \
        in src.warnings[0]
    assert src.frame_size == (32, 24)
    assert sorted(["a10", "a9", "b1", "a100"], key=natural_key) == ["a9", "a10", "a100", "b1"]


def test_image_folder_frames_of_different_sizes(tmp_path):
    d = _write_folder(tmp_path / "mixed", ["f0.png", "f1.png", "f2.png"], sizes={"f2.png": (40, 24)})
    _raises(lambda: open_source(d, fps=30.0), d, "f2.png is 40x24")


def test_image_folder_without_fps(tmp_path):
    d = _write_folder(tmp_path / "nofps", ["f0.png", "f1.png"])
    _raises(lambda: open_source(d), d, "no frame rate")


def test_image_folder_empty_or_corrupt(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    _raises(lambda: open_source(empty, fps=10.0), empty, "no image files")
    d = _write_folder(tmp_path / "bad", ["f0.png"])
    (d / "f1.png").write_text("not a png")
    _raises(lambda: open_source(d, fps=10.0), d, "f1.png cannot be read")


def test_absent_device():
    with pytest.raises(FrameSourceError, match="device 97"):
        DeviceSource(97)


def test_recorder_rejects_bad_input(tmp_path):
    with pytest.raises(ParameterError, match="extension"):
        Recorder(tmp_path / "x.xyz", 30.0, (16, 16))
    with pytest.raises(ParameterError, match="does not exist"):
        Recorder(tmp_path / "no" / "x.avi", 30.0, (16, 16))
    with Recorder(tmp_path / "x.avi", 30.0, (16, 16)) as rec:
        with pytest.raises(ParameterError, match="frame"):
            rec.write(np.zeros((8, 8), np.uint8), 0.0)
        rec.write(np.zeros((16, 16), np.uint8), 0.0)
        with pytest.raises(ParameterError, match="t_s"):
            rec.write(np.zeros((16, 16), np.uint8), 0.0)          # not increasing


class _Frames:
    """A frame source from a list of frames (what track_source reads of a source)."""

    def __init__(self, frames, fps=100.0):
        self.frames, self.fps = frames, fps

    def __iter__(self):
        return ((i, i / self.fps, f) for i, f in enumerate(self.frames))


def test_the_dominant_size_reason_points_at_the_limit_that_fired():
    from camera.replay import invalid_hint
    # a marker that doubles its radius after 5 frames: refused by area_ratio × its learnt area, not max_area_px
    cam = PinholeCamera(fx=100.0, fy=100.0, cx=0.0, cy=0.0, width=96, height=96)
    ren = Renderer(cam, RenderStyle())
    frames = [ren.render_px(np.array([(48.0, 48.0)]), 4.5 if k < 5 else 9.0).copy() for k in range(20)]
    table = track_source(_Frames(frames), Tracker())
    assert table.valid.sum() == 5
    (warning,) = table.summary["warnings"]
    assert '"blob too large"' in warning and "tracker.area_ratio" in warning and "max_area_px" not in warning
    assert table.summary["reasons"] == {"blob too large": 15}      # the summary's keys are unchanged
    # a reason naming max_area_px keeps the max_area_px hint
    assert "tracker.max_area_px" in invalid_hint("blob too large (6000 px > max_area_px = 5000, expected ≈ 66 px)")
    assert "tracker.area_ratio" in invalid_hint("blob too small (20 px < expected area / area_ratio = "
                                                "64.0 / 2 = 32.0 px)")
    assert "tracker.min_area_px" in invalid_hint("blob too small (9 px < min_area_px = 16)")


def test_the_first_frames_tracking_is_timed_apart_from_the_steady_rate():
    """The first ``track()`` also loads the compiled kernels (about 1,600 frames/s on a 1,501-frame replay
    where the steady rate is about 22,000): it is reported as ``first_track_s`` and kept out of
    ``track_s`` and ``track_fps``."""
    import time

    class SlowFirst(Tracker):
        calls = 0

        def track(self, img):
            SlowFirst.calls += 1
            if SlowFirst.calls == 1:
                time.sleep(0.2)
            return super().track(img)

    class Frames:
        frame_size = (64, 48)

        def __iter__(self):
            for k in range(5):
                img = np.zeros((48, 64), np.uint8)
                img[20:26, 10 + k:16 + k] = 255
                yield k, k / 50.0, img

    s = track_source(Frames(), SlowFirst()).summary
    assert s["first_track_s"] >= 0.2 and s["track_s"] < 0.1
    assert s["track_fps"] == pytest.approx(4 / s["track_s"])
    one = track_source(Frames(), Tracker(), max_frames=1).summary
    assert one["track_s"] == one["first_track_s"] > 0 and one["track_fps"] == pytest.approx(1 / one["track_s"])
