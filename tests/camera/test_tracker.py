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


@pytest.mark.parametrize("frame_fn, reason, mode", [
    (lambda: _frame([]), "no blob", "local"),
    # issue 12: two blobs far from the prediction are no jump target (this used to be "several candidates")
    (lambda: _frame([(30.0, 30.0), (90.0, 80.0)]), "no blob near the predicted position", "local"),
    (lambda: _frame([(60.0, 60.0)], radius_px=1.5), "blob too small", "local"),
    # (the local background takes a large disc for background: a fixed threshold sees it whole)
    (lambda: _frame([(60.0, 60.0)], radius_px=30.0), "blob too large", "fixed"),
    (lambda: _frame([(55.5, 60.0), (64.5, 60.0)]), "blob not disc-shaped", "local"),     # two discs touching
])
def test_invalid_frames_are_reported_never_filled_in(frame_fn, reason, mode):
    tr = Tracker(TrackerParams(min_area_px=20.0, max_area_px=1000.0, area_ratio=10.0, threshold_mode=mode))
    ok = tr.track(_frame([(60.0, 60.0)]))
    assert ok.valid
    for k in range(tr.params.coast_frames + 1):
        res = tr.track(frame_fn())
        assert not res.valid
        assert res.reason.startswith(reason), res.reason
        assert np.isnan(res.uv_px).all()                         # not the previous position
        # the prediction coasts for coast_frames frames, then the track is dropped
        assert (tr.last_uv_px is None) == (k == tr.params.coast_frames)


def test_a_marker_touching_the_image_border_is_invalid_also_at_acquisition():
    res = Tracker().track(_frame([(1.0, 60.0), (80.0, 80.0)], radius_px=R_PX))
    assert res.valid and np.linalg.norm(res.uv_px - (80.0, 80.0)) < 0.05   # a whole disc beats a cut one
    tr = Tracker(TrackerParams(marker_radius_px=R_PX))
    res = tr.track(_frame([(1.0, 60.0)]))
    assert not res.valid and res.reason.startswith("blob touches the image border"), res.reason
    res = tr.track(_frame([(1.0, 60.0), (90.0, 20.0)], radius_px=1.0))   # a glint elsewhere does not take over
    assert not res.valid


def test_two_equally_plausible_blobs_at_acquisition_are_ambiguous_with_both_positions():
    res = Tracker().track(_frame([(30.0, 30.0), (90.0, 80.0)]))
    assert not res.valid and res.reason.startswith("ambiguous")
    assert "(30.0, 30.0)" in res.reason and "(90.0, 80.0)" in res.reason
    tr = Tracker(TrackerParams(init_px=(88.0, 79.0)))              # the user names the start
    res = tr.track(_frame([(30.0, 30.0), (90.0, 80.0)]))
    assert res.valid and np.linalg.norm(res.uv_px - (90.0, 80.0)) < 0.05
    res = tr.track(_frame([(30.5, 30.0), (90.5, 80.0)]))           # then the track follows that one
    assert res.valid and np.linalg.norm(res.uv_px - (90.5, 80.0)) < 0.05


def test_a_glint_never_invalidates_the_marker_and_is_never_chosen():
    frame = _frame([(40.3, 70.8)])
    frame[10:13, 100:103] = 255                                    # a 3×3 glint
    tr = Tracker()
    for _ in range(3):
        res = tr.track(frame)
        assert res.valid and np.linalg.norm(res.uv_px - (40.3, 70.8)) < 0.05
    lost = _frame([])
    lost[10:13, 100:103] = 255                                     # the marker gone: the glint is not it
    for _ in range(10):
        assert not tr.track(lost).valid


def test_roi_extent_and_the_reported_threshold():
    # issue 18: the search window is (2h + 1)² around the prediction, h = max(roi_half_px, 3 r): a marker
    # whose blob reaches the window's edge is searched in full, one just inside is found in the window
    tr = Tracker(TrackerParams(roi_half_px=16, threshold_mode="fixed", threshold=100))
    first = tr.track(_frame([(60.0, 60.0)]))
    assert first.valid and first.threshold == 100.0                # fixed mode reports its threshold
    assert Tracker(TrackerParams(threshold_mode="fixed", threshold=100, polarity="dark")).track(
        255 - _frame([(60.0, 60.0)])).threshold == 100.0
    # the window of the prediction 60 ± 16 ends at column 76
    # (threshold 100 on 16 + 224·c: c > 0.375, i.e. pixels closer than r + ½ − 0.375 to the centre)
    inside = tr.track(_frame([(72.0, 60.0)]))
    assert inside.valid and inside.search == "full"                # touches the window's edge column 76
    tr2 = Tracker(TrackerParams(roi_half_px=16, threshold_mode="fixed", threshold=100))
    assert tr2.track(_frame([(60.0, 60.0)])).valid
    res = tr2.track(_frame([(71.0, 60.0)]))                        # reaches column 75: inside
    assert res.valid and res.search == "roi"
    # local mode reports the background level at the blob plus the offset
    res = Tracker().track(_frame([(60.0, 60.0)]))
    assert res.threshold == 16.0 + TrackerParams().local_offset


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
    # issue 12 changed this: a jump out of the gate is not followed at once (it could be another blob);
    # the prediction coasts for coast_frames frames, then the frame is searched afresh
    tr = Tracker(TrackerParams(roi_half_px=10, coast_frames=3))
    assert tr.track(_frame([(30.0, 30.0)])).valid
    for _ in range(3 + 1):
        res = tr.track(_frame([(100.2, 90.7)]))                 # jumped out of the gate
        assert not res.valid and res.reason.startswith("no blob near the predicted position")
    res = tr.track(_frame([(100.2, 90.7)]))
    assert res.valid and res.search == "full"
    assert np.linalg.norm(res.uv_px - (100.2, 90.7)) < 0.05
    for _ in range(3 + 1):
        lost = tr.track(_frame([]))                            # occluded
        assert not lost.valid and lost.reason.startswith("no blob")
    back = tr.track(_frame([(50.6, 20.1)]))
    assert back.valid and back.search == "full"
    assert np.linalg.norm(back.uv_px - (50.6, 20.1)) < 0.05
    nxt = tr.track(_frame([(51.0, 21.0)]))
    assert nxt.valid and nxt.search == "roi"


def test_blob_cut_by_the_roi_is_searched_in_full():
    tr = Tracker(TrackerParams(roi_half_px=6))                   # the window grows to 3 r = 14 px
    assert tr.track(_frame([(60.0, 60.0)])).valid
    res = tr.track(_frame([(71.5, 60.0)]))                     # disc crosses the window's border
    assert res.valid and res.search == "full"
    assert np.linalg.norm(res.uv_px - (71.5, 60.0)) < 0.05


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
    # issue 12: with no specks ignored the single pixels are candidates, but too small to be the marker
    strict = Tracker(TrackerParams(speck_area_px=0)).track(frame)
    assert strict.valid and np.linalg.norm(strict.uv_px - (60.0, 60.0)) < 0.05
    assert Tracker(TrackerParams(speck_area_px=0)).track(empty).reason.startswith("blob too small")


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
    # 5 % of the pixels at 0/255: the plain tracker still selects the marker (issue 12; it used to find
    # "several candidates") but salt stuck to it biases it (measured 0.146 px RMS, 0.32 px max over these
    # 40); a 3×3 median removes most: measured 0.091 px RMS over 200 frames (the salt left inside the
    # marker's window after the median), against 0.011 px for the median on clean frames; bound 0.15 px
    from camera import PinholeCamera
    cam = PinholeCamera.looking_down((0.0, 0.0), height_m=0.5, scale_px_per_m=1800.0)
    rng = np.random.default_rng(1)
    r = Renderer(cam, RenderStyle(salt_pepper=0.05))
    r.reset(rng)
    plain, med = Tracker(), Tracker(TrackerParams(median_px=3))
    errs, plain_errs = [], []
    for _ in range(40):
        uv = 64.0 + rng.uniform(-20, 20, 2)
        frame = r.render_px(uv[None, :], 4.5)
        plain.reset()
        a = plain.track(frame)
        assert a.valid, a.reason
        plain_errs.append(np.hypot(*(a.uv_px - uv)))
        med.reset()
        res = med.track(frame)
        assert res.valid, res.reason
        errs.append(np.hypot(*(res.uv_px - uv)))
    assert np.sqrt(np.mean(np.square(errs))) < 0.15
    assert np.sqrt(np.mean(np.square(errs))) < np.sqrt(np.mean(np.square(plain_errs)))


@pytest.mark.parametrize("backend", ["compiled", "opencv"])
def test_a_size_refusal_names_the_limit_that_refused_the_blob(backend):
    # the learnt area (≈ 64 px) × area_ratio refuses a disc that has grown to r = 7 px (≈ 154 px), far below
    # max_area_px: the reason names area_ratio and the band it applied, not max_area_px
    tr = Tracker(TrackerParams(backend=backend))
    assert tr.track(_frame([(60.0, 60.0)])).valid
    aref = tr.marker_area_px
    big = tr.track(_frame([(60.0, 60.0)], radius_px=7.0))
    assert not big.valid and big.reason.startswith("blob too large"), big.reason
    assert f"area_ratio × expected area = 2 × {aref:.1f} = {2 * aref:.1f} px" in big.reason
    assert "max_area_px" not in big.reason
    # the small side: a given marker radius of 7 px refuses the 4.5 px disc by the band, not by min_area_px
    tr = Tracker(TrackerParams(backend=backend, marker_radius_px=7.0))
    small = tr.track(_frame([(60.0, 60.0)]))
    assert small.reason.startswith("blob too small") and "expected area / area_ratio" in small.reason
    assert "min_area_px" not in small.reason
    # the fixed limit, when it is the one that fired, is still named (with the expected area beside it)
    tr = Tracker(TrackerParams(backend=backend, threshold_mode="fixed", max_area_px=1000.0, area_ratio=100.0))
    assert tr.track(_frame([(60.0, 60.0)])).valid
    huge = tr.track(_frame([(60.0, 60.0)], radius_px=30.0))
    assert huge.reason.startswith("blob too large") and "max_area_px = 1000, expected ≈" in huge.reason
    assert "area_ratio" not in huge.reason


def test_what_the_readme_says_of_bright_blobs_at_acquisition_and_after_an_occlusion():
    """README ("What it cannot know on its own"): a static square larger than the marker is acquired
    instead of it without a size; ``marker_radius_px`` or ``init_px`` puts the track on the marker; small
    glints are ignored; after an occlusion a marker-sized blob is re-acquired and kept."""
    from tests.camera import footage as fg

    rng = np.random.default_rng(3)
    truth = fg.path(60)

    def frames(square_px, hide=()):
        out = []
        for k, (u, v) in enumerate(truth):
            img = fg.frame(fg.flat(), [] if k in hide else [(u, v, fg.R_PX)], rng=rng)
            img[6:6 + square_px, 6:6 + square_px] = 250
            out.append(img)
        return out

    def errors(params, fr):
        tr = Tracker(params)
        res = [tr.track(f) for f in fr]
        return np.array([np.hypot(*(r.uv_px - t)) if r.valid else np.nan for r, t in zip(res, truth)])

    big = frames(12)
    assert np.all(errors(TrackerParams(), big) > 20)                          # the square, every frame
    assert np.all(errors(TrackerParams(marker_radius_px=fg.R_PX), big) < 0.3)  # the marker
    assert np.all(errors(TrackerParams(init_px=tuple(truth[0])), big) < 0.3)
    assert np.all(errors(TrackerParams(), frames(5)) < 0.3)                    # a small glint: ignored
    # the marker hidden for longer than coast_frames: the marker-sized square (10×10 px) takes over for good
    e = errors(TrackerParams(marker_radius_px=fg.R_PX), frames(10, hide=range(20, 30)))
    assert np.all(e[:20] < 0.3) and np.all(e[30:] > 20)


# ----------------------------------------------------------------------------- issue 18: mutation-testing gaps
def _rects(*rects, size=(64, 64), bg=20, level=200):
    """A (H, W) = ``size`` frame of ``bg`` with the rectangles ``(x0, y0, w, h)`` at ``level``: in fixed mode
    (threshold 100) every blob's area is its pixel count and its grey centroid its geometric centre."""
    frame = np.full(size, bg, np.uint8)
    for x0, y0, w, h in rects:
        frame[y0:y0 + h, x0:x0 + w] = level
    return frame


def _fixed(**kw):
    return Tracker(TrackerParams(threshold_mode="fixed", threshold=100, **kw))


# (tracker settings, the 6×6 square learnt first (or None), the refused rectangle, the exact reason)
SIZE_REASONS = [
    # no reference area: only the fixed limit, no "expected"
    (dict(max_area_px=50.0), None, (28, 28, 8, 8), "blob too large (64 px > max_area_px = 50)"),
    (dict(min_area_px=20.0), None, (30, 30, 4, 4), "blob too small (16 px < min_area_px = 20)"),
    # both limits broken: both named (learnt reference 36 px)
    (dict(max_area_px=60.0, area_ratio=1.5), True, (28, 28, 8, 8),
     "blob too large (64 px > max_area_px = 60 and > area_ratio × expected area = 1.5 × 36.0 = 54.0 px)"),
    (dict(min_area_px=20.0, area_ratio=1.5), True, (30, 30, 4, 4),
     "blob too small (16 px < min_area_px = 20 and < expected area / area_ratio = 36.0 / 1.5 = 24.0 px)"),
    # on a limit is not beyond it: the area equal to max_area_px / min_area_px / the band is not named
    (dict(max_area_px=64.0, area_ratio=1.5), True, (28, 28, 8, 8),
     "blob too large (64 px > area_ratio × expected area = 1.5 × 36.0 = 54.0 px)"),
    (dict(max_area_px=70.0), True, (28, 28, 8, 9), "blob too large (72 px > max_area_px = 70, expected ≈ 36 px)"),
    (dict(min_area_px=16.0, area_ratio=1.5), True, (30, 30, 4, 4),
     "blob too small (16 px < expected area / area_ratio = 36.0 / 1.5 = 24.0 px)"),
    (dict(min_area_px=20.0), True, (31, 30, 3, 6), "blob too small (18 px < min_area_px = 20, expected ≈ 36 px)"),
    # a given radius of 0.5 px: a reference area below 1 px² (π/4) still counts
    (dict(marker_radius_px=0.5, area_ratio=100.0), None, (27, 27, 10, 10),
     "blob too large (100 px > area_ratio × expected area = 100 × 0.8 = 78.5 px)"),
    (dict(marker_radius_px=0.5, area_ratio=100.0, max_area_px=20.0), None, (30, 30, 5, 5),
     "blob too large (25 px > max_area_px = 20, expected ≈ 1 px)"),
]


@pytest.mark.parametrize("backend", ["compiled", "opencv"])
@pytest.mark.parametrize("kw, learn, rect, reason", SIZE_REASONS, ids=[f"case{i}" for i in range(len(SIZE_REASONS))])
def test_the_size_refusal_names_exactly_the_limits_that_fired(kw, learn, rect, reason, backend):
    """Issue 18: ``min_area_px``/``max_area_px`` and the band ``A_ref/area_ratio .. A_ref·area_ratio`` are
    named when (and only when) the blob is beyond them; "expected ≈ A_ref" when the band did not fire.  Exact
    areas from axis-aligned rectangles in fixed mode (a 6×6 square learnt first: A_ref = 36 px exactly)."""
    tr = _fixed(backend=backend, **kw)
    if learn:
        assert tr.track(_rects((29, 29, 6, 6))).valid and tr.marker_area_px == 36.0
    res = tr.track(_rects(rect))
    assert not res.valid and res.reason == reason
    assert res.area_px == rect[2] * rect[3]


@pytest.mark.parametrize("backend", ["compiled", "opencv"])
def test_the_other_reasons_name_the_right_numbers(backend):
    """Issue 18: the reasons quote the blob's binary centroid, the prediction and its gate, the compactness
    (against ``cv2.moments`` of the blob's mask) and the specks; asymmetric positions (u ≠ v) catch a swapped
    coordinate."""
    import cv2
    # a blob cut by the left image border: its binary centroid (2.5, 44.5)
    res = _fixed(backend=backend).track(_rects((0, 40, 6, 10)))
    assert res.reason == "blob touches the image border (partly out of view, at (2.5, 44.5) px)"
    # tracked at (22.5, 42.5), then only a blob far away
    tr = _fixed(backend=backend)
    assert np.allclose(tr.track(_rects((20, 40, 6, 6))).uv_px, (22.5, 42.5), rtol=0, atol=1e-12)
    res = tr.track(_rects((44, 10, 6, 6)))
    assert res.reason == "no blob near the predicted position (22.5, 42.5) px (gate 12 px; 1 blob(s) elsewhere)"
    # a 3×20 bar: compactness 2π(μ20 + μ02)/A
    frame = _rects((30, 20, 3, 20))
    m = cv2.moments((frame > 100).astype(np.uint8), binaryImage=True)
    c = 2 * np.pi * (m["mu20"] + m["mu02"]) / m["m00"] ** 2
    res = _fixed(backend=backend).track(frame)
    assert res.reason == f"blob not disc-shaped (60 px, compactness {c:.2f} > max_compactness = 1.4)"
    # a weight floor above every pixel (even above 255): no weights at all
    res = _fixed(backend=backend, weight_floor=300.0).track(_rects((30, 30, 6, 6)))
    assert not res.valid and res.reason == "no marker pixels above the weight floor"
    # no blob, one speck
    frame = _rects()
    frame[10, 50] = 255
    assert _fixed(backend=backend).track(frame).reason == "no blob above the threshold (1 specks of <= 2 px ignored)"


@pytest.mark.parametrize("backend", ["compiled", "opencv"])
def test_a_single_grey_level_of_weight_is_enough(backend):
    """The grey centroid needs a total weight > 0, not >= 1 level: a floor of 199 under a blob of 150s with
    one pixel at 200 leaves a weight of exactly 1 on that pixel, which is then the centroid."""
    frame = _rects((30, 30, 5, 5), level=150)
    frame[32, 33] = 200
    res = _fixed(backend=backend, weight_floor=199.0).track(frame)
    assert res.valid and tuple(res.uv_px) == (33.0, 32.0)


def test_to_measurement_carries_every_field():
    frame = _frame([])
    res = Tracker().track(frame)
    m = res.to_measurement(0.5, frame)
    assert (m.t_capture_s, m.valid, m.reason) == (0.5, False, res.reason) and res.reason.startswith("no blob")
    assert m.uv_px is res.uv_px and m.frame is frame
