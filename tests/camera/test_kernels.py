"""The compiled kernels against plain numpy/OpenCV oracles of the same arithmetic.

``track_region`` must give the verdicts of the tracker's OpenCV backend
(threshold, ``cv2.connectedComponentsWithStats``, ``cv2.moments`` on the
floored grey weights, the same ``select_blob``): same status, area, candidate
counts and areas, selection details (for random predictions, gates and
reference areas), and the
same centroid and background to 1e-9 px (both sum integer weights exactly; only
the order of floating-point additions may differ).  ``render_grey`` must match the
brute-force formula evaluated on every pixel (no pixel missed by its band
walk): at most one grey level apart (rounding of ties), and exactly equal on
all but a few pixels.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from camera.kernels import (
    CRIT_SIZE,
    INFO_SIZE,
    TRACK_STATUS,
    VALID,
    render_grey,
    subtract_plane_background,
    track_region,
)
from camera.tracker import _track_region_opencv


# ----------------------------------------------------------------------------- tracker
def _run(verdict, region, x0, y0, x1, y1, W, H, roi, T, *, speck=2, min_area=4.0, max_area=5000.0, pad=2,
         reject_border=True, grey=True, floor=None, pred=(np.nan, np.nan), gate=np.nan, aref=-1.0):
    setup = np.array([reject_border, pad, speck, grey], np.int64)
    crit = np.array([min_area, max_area, -1.0 if floor is None else floor, pred[0], pred[1], gate, aref, 1.4, 2.0,
                     0.3])
    assert crit.size == CRIT_SIZE
    cand = np.zeros(8, np.int64)
    info = np.zeros(INFO_SIZE)
    status, u, v, area, n_specks, n_cand, bg = verdict(region, x0, y0, x1, y1, W, H, roi, T, -1.0, setup, crit,
                                                       cand, info)
    return (TRACK_STATUS[status], u, v, area, n_specks, n_cand, bg, sorted(cand[:min(n_cand, 8)].tolist()),
            info.copy())


def _scene(rng, size=48):
    """A noisy frame with 0–3 discs of random size and a sprinkle of specks."""
    img = rng.normal(20.0, rng.uniform(0.0, 8.0), (size, size))
    yy, xx = np.mgrid[:size, :size]
    for _ in range(rng.integers(0, 4)):
        u, v, r = rng.uniform(-2, size + 2), rng.uniform(-2, size + 2), rng.uniform(0.5, 7.0)
        img += 220.0 * np.clip(r + 0.5 - np.hypot(xx - u, yy - v), 0.0, 1.0)
    flat = img.reshape(-1)
    flat[rng.integers(0, flat.size, rng.integers(0, 6))] = 255.0
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("grey", [True, False])
def test_track_region_matches_the_opencv_backend(grey):
    rng = np.random.default_rng(11)
    seen = set()
    for _ in range(600):
        frame = _scene(rng)
        H, W = frame.shape
        roi = bool(rng.integers(0, 2))
        if roi:
            x0, y0 = (int(c) for c in rng.integers(0, 20, 2))
            x1, y1 = x0 + int(rng.integers(8, 29)), y0 + int(rng.integers(8, 29))
        else:
            x0, y0, x1, y1 = 0, 0, W, H
        region = frame[y0:y1, x0:x1]
        kw = dict(grey=grey, floor=None if rng.random() < 0.7 else float(rng.integers(20, 120)),
                  speck=int(rng.integers(0, 4)), T=int(rng.integers(60, 200)))
        mode = rng.integers(0, 3)                    # acquisition, hard gate, hint
        if mode:
            kw["pred"] = tuple(rng.uniform(0, W, 2))
            kw["gate"] = float(rng.uniform(3, 30)) * (1 if mode == 1 else -1)
        if rng.random() < 0.5:
            kw["aref"] = float(rng.uniform(5, 150))
        want = _run(_track_region_opencv, region, x0, y0, x1, y1, W, H, roi, **kw)
        got = _run(track_region, region, x0, y0, x1, y1, W, H, roi, **kw)
        assert got[0] == want[0] and got[3:6] == want[3:6] and got[7] == want[7], (got, want)
        np.testing.assert_allclose(got[8], want[8], rtol=0, atol=1e-9)   # runner-up, chosen, costs
        if got[0] != "valid":                                           # never a position when invalid
            assert math.isnan(got[1]) and math.isnan(got[2]) and math.isnan(want[1]) and math.isnan(want[2])
        if got[0] == "valid":
            assert abs(got[1] - want[1]) <= 1e-9 and abs(got[2] - want[2]) <= 1e-9, (got, want)
            assert got[6] == pytest.approx(want[6], abs=1e-9)            # the background estimate
        seen.add(got[0])
    # the random scenes reach every verdict that does not need special settings
    assert {"valid", "no blob", "ambiguous", "blob too small", "blob touches the ROI border",
            "blob touches the image border", "no blob near the predicted position"} <= seen


def test_track_region_reports_the_background_it_estimated():
    frame = np.full((20, 20), 30, np.uint8)
    frame[8:12, 8:12] = 200
    setup, cand, info = np.array([1, 2, 2, 1], np.int64), np.empty(4, np.int64), np.empty(INFO_SIZE)
    crit = np.array([4.0, 5000.0, -1.0, np.nan, np.nan, np.nan, -1.0, 1.4, 2.0, 0.3])
    status, u, v, area, _, _, bg = track_region(frame, 0, 0, 20, 20, 20, 20, False, 128, -1.0, setup, crit, cand,
                                                info)
    assert (status, u, v, area, bg) == (VALID, 9.5, 9.5, 16, 30.0)
    # a given background is used and passed through
    assert track_region(frame, 0, 0, 20, 20, 20, 20, False, 128, 50.0, setup, crit, cand, info)[6] == 50.0


@pytest.mark.parametrize("verdict", [track_region, _track_region_opencv])
def test_the_background_floor_moves_an_asymmetric_blob(verdict):
    # issue 18: a symmetric disc hides a wrong floor (every floor gives its centre); an L-shaped blob of
    # two grey levels does not: with floor f the weights are (I − f) and the centroid is their mean.  A given
    # background (0 and 0.5 too: only a negative one means "estimate it") or a given floor (0 and 0.5 too:
    # only a negative one means "automatic") is used as it is; both backends
    frame = np.full((20, 20), 30, np.uint8)
    frame[8:12, 8:12] = 200
    frame[8:12, 12:14] = 150
    setup, cand, info = np.array([1, 0, 2, 1], np.int64), np.empty(4, np.int64), np.empty(INFO_SIZE)
    yy, xx = np.mgrid[:20, :20]
    for bg, floor in [(-1.0, -1.0), (0.0, -1.0), (0.5, -1.0), (30.0, -1.0), (70.0, -1.0), (-1.0, 0.0),
                      (-1.0, 0.5), (-1.0, 3.0)]:
        crit = np.array([4.0, 5000.0, floor, np.nan, np.nan, np.nan, -1.0, 3.0, 2.0, 0.3])
        out = verdict(frame, 0, 0, 20, 20, 20, 20, False, 128, bg, setup, crit, cand, info)
        f = round(0.5 * ((30.0 if bg < 0 else bg) + 128)) if floor < 0 else round(floor)
        w = np.clip(frame.astype(float) - f, 0, None) * (frame > 128)
        want = ((w * xx).sum() / w.sum(), (w * yy).sum() / w.sum())
        assert out[0] == VALID and out[1:3] == pytest.approx(want, abs=1e-12), (bg, floor)
        assert out[6] == (30.0 if bg < 0 and floor < 0 else bg)


@pytest.mark.parametrize("verdict", [track_region, _track_region_opencv])
def test_the_padded_box_reaches_the_regions_first_column_and_row(verdict):
    # a blob starting at column (row) 1 of the region: its box padded by 2 starts at 0, where a grey skirt
    # below the threshold (100 > floor 79) adds weight; numpy reference over that box
    for transpose in (False, True):
        frame = np.full((20, 20), 30, np.uint8)
        frame[8:12, 1:5] = 200
        frame[8:12, 0] = 100
        if transpose:
            frame = np.ascontiguousarray(frame.T)
        setup, cand, info = np.array([1, 2, 2, 1], np.int64), np.empty(4, np.int64), np.empty(INFO_SIZE)
        crit = np.array([4.0, 5000.0, -1.0, np.nan, np.nan, np.nan, -1.0, 3.0, 2.0, 0.3])
        out = verdict(frame, 3, 3, 23, 23, 64, 64, True, 128, -1.0, setup, crit, cand, info)
        f = round(0.5 * (frame[frame <= 128].mean() + 128))
        box = (slice(6, 14), slice(0, 7)) if not transpose else (slice(0, 7), slice(6, 14))
        yy, xx = np.mgrid[:20, :20]
        w = np.clip(frame[box].astype(float) - f, 0, None)
        want = ((w * xx[box]).sum() / w.sum() + 3, (w * yy[box]).sum() / w.sum() + 3)
        assert out[0] == VALID and out[1:3] == pytest.approx(want, abs=1e-12)


def test_plane_background_is_exact_on_a_plane_and_ignores_a_glint_on_a_side():
    yy, xx = np.mgrid[:33, :29]
    plane = 40.0 + 1.5 * xx + 0.75 * yy                        # a gradient of 1.5 and 0.75 levels/px
    img = np.rint(plane).astype(np.uint8)
    img[0, 3:6] = 255                                           # a glint on the top side
    img[14:19, 12:17] = np.rint(plane[14:19, 12:17] + 150).astype(np.uint8)
    out, scratch = np.empty_like(img), np.empty(40)
    b0 = subtract_plane_background(img, out, scratch)
    # the 3 glint pixels (replacing the side's low values) move the top side's median by up to 3
    # positions along its 1.5 levels/px slope; b0 is the mean of 4 medians (and rounding: 0.2)
    assert b0 == pytest.approx(40.0 + 1.5 * 14 + 0.75 * 16, abs=0.25 * 1.5 * 3 + 0.2)
    clean = np.rint(plane).astype(np.uint8)
    assert subtract_plane_background(clean, out, scratch) == pytest.approx(73.0, abs=1e-9)
    assert out.max() <= 1
    b0 = subtract_plane_background(img, out, scratch)
    inner = np.ones(img.shape, bool)
    inner[0] = False
    inner[14:19, 12:17] = False
    assert out[inner].max() <= 3                                # the plane removed (the glint's tilt: <= 3)
    assert np.all(np.abs(out[14:19, 12:17].astype(int) - 150) <= 3)  # likewise


# ----------------------------------------------------------------------------- renderer oracle
def _brute_force(H, W, background, segments, samples, marker):
    img = np.full((H, W), float(background))
    yy, xx = np.mgrid[:H, :W].astype(float)
    for ax, ay, bx, by, grey, w in segments:
        if not all(math.isfinite(c) for c in (ax, ay, bx, by)):
            continue
        dx, dy = bx - ax, by - ay
        L2 = dx * dx + dy * dy
        s = np.zeros_like(xx) if L2 == 0 else np.clip(((xx - ax) * dx + (yy - ay) * dy) * (1.0 / L2), 0, 1)
        c = np.clip(w + 0.5 - np.hypot(xx - ax - s * dx, yy - ay - s * dy), 0.0, 1.0)
        img = np.where(c > 0, np.floor(img + (grey - img) * c + 0.5), img)
    if len(samples):
        cov = np.mean([np.clip(r + 0.5 - np.hypot(xx - u, yy - v), 0, 1) for u, v, r in samples], axis=0)
        img = np.where(cov > 0, np.floor(img + (marker - img) * cov + 0.5), img)
    return img.astype(np.uint8)


def test_render_grey_matches_the_formula_on_every_pixel():
    rng = np.random.default_rng(3)
    H, W = 40, 56
    img = np.empty((H, W), np.uint8)
    differing = 0
    for _ in range(200):
        segs = [(*rng.uniform(-10, 66, 4), rng.uniform(0, 255), rng.choice([0.5, 1.0, 2.5]))
                for _ in range(rng.integers(0, 4))]
        if rng.random() < 0.2:                       # degenerate: a point, an axis-aligned line
            x, y = rng.uniform(0, 40, 2)
            segs.append((x, y, x, y, 90.0, 1.0))
            segs.append((x, y, x, y + 7.0, 90.0, 0.5))
        if rng.random() < 0.1:
            segs.append((math.nan, 1.0, 2.0, 3.0, 90.0, 1.0))
        u, v = rng.uniform(-5, 60, 2)
        samples = [(u + 0.3 * i, v - 0.2 * i, rng.uniform(0.3, 6.0)) for i in range(rng.integers(0, 4))]
        bg, marker = int(rng.integers(0, 256)), float(rng.integers(0, 256))
        render_grey(img, bg, np.array(segs, float).reshape(-1, 6), np.array(samples, float).reshape(-1, 3),
                    marker)
        want = _brute_force(H, W, bg, segs, samples, marker)
        diff = np.abs(img.astype(int) - want)
        assert diff.max() <= 1
        differing += int(np.count_nonzero(diff))
    assert differing <= 20          # ties of the rounding only


def test_render_plane_draws_what_render_grey_draws_of_the_projected_points():
    # the renderer's plane path projects inside the kernel (homography); its pixel path
    # (render_px, fed with PinholeCamera.project) must give the same frame and the same truth
    from camera import PinholeCamera, Renderer, RenderStyle
    cam = PinholeCamera.looking_down((0.01, -0.02), height_m=0.5, scale_px_per_m=1800.0, rotation_rad=0.3)
    style = RenderStyle(marker_radius_m=0.0025)
    ren = Renderer(cam, style)
    rng = np.random.default_rng(8)
    differing = 0
    for _ in range(100):
        P = rng.uniform(-0.02, 0.02, 2) + np.linspace(0.0, 1e-3, 3)[:, None] * rng.uniform(-1, 1, 2)
        L = rng.uniform(-0.05, 0.05, (6, 2, 2))
        target = rng.uniform(20, 100, 2)
        a = ren.render(P, links_W=L, target_px=target).copy()
        uv_a = ren.last_marker_uv_px.copy()
        b = ren.render_px(cam.project(P), style.marker_radius_m * cam.scale_px_per_m(P),
                          links_px=cam.project(L.reshape(-1, 2)).reshape(-1, 4), target_px=target)
        assert np.abs(a.astype(int) - b).max() <= 1
        differing += int(np.count_nonzero(a != b))
        np.testing.assert_allclose(uv_a, ren.last_marker_uv_px, rtol=0, atol=1e-9)
        np.testing.assert_allclose(uv_a, cam.project(P).mean(axis=0), rtol=0, atol=1e-9)
    assert differing <= 20          # projections may differ in the last bit: ties of the rounding only


def test_far_away_points_neither_overflow_nor_write_outside_the_frame():
    # a tilted camera maps points near its horizon to huge pixel coordinates; the kernels clamp
    # before their integer casts, and never write beyond the frame (a guard row/column shows it)
    buf = np.full((22, 34), 7, np.uint8)
    img = buf[1:-1, 1:-1]
    huge = 1e30
    segs = np.array([(-huge, 5.0, huge, 6.0, 200.0, 1.0), (3.0, -huge, 4.0, huge, 200.0, 1.0),
                     (10.0, 10.0, huge, huge, 200.0, 1.0), (31.7, 19.6, 31.9, 19.9, 200.0, 2.0)])
    samples = np.array([(huge, huge, 3.0), (31.8, 19.8, 4.0), (-huge, 2.0, 5.0), (26.7, 14.7, 4.0)])
    render_grey(img, 16, segs, samples, 240.0)
    assert (buf[0] == 7).all() and (buf[-1] == 7).all() and (buf[:, 0] == 7).all() and (buf[:, -1] == 7).all()
    assert img[5, 15] > 16 and img[15, 3] > 16 and img[19, 31] > 16      # the lines and the disc were drawn


@pytest.mark.parametrize("params", [{}, {"median_px": 3}, {"polarity": "dark", "threshold": 120},
                                    {"threshold_mode": "otsu"}, {"weighting": "binary"}])
def test_the_two_tracker_backends_agree_on_a_rendered_sequence(params):
    from camera import PinholeCamera, Renderer, RenderStyle, Tracker, TrackerParams
    cam = PinholeCamera.looking_down((0.0, 0.0), height_m=0.5, scale_px_per_m=1800.0)
    dark = params.get("polarity") == "dark"
    ren = Renderer(cam, RenderStyle(noise_sigma=3.0, background=220 if dark else 16, marker=20 if dark else 240,
                                    links=200 if dark else 48, target=200 if dark else 48))
    ren.reset(np.random.default_rng(1))
    a, b = Tracker(TrackerParams(**params)), Tracker(TrackerParams(backend="opencv", **params))
    rng = np.random.default_rng(2)
    p = np.zeros(2)
    searches = set()
    n_valid = 0
    for k in range(150):
        p = p + rng.normal(0.0, 1e-3, 2) if k % 40 else rng.uniform(-0.03, 0.03, 2)   # jumps: full searches
        frame = ren.render(p[None], links_W=np.array([[[-0.05, 0.03], p]]))
        ra, rb = a.track(frame), b.track(frame)
        assert (ra.valid, ra.reason, ra.area_px, ra.search, ra.threshold) == \
               (rb.valid, rb.reason, rb.area_px, rb.search, rb.threshold)
        np.testing.assert_allclose(ra.uv_px, rb.uv_px, rtol=0, atol=1e-9)
        n_valid += ra.valid
        searches.add(ra.search)
    # each of the 3 jumps costs coast_frames + 1 = 6 invalid frames (issue 12: a jump out of the gate is
    # not followed at once); the rest are valid
    assert n_valid >= 150 - 3 * 6 - 2 and searches == {"roi", "full"}


@pytest.mark.parametrize("backend", ["compiled", "opencv"])
def test_a_marker_near_the_top_edge(backend):
    # issue 18: just inside the top edge the centroid is exact; touching it the frame is invalid
    from camera import Tracker, TrackerParams
    yy, xx = np.mgrid[:64, :64]

    def disc(u, v):
        return np.clip(np.rint(16 + 224 * np.clip(4.5 + 0.5 - np.hypot(xx - u, yy - v), 0, 1)), 0, 255).astype(np.uint8)

    inside = Tracker(TrackerParams(backend=backend)).track(disc(30.3, 5.6))
    assert inside.valid and abs(inside.uv_px[0] - 30.3) < 0.05 and abs(inside.uv_px[1] - 5.6) < 0.05
    touching = Tracker(TrackerParams(backend=backend)).track(disc(30.3, 4.0))
    assert not touching.valid and touching.reason.startswith("blob touches the image border")
