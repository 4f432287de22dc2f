"""Tracker: per-frame validity, ROI following and re-acquisition, options."""

from __future__ import annotations

import numpy as np
import pytest

from camera import Renderer, RenderStyle, Tracker, TrackerParams, TrackResult
from vsbase.errors import ParameterError
from vsbase.measurement import Measurement

R_PX = 4.5


def _frame(centres_px, radius_px=R_PX, size=(128, 128), **style):
    """A frame with discs at ``centres_px`` [px] (image-space rendering)."""
    from camera import PinholeCamera
    cam = PinholeCamera(fx=100.0, fy=100.0, cx=0.0, cy=0.0, width=size[0], height=size[1])
    ren = Renderer(cam, RenderStyle(**style))
    frame = ren.render_px(None, 0.0).copy()
    for c in centres_px:
        disc = ren.render_px(np.array([c]), radius_px)
        frame = np.maximum(frame, disc)
    return frame


def test_valid_frame():
    res = Tracker().track(_frame([(40.3, 70.8)]))
    assert isinstance(res, TrackResult)
    assert res.valid and res.reason == ""
    assert np.linalg.norm(res.uv_px - (40.3, 70.8)) < 0.05
    assert 55 <= res.area_px <= 75                               # ~ pi r^2 = 64 px
    m = res.to_measurement(1.25)
    assert isinstance(m, Measurement) and m.valid and m.t_capture_s == 1.25


@pytest.mark.parametrize("frame_fn, reason", [
    (lambda: _frame([]), "no blob"),
    (lambda: _frame([(30.0, 30.0), (90.0, 80.0)]), "several candidates"),
    (lambda: _frame([(60.0, 60.0)], radius_px=2.0), "blob too small"),
    (lambda: _frame([(60.0, 60.0)], radius_px=30.0), "blob too large"),
    (lambda: _frame([(1.0, 60.0)]), "blob touches the image border"),
])
def test_invalid_frames_are_reported_never_filled_in(frame_fn, reason):
    tr = Tracker(TrackerParams(min_area_px=20.0, max_area_px=1000.0))
    ok = tr.track(_frame([(60.0, 60.0)]))
    assert ok.valid
    res = tr.track(frame_fn())
    assert not res.valid
    assert res.reason.startswith(reason), res.reason
    assert np.isnan(res.uv_px).all()                             # not the previous position
    assert tr.last_uv_px is None                                 # lost: the next search is full-frame


def test_roi_follows_a_moving_marker():
    tr = Tracker(TrackerParams(roi_half_px=12))
    searches, errs = [], []
    for k in range(60):
        c = (20.0 + 1.37 * k, 30.0 + 0.9 * k + 5.0 * np.sin(0.3 * k))   # up to ~2.4 px per frame
        res = tr.track(_frame([c]))
        assert res.valid, res.reason
        searches.append(res.search)
        errs.append(np.linalg.norm(res.uv_px - c))
    assert searches[0] == "full" and all(s == "roi" for s in searches[1:])
    assert max(errs) < 0.05


def test_roi_excludes_a_distractor_outside_it():
    tr = Tracker(TrackerParams(roi_half_px=12))
    assert tr.track(_frame([(30.0, 30.0)])).valid
    res = tr.track(_frame([(31.0, 30.5), (100.0, 100.0)]))    # a second bright blob far away
    assert res.valid and res.search == "roi"
    assert np.linalg.norm(res.uv_px - (31.0, 30.5)) < 0.05


def test_reacquisition_after_a_jump_and_after_loss():
    tr = Tracker(TrackerParams(roi_half_px=10))
    assert tr.track(_frame([(30.0, 30.0)])).valid
    res = tr.track(_frame([(100.2, 90.7)]))                    # jumped out of the ROI
    assert res.valid and res.search == "full"
    assert np.linalg.norm(res.uv_px - (100.2, 90.7)) < 0.05
    lost = tr.track(_frame([]))                                # occluded
    assert not lost.valid and lost.reason.startswith("no blob")
    back = tr.track(_frame([(50.6, 20.1)]))
    assert back.valid and back.search == "full"
    assert np.linalg.norm(back.uv_px - (50.6, 20.1)) < 0.05
    nxt = tr.track(_frame([(51.0, 21.0)]))
    assert nxt.valid and nxt.search == "roi"


def test_blob_cut_by_the_roi_is_searched_in_full():
    tr = Tracker(TrackerParams(roi_half_px=6))
    assert tr.track(_frame([(60.0, 60.0)])).valid
    res = tr.track(_frame([(65.5, 60.0)]))                     # disc crosses the ROI border
    assert res.valid and res.search == "full"
    assert np.linalg.norm(res.uv_px - (65.5, 60.0)) < 0.05


def test_specks_are_ignored_but_counted():
    frame = _frame([(60.0, 60.0)])
    frame[10, 10] = 255
    frame[100, 20] = 255
    res = Tracker().track(frame)
    assert res.valid
    empty = _frame([])
    empty[10, 10] = 255
    res = Tracker().track(empty)
    assert not res.valid and "1 specks" in res.reason
    strict = Tracker(TrackerParams(speck_area_px=0)).track(frame)
    assert not strict.valid and strict.reason.startswith("several candidates")


def test_border_blob_allowed_when_asked():
    res = Tracker(TrackerParams(reject_border=False)).track(_frame([(1.0, 60.0)]))
    assert res.valid


def test_fixed_weight_floor_and_reset():
    tr = Tracker(TrackerParams(weight_floor=16.0))
    res = tr.track(_frame([(60.25, 61.75)]))
    assert res.valid and np.linalg.norm(res.uv_px - (60.25, 61.75)) < 0.05
    tr.reset()
    assert tr.last_uv_px is None


def test_bad_input():
    with pytest.raises(ParameterError, match="frame"):
        Tracker().track(np.zeros((10, 10), np.float32))
    with pytest.raises(ParameterError, match="polarity"):
        TrackerParams(polarity="grey")
    with pytest.raises(ParameterError, match="max_area_px"):
        TrackerParams(min_area_px=10.0, max_area_px=5.0)
    with pytest.raises(ParameterError, match="threshold_mode"):
        TrackerParams(threshold_mode="adaptive")


def test_an_empty_frame_is_refused_with_its_shape():
    from vsbase.errors import ParameterError
    with pytest.raises(ParameterError, match=r"shape \(0, 0\)"):
        Tracker().track(np.zeros((0, 0), np.uint8))


def test_median_prefilter_sees_through_salt_and_pepper():
    # 5 % of the pixels at 0/255: the plain tracker finds "several candidates"; a 3×3 median recovers
    # the marker. Measured over 200 frames: 0.091 px RMS (the salt left inside the marker's window after
    # the median), against 0.011 px for the median on clean frames; bound 0.15 px over these 40
    from camera import PinholeCamera
    cam = PinholeCamera.looking_down((0.0, 0.0), height_m=0.5, scale_px_per_m=1800.0)
    rng = np.random.default_rng(1)
    r = Renderer(cam, RenderStyle(salt_pepper=0.05))
    r.reset(rng)
    plain, med = Tracker(), Tracker(TrackerParams(median_px=3))
    errs, plain_invalid = [], 0
    for _ in range(40):
        uv = 64.0 + rng.uniform(-20, 20, 2)
        frame = r.render_px(uv[None, :], 4.5)
        plain.reset()
        plain_invalid += not plain.track(frame).valid
        med.reset()
        res = med.track(frame)
        assert res.valid, res.reason
        errs.append(np.hypot(*(res.uv_px - uv)))
    assert plain_invalid > 20
    assert np.sqrt(np.mean(np.square(errs))) < 0.15
