"""Tracker paths that the broad tests leave open (issue 18, mutation testing).

Each test pins one rule against an independent reference: OpenCV's own conversion / Otsu threshold,
plain numpy on frames whose answer is known exactly (axis-aligned rectangles in fixed mode: area = pixel
count, grey centroid = geometric centre), or an asymmetric blob (a grey "skirt" on one side) whose centroid
moves with the weight floor, where a symmetric disc would hide a wrong floor.  Frames are 24–128 px.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

import camera.tracker as tracker_module
from camera import Tracker, TrackerParams
from vsbase.errors import ParameterError

T = 100                                                # the fixed threshold of these tests


def _rects(*rects, size=(64, 64), bg=20, level=200):
    """A (H, W) = ``size`` frame of ``bg`` with the rectangles ``(x0, y0, w, h)`` at ``level``."""
    frame = np.full(size, bg, np.uint8)
    for x0, y0, w, h in rects:
        frame[y0:y0 + h, x0:x0 + w] = level
    return frame


def _fixed(**kw):
    return Tracker(TrackerParams(threshold_mode="fixed", threshold=T, **kw))


def _square(u, v, size=(64, 64), bg=20):
    """A 6×6 square of centre (u, v) (u, v = integer + 0.5)."""
    return _rects((int(u - 2.5), int(v - 2.5), 6, 6), size=size, bg=bg)


# ----------------------------------------------------------------------------- the frame's type and layout
class _Sub(np.ndarray):
    """An ndarray subclass (what np.memmap or a frame grabber's buffer type is)."""


def test_bad_frames_are_refused_with_their_shape_and_dtype():
    msg = "frame with shape {} and dtype {} is not allowed: expected uint8 (H, W) or (H, W, 3)"
    cases = [([[1, 2]], None, None), (np.zeros((10, 12), np.float32), (10, 12), "float32"),
             (np.zeros((8, 8, 2), np.uint8), (8, 8, 2), "uint8"), (np.zeros((8, 8, 5), np.uint8), (8, 8, 5), "uint8"),
             (np.zeros((8, 8, 3, 1), np.uint8), (8, 8, 3, 1), "uint8"), (np.zeros(8, np.uint8), (8,), "uint8"),
             (np.zeros((0, 4), np.uint8), (0, 4), "uint8")]
    for frame, shape, dtype in cases:
        with pytest.raises(ParameterError) as err:
            Tracker().track(frame)
        assert str(err.value) == msg.format(shape, dtype)


def test_every_accepted_layout_is_tracked_as_its_opencv_grey_image():
    """BGR and BGRA frames are converted by OpenCV (the reference: ``cv2.cvtColor``), an (H, W, 1) frame is
    its single channel; ndarray subclasses are accepted alike (down to a 1×1 frame).  The marker is green on
    a flat blue channel, so that reading a channel instead of converting loses it."""
    yy, xx = np.mgrid[:64, :80]
    g = np.rint(16 + 224 * np.clip(4.5 + 0.5 - np.hypot(xx - 50.3, yy - 21.8), 0, 1)).astype(np.uint8)
    bgr = np.dstack([np.full_like(g, 16), g, np.full_like(g, 30)])
    bgra = np.dstack([bgr, np.full_like(g, 255)])
    want = Tracker().track(cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY))
    assert want.valid and np.hypot(*(want.uv_px - (50.3, 21.8))) < 0.05
    for frame, grey in [(bgr, cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)), (bgra, cv2.cvtColor(bgra, cv2.COLOR_BGRA2GRAY)),
                        (g[:, :, None], g)]:
        for f in (frame, frame.view(_Sub)):
            got, ref = Tracker().track(f), Tracker().track(grey)
            assert got.valid and tuple(got.uv_px) == tuple(ref.uv_px) and got.area_px == ref.area_px
    got = Tracker().track(g.view(_Sub))
    assert tuple(got.uv_px) == tuple(Tracker().track(g).uv_px)
    assert not Tracker().track(np.zeros((1, 1), np.uint8).view(_Sub)).valid      # accepted: no blob


# ----------------------------------------------------------------------------- the search window
def _second_search(frame_size, first, second, **kw):
    tr = _fixed(**kw)
    a = tr.track(_square(*first, size=frame_size))
    assert a.valid and a.search == "full"
    return tr.track(_square(*second, size=frame_size))


@pytest.mark.parametrize("axis", [0, 1])
def test_the_window_extent_grows_with_the_learnt_marker(axis):
    """With a learnt area A (a 6×6 square: 36 px², r = √(A/π) = 3.39 px) the half-size is
    h = max(roi_half_px, int(3 r) + 1) = 11 px: around a prediction at 32.5 (centre pixel 33) the window is
    22..44.  A blob reaching pixel 43 is searched in the window; one reaching pixel 44 (the window's last) or
    22 (its first) touches its border and is searched in full.  Along u (axis 0) and v (axis 1)."""
    def pt(c):
        return (c, 32.5) if axis == 0 else (32.5, c)
    assert _second_search((64, 64), pt(32.5), pt(40.5), roi_half_px=1).search == "roi"     # pixels 38..43
    assert _second_search((64, 64), pt(32.5), pt(41.5), roi_half_px=1).search == "full"    # 39..44
    assert _second_search((64, 64), pt(32.5), pt(25.5), roi_half_px=1).search == "roi"     # 23..28
    assert _second_search((64, 64), pt(32.5), pt(24.5), roi_half_px=1).search == "full"    # 22..27


@pytest.mark.parametrize("axis", [0, 1])
def test_a_window_clipped_by_the_image_starts_at_pixel_0(axis):
    """Near the left/top edge the window starts at pixel 0 (not 1, not a negative index): a marker whose blob
    starts at pixel 1 is found in the window."""
    def pt(c):
        return (c, 32.5) if axis == 0 else (32.5, c)
    res = _second_search((64, 64), pt(4.5), pt(3.5))                                        # pixels 1..6
    assert res.valid and res.search == "roi" and res.uv_px[axis] == 3.5


def test_roi_half_px_0_searches_the_full_frame_and_1_a_window():
    assert _second_search((64, 64), (30.5, 32.5), (31.5, 32.5), roi_half_px=0).search == "full"
    assert _second_search((64, 64), (30.5, 32.5), (31.5, 32.5), roi_half_px=1).search == "roi"


def test_a_window_as_large_as_a_strip_is_used_and_one_as_large_as_the_frame_is_not():
    """A window is searched when it is smaller than the frame along at least one axis: in a 128×24 strip the
    33×33 window is cut to 33×24 (full height, not full width) and still used, wherever along the strip; in a
    24×24 frame it would be the whole frame, which is then searched as such ("full")."""
    for u in (30.5, 100.5):
        assert _second_search((24, 128), (u, 11.5), (u + 1, 11.5)).search == "roi"         # (H, W) = (24, 128)
        assert _second_search((128, 24), (11.5, u), (11.5, u + 1)).search == "roi"
    assert _second_search((24, 24), (11.5, 11.5), (12.5, 11.5)).search == "full"


@pytest.mark.parametrize("axis", [0, 1])
def test_a_prediction_that_runs_off_the_frame_skips_the_window(axis):
    """A marker leaving the frame at 10 px/frame: the coasting prediction runs past the edge (at 79.5 the
    window would start at pixel 64 = W: empty) and the frame is searched in full, without an error."""
    def pt(c):
        return (c, 32.5) if axis == 0 else (32.5, c)
    tr = _fixed()
    for c in (39.5, 49.5, 59.5):
        assert tr.track(_square(*pt(c))).valid
    for _ in range(3):
        res = tr.track(_rects())
        assert not res.valid and res.reason == "no blob above the threshold" and res.search == "full"


def test_the_window_buffer_follows_windows_of_other_shapes():
    """The background-subtracted window is kept in a buffer that grows as needed: a window cut by the left
    edge (tall: 33×25) and then one cut by the top edge (wide: 25×33), and the reverse order, give exactly
    the results of fresh trackers (reset() keeps the buffer)."""
    def run(tr, centres):
        out = []
        for c in centres:
            res = tr.track(_frame_disc(*c))
            out.append((res.valid, res.search, tuple(res.uv_px)))
        return out
    tall, wide = [(8.3, 40.6), (8.6, 40.2)], [(40.6, 8.3), (40.2, 8.6)]
    for first, then in [(tall, wide), (wide, tall)]:
        tr = Tracker()
        run(tr, first)
        tr.reset()
        got = run(tr, then)
        assert got == run(Tracker(), then) and got[1][:2] == (True, "roi")


def _frame_disc(u, v, size=(64, 64)):
    yy, xx = np.mgrid[:size[0], :size[1]]
    return np.rint(16 + 224 * np.clip(4.5 + 0.5 - np.hypot(xx - u, yy - v), 0, 1)).astype(np.uint8)


# ----------------------------------------------------------------------------- prediction and gate
def _far(*rects):
    return _rects((52, 52, 6, 6), *rects)                # a blob at (54.5, 54.5): never inside the gate


def test_the_prediction_and_gate_while_coasting_and_after_a_gap():
    """Constant velocity (3, −4) px/frame: after k missed frames the prediction is last + (k + 1)·v and the
    gate widens by k·|v|/2 (|v| = 5 px); a marker found after a gap of k frames sets v = displacement/(k + 1)."""
    tr = _fixed()
    for u, v in [(22.5, 40.5), (25.5, 36.5)]:
        assert tr.track(_square(u, v)).valid
    near = "no blob near the predicted position {} px (gate {} px; 1 blob(s) elsewhere)"
    assert tr.track(_far()).reason == near.format("(28.5, 32.5)", 12)
    assert tr.track(_far()).reason == near.format("(31.5, 28.5)", 14.5)
    res = tr.track(_square(34.5, 24.5))                  # where the prediction was (k = 2 missed frames)
    assert res.valid and tuple(res.uv_px) == (34.5, 24.5)
    assert tr.track(_far()).reason == near.format("(37.5, 20.5)", 12)     # v = (9, −12)/3 = (3, −4)


def test_the_start_position_gates_the_first_acquisition_at_twice_gate_px():
    """init_px = (20.5, 30.5): a blob 30 px away (more than 2·gate_px = 24) is not acquired."""
    res = _fixed(init_px=(20.5, 30.5)).track(_square(50.5, 30.5))
    assert res.reason == "no blob near the predicted position (20.5, 30.5) px (gate 24 px; 1 blob(s) elsewhere)"
    assert _fixed(init_px=(20.5, 30.5)).track(_square(42.5, 30.5)).valid                  # 22 px: acquired


def test_after_a_loss_the_last_position_is_the_hint():
    """After coast_frames misses the track is dropped; the re-acquisition prefers the blob at the last
    position (both coordinates) over equal blobs at the coasted prediction's u or v."""
    tr = _fixed()
    for u, v in [(16.5, 16.5), (18.5, 19.5)]:                                             # v = (2, 3)
        assert tr.track(_square(u, v)).valid
    for _ in range(tr.params.coast_frames + 1):
        assert not tr.track(_rects()).valid
    assert tr.last_uv_px is None
    # the last prediction was (18.5, 19.5) + 6·(2, 3) = (30.5, 37.5)
    res = tr.track(_rects((16, 17, 6, 6), (28, 17, 6, 6), (16, 35, 6, 6)))
    assert res.valid and tuple(res.uv_px) == (18.5, 19.5)


# ----------------------------------------------------------------------------- thresholds
def test_otsu_mode_uses_opencvs_otsu_threshold_clamped_to_otsu_min():
    frame = _rects((28, 28, 6, 6), bg=80, level=230)
    frame[5:15, 5:15] = 20
    otsu = int(cv2.threshold(frame, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)[0])
    assert otsu not in (64, 128) and 64 < otsu
    res = Tracker(TrackerParams(threshold_mode="otsu")).track(frame)
    assert res.threshold == otsu
    assert Tracker(TrackerParams(threshold_mode="otsu", otsu_min=otsu + 10)).track(frame).threshold == otsu + 10
    dark = Tracker(TrackerParams(threshold_mode="otsu", polarity="dark")).track(255 - frame)
    assert dark.threshold == 255 - otsu


def test_the_local_threshold_in_a_window_is_its_plane_plus_the_offset():
    tr = Tracker()
    assert tr.track(_frame_disc(30.3, 33.6)).valid
    res = tr.track(_frame_disc(30.8, 33.1))
    assert res.search == "roi" and res.threshold == 16.0 + 56


def test_an_invalid_frame_reports_its_area_and_threshold():
    res = _fixed(max_area_px=50.0).track(_rects((28, 28, 8, 8)))
    assert (res.valid, res.area_px, res.threshold, res.search) == (False, 64, 100.0, "full")


def _ramp(axis, size=(48, 64), descending=False):
    """A background rising (falling) by 1 grey level per pixel along ``axis`` (0: u, 1: v) from (to) 20."""
    yy, xx = np.mgrid[:size[0], :size[1]]
    x = xx if axis == 0 else yy
    return (20 + (x.max() - x if descending else x)).astype(np.uint8)


@pytest.mark.parametrize("axis", [0, 1])
def test_the_local_threshold_is_the_opening_at_the_blobs_rounded_centroid(axis):
    """On a ramp of 1 level/px the grey opening (side 39 px here) is the ramp itself but within 19 px of the
    ramp's high end (a monotonic profile is kept, clipped windows aside), so the reported threshold is
    20 + (the pixel of the blob's centroid along the ramp) + local_offset; a blob in the first/last line of
    the image (a 1-px strip touching the border, centroid in that line) reads the opening in that line:
    20 on a ramp that starts (ends) there."""
    H, W = 48, 64
    n = (W, H)[axis]
    for c, other in [(21.7, 30.2), (22.3, 17.6)]:
        frame = _ramp(axis).astype(float)
        yy, xx = np.mgrid[:H, :W]
        u, v = (c, other) if axis == 0 else (other, c)
        frame += 180 * np.clip(4.5 + 0.5 - np.hypot(xx - u, yy - v), 0, 1)
        res = Tracker().track(np.clip(np.rint(frame), 0, 255).astype(np.uint8))
        assert res.valid and res.threshold == 20 + np.floor(res.uv_px[axis] + 0.5) + 56
    for k in (0, n - 1):                                                   # a strip in the first / last line
        frame = _ramp(axis, descending=k > 0)
        if axis == 0:
            frame[10:30, k] = 250
        else:
            frame[k, 10:30] = 250
        res = Tracker().track(frame)
        assert res.reason.startswith("blob touches the image border") and res.threshold == 20 + 56


# ----------------------------------------------------------------------------- the opening's square
def _panel(side, size=(128, 200), inner=56, bg=16):
    frame = np.full(size, bg, np.uint8)
    y0, x0 = (size[0] - side) // 2, (size[1] - side) // 2
    frame[y0:y0 + side, x0:x0 + side] = inner
    return frame


def _side(r):
    return 2 * int(np.ceil(1.5 * r)) + 3


@pytest.mark.parametrize("kw, learn, r", [
    ({}, False, min(np.sqrt(5000 / np.pi), 128 / 4)),         # no size: min(√(max_area_px/π), min(W, H)/4)
    ({"max_area_px": 400.0}, False, np.sqrt(400 / np.pi)),
    ({}, True, None),                                                          # the learnt area
])
def test_the_opening_square_is_larger_than_the_expected_marker(kw, learn, r):
    """Local mode on a full frame: the background is the grey opening with a square of side
    2·ceil(1.5 r) + 3 [px].  A faint panel (40 levels above the background: below local_offset, never a blob)
    as large as that square is kept in the background, one pixel smaller is removed; a frame without a blob
    reports the opening's mean + local_offset, i.e. 16 + 40·(panel area)/(frame area) + 56 or 16 + 56."""
    size = (128, 200)
    tr = Tracker(TrackerParams(**kw))
    if learn:
        assert tr.track(_frame_disc(60.3, 70.6, size=size)).valid
        r = np.sqrt(tr.marker_area_px / np.pi)
    n = _side(r)
    removed = tr.track(_panel(n - 1, size))
    assert not removed.valid and removed.threshold == 16.0 + 56
    kept = tr.track(_panel(n, size))
    assert not kept.valid and kept.threshold == pytest.approx(16.0 + 40.0 * n * n / (size[0] * size[1]) + 56,
                                                             abs=1e-9)


# ----------------------------------------------------------------------------- the background floor
def _skirted(bg_left, bg_right, marker=True):
    """A 64×96 frame: background ``bg_left`` left of column 40, ``bg_right`` from there; a 6×6 core at 200
    (columns 62..67, rows 30..35) with a one-column skirt at 90 (column 68, below the threshold of 100)."""
    frame = np.full((64, 96), bg_left, np.uint8)
    frame[:, 40:] = bg_right
    if marker:
        frame[30:36, 62:68] = 200
        frame[30:36, 68] = 90
    return frame


def _centroid(frame, bg_est, x0=0, y0=0):
    """Grey centroid with the automatic floor f = rint((bg_est + T)/2), over the blob's box padded by 2."""
    f = np.rint(0.5 * (bg_est + T))
    w = np.clip(frame[28:38, 60:70].astype(float) - f, 0, None)
    yy, xx = np.mgrid[28:38, 60:70]
    return (w * xx).sum() / w.sum(), (w * yy).sum() / w.sum()


def _below_mean(region):
    return region[region <= T].mean()


def _estimates(frame):
    """The centroids with the full frame's estimate and with that of the window around the former."""
    c_full = _centroid(frame, _below_mean(frame))
    uc, vc = int(c_full[0] + 0.5), int(c_full[1] + 0.5)
    return c_full, _centroid(frame, _below_mean(frame[vc - 16:vc + 17, uc - 16:uc + 17]))


@pytest.mark.parametrize("backend", ["compiled", "opencv"])
def test_the_automatic_floor_uses_the_full_frame_estimate_refreshed_every_32_frames(backend):
    """Non-local modes: the background estimate (mean of the below-threshold pixels) comes from each
    full-frame search and, in window searches, is refreshed from the window every 32 frames.  A frame
    darker on its left makes the full-frame and the window estimates differ; the skirt makes the centroid
    show which one the floor used."""
    frame = _skirted(0, 60)
    c_full, c_window = _estimates(frame)
    assert abs(c_full[0] - c_window[0]) > 0.01
    tr = _fixed(backend=backend)
    for k in range(1, 35):
        res = tr.track(frame)
        assert res.valid and res.search == ("full" if k == 1 else "roi")
        want = c_full if k <= 32 else c_window
        assert np.allclose(res.uv_px, want, rtol=0, atol=1e-9), k


@pytest.mark.parametrize("backend", ["compiled", "opencv"])
def test_a_full_frame_search_without_a_blob_refreshes_the_estimate(backend):
    """A missed frame searched in full (no blob: no estimate made) replaces the stored estimate by "none",
    so that the next window search estimates its own background instead of using the old frame's."""
    tr = _fixed(backend=backend)
    first = _skirted(0, 60)
    c_full, c_window = _estimates(first)
    assert np.allclose(tr.track(first).uv_px, c_full, rtol=0, atol=1e-9)
    miss = tr.track(_skirted(10, 10, marker=False))
    assert miss.reason == "no blob above the threshold" and miss.search == "full"
    res = tr.track(first)
    assert res.search == "roi" and np.allclose(res.uv_px, c_window, rtol=0, atol=1e-9)


# ----------------------------------------------------------------------------- the backend option
def test_the_backend_option_selects_the_implementation(monkeypatch):
    """backend="opencv" runs the OpenCV implementation, the default the compiled kernel (without this, the
    backend-agreement tests of test_kernels.py could compare the kernel with itself)."""
    calls = []

    def spy(name, fn):
        def wrapped(*a):
            calls.append(name)
            return fn(*a)
        return wrapped
    monkeypatch.setattr(tracker_module, "track_region", spy("compiled", tracker_module.track_region))
    monkeypatch.setattr(tracker_module, "_track_region_opencv", spy("opencv", tracker_module._track_region_opencv))
    for backend in ("compiled", "opencv"):
        calls.clear()
        assert Tracker(TrackerParams(backend=backend)).track(_frame_disc(30.3, 20.8)).valid
        assert calls == [backend]


@pytest.mark.parametrize("backend", ["compiled", "opencv"])
def test_a_frame_with_more_than_65535_specks(backend):
    """Salt noise on a large frame: 66 161 one-pixel specks (a grid of every other pixel, cleared around the
    marker) and the marker.  Both backends find the marker (the OpenCV backend's 16-bit labels made OpenCV
    raise "Total number of labels overflowed label type" here: it now labels in 32 bits)."""
    H, W = 512, 520
    frame = np.full((H, W), 16, np.uint8)
    frame[::2, ::2] = 255
    frame[240:280, 240:280] = 16
    frame = np.maximum(frame, _frame_disc(260.3, 259.6, size=(H, W)))
    res = Tracker(TrackerParams(backend=backend)).track(frame)
    assert res.valid and np.hypot(*(res.uv_px - (260.3, 259.6))) < 0.05


def test_the_local_mode_floor_is_local_offset():
    """Local mode: the weights are max(I − B − local_offset, 0) on the background-subtracted image (B = 20
    here, a flat frame): the skirt (90 − 20 = 70 > 56) is part of the blob and weighs 70 − 56 = 14; an
    automatic floor ((background estimate ≈ 0 + 56)/2) would give it 42."""
    frame = _skirted(20, 20)
    res = Tracker().track(frame)
    w = np.clip(frame[28:38, 60:71].astype(float) - 20 - 56, 0, None)
    yy, xx = np.mgrid[28:38, 60:71]
    assert res.valid and np.allclose(res.uv_px, ((w * xx).sum() / w.sum(), (w * yy).sum() / w.sum()),
                                     rtol=0, atol=1e-9)


def test_the_reference_area_follows_the_marker_by_a_moving_average():
    """A_ref: the first valid area, then A_ref ← 0.9·A_ref + 0.1·A; a given radius r starts it at π r²
    (even below 1 px²)."""
    tr = _fixed()
    assert tr.track(_square(32.5, 32.5)).valid and tr.marker_area_px == 36.0
    assert tr.track(_rects((30, 30, 6, 7))).valid and tr.marker_area_px == pytest.approx(0.9 * 36 + 0.1 * 42)
    tr = _fixed(marker_radius_px=0.5, area_ratio=100.0)
    assert tr.marker_area_px == pytest.approx(np.pi / 4)
    assert tr.track(_square(32.5, 32.5)).valid and tr.marker_area_px == pytest.approx(0.9 * np.pi / 4 + 3.6)
