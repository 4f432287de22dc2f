"""Renderer + tracker: sub-pixel accuracy, blur, clutter, polarity, threshold modes, noise."""

from __future__ import annotations

import numpy as np
import pytest

from camera import PinholeCamera, Renderer, RenderStyle, Tracker, TrackerParams
from vsbase.errors import ParameterError

H_PX_PER_M = 1800.0
CAM = PinholeCamera.looking_down((0.0, 0.0), height_m=0.5, scale_px_per_m=H_PX_PER_M)


def _errors(style: RenderStyle, params: TrackerParams | None = None, n: int = 300, seed: int = 0,
            **render_kw) -> np.ndarray:
    """Tracking errors [px] at ``n`` random sub-pixel positions (marker well inside the image)."""
    rng = np.random.default_rng(seed)
    ren = Renderer(CAM, style)
    ren.reset(np.random.default_rng(seed + 100))
    tr = Tracker(params)
    errs = []
    for _ in range(n):
        p = rng.uniform(-0.015, 0.015, 2)                       # ±27 px around the centre
        tr.reset()            # independent positions: each frame is an acquisition (a jump is not followed)
        res = tr.track(ren.render(p[None], **render_kw))
        assert res.valid, res.reason
        errs.append(res.uv_px - CAM.project(p))
    return np.array(errs)


def _rms(e: np.ndarray) -> float:
    """RMS of the 2-D error vector length [px]."""
    return float(np.sqrt(np.mean(np.sum(e ** 2, axis=1))))


@pytest.mark.parametrize("radius_px", [4.0, 4.5, 5.0])
def test_subpixel_accuracy_without_noise(radius_px):
    # Requirement: <= 0.05 px RMS.  Measured ~0.01 px: the analytic coverage ramp is
    # symmetric, the remaining error is the pixel sampling of the disc edge.
    e = _errors(RenderStyle(marker_radius_m=radius_px / H_PX_PER_M))
    assert _rms(e) <= 0.05
    assert np.abs(e).max() <= 0.05
    assert np.abs(e.mean(axis=0)).max() <= 0.005                # no systematic bias


@pytest.mark.parametrize("radius_px", [4.0, 4.5, 5.0])
def test_subpixel_accuracy_with_noise_sigma_2(radius_px):
    # Requirement: <= 0.2 px RMS with Gaussian noise sigma = 2 grey levels.  Expected
    # ~sigma * sqrt(sum (x - u)^2) / sum(w) ~ 0.01 px for the padded window; measured ~0.01.
    e = _errors(RenderStyle(marker_radius_m=radius_px / H_PX_PER_M, noise_sigma=2.0), seed=5)
    assert _rms(e) <= 0.2
    assert _rms(e) <= 0.05                                       # what it actually achieves


def test_grey_weighting_beats_the_binary_centroid():
    style = RenderStyle(marker_radius_m=4.5 / H_PX_PER_M)
    grey = _rms(_errors(style, n=150))
    binary = _rms(_errors(style, TrackerParams(weighting="binary"), n=150))
    assert grey < 0.5 * binary                                  # the 1-px quantisation a whole-pixel tracker would add


def test_motion_blur_centroid_is_the_mean_of_the_samples():
    ren = Renderer(CAM, RenderStyle(marker_radius_m=4.5 / H_PX_PER_M))
    tr = Tracker()
    rng = np.random.default_rng(7)
    for _ in range(50):
        p0 = rng.uniform(-0.01, 0.01, 2)
        v = rng.uniform(-1.0, 1.0, 2)                            # up to ~1.4 m/s
        P = p0 + np.linspace(0.0, 2e-3, 5)[:, None] * v          # 2 ms exposure, 5 samples
        frame = ren.render(P)
        tr.reset()                                               # independent positions
        res = tr.track(frame)
        assert res.valid, res.reason
        truth = CAM.project(P).mean(axis=0)
        np.testing.assert_allclose(ren.last_marker_uv_px, truth, atol=1e-12)
        # the blurred blob is a union of shifted discs; its coverage centroid is the mean
        assert np.linalg.norm(res.uv_px - truth) <= 0.05
        assert frame.max() <= 240 and frame.min() >= 16


def test_links_and_target_do_not_disturb_the_tracker():
    style = RenderStyle(marker_radius_m=4.5 / H_PX_PER_M)
    rng = np.random.default_rng(8)
    ren, tr = Renderer(CAM, style), Tracker()
    errs = []
    for _ in range(100):
        p = rng.uniform(-0.01, 0.01, 2)
        links = np.array([[[-0.03, -0.03], p], [p, [0.03, -0.02]], [[-0.03, 0.02], [0.03, 0.02]]])
        target = CAM.project(p + rng.uniform(-0.004, 0.004, 2))   # target a few px away
        frame = ren.render(p[None], links_W=links, target_px=target)
        assert (frame == style.links).any()                      # the links were drawn
        tr.reset()                                               # independent positions
        res = tr.track(frame)
        assert res.valid, res.reason
        errs.append(res.uv_px - CAM.project(p))
    assert _rms(np.array(errs)) <= 0.05


def test_dark_marker_on_bright_background():
    style = RenderStyle(marker_radius_m=4.5 / H_PX_PER_M, background=220, marker=20, links=200,
                        target=200, noise_sigma=2.0)
    e = _errors(style, TrackerParams(polarity="dark"), n=150)
    assert _rms(e) <= 0.05
    # the default (bright) tracker finds nothing brighter than the local background; with a fixed
    # threshold it sees the whole background as one huge blob
    ren = Renderer(CAM, style)
    res = Tracker().track(ren.render(np.zeros((1, 2))))
    assert not res.valid and res.reason.startswith("no blob")
    res = Tracker(TrackerParams(threshold_mode="fixed")).track(ren.render(np.zeros((1, 2))))
    assert not res.valid and res.reason.startswith(("blob too large", "blob touches"))


def test_otsu_threshold():
    style = RenderStyle(marker_radius_m=4.5 / H_PX_PER_M, background=60, marker=200, noise_sigma=2.0)
    e = _errors(style, TrackerParams(threshold_mode="otsu"), n=100)
    assert _rms(e) <= 0.05
    empty = Renderer(CAM, style)
    res = Tracker(TrackerParams(threshold_mode="otsu", otsu_min=100)).track(
        empty.render(np.zeros((1, 2)), draw_marker=False))
    assert not res.valid and res.reason.startswith("no blob")   # noise alone is not a marker


def test_bgr_output_tracks_like_grey():
    p = np.array([[0.0031, -0.0047]])
    grey = Renderer(CAM, RenderStyle()).render(p).copy()
    bgr = Renderer(CAM, RenderStyle(color="bgr")).render(p)
    assert bgr.shape == grey.shape + (3,) and bgr.dtype == np.uint8
    np.testing.assert_array_equal(bgr[:, :, 1], grey)
    a, b = Tracker().track(grey), Tracker().track(bgr)
    np.testing.assert_allclose(a.uv_px, b.uv_px, atol=1e-12)


def test_noise_is_seeded_and_buffers_are_reused():
    def frames(seed):
        ren = Renderer(CAM, RenderStyle(noise_sigma=2.0))
        ren.reset(np.random.default_rng(seed))
        return [ren.render(np.zeros((1, 2))).copy() for _ in range(3)], ren

    a, ren = frames(1)
    b, _ = frames(1)
    c, _ = frames(2)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[0], c[0])
    assert not np.array_equal(a[0], a[1])                       # fresh noise every frame
    # the noise has the requested sigma on the flat background
    bg = a[0][:20, :20].astype(float)
    assert 1.7 <= bg.std() <= 2.3 and abs(bg.mean() - 16.0) < 0.5
    assert ren.render(np.zeros((1, 2))) is ren.render(np.zeros((1, 2)))   # one buffer, no allocation


def test_salt_and_pepper_specks_are_ignored():
    style = RenderStyle(marker_radius_m=4.5 / H_PX_PER_M, salt_pepper=0.002)
    e = _errors(style, n=100)
    # salt pixels inside the padded window can add weight: allow 0.2 px
    assert _rms(e) <= 0.2


def test_marker_behind_the_camera_is_not_drawn():
    ren = Renderer(CAM, RenderStyle())
    frame = ren.render(np.zeros((1, 2)))
    assert frame.max() == 240
    cam_up = PinholeCamera.from_pose(np.eye(3), (0.0, 0.0, -0.5), fx=900.0, fy=900.0, cx=63.5, cy=63.5)
    ren_up = Renderer(cam_up, RenderStyle())
    frame = ren_up.render(np.zeros((1, 2)))                     # the plane is behind this camera
    assert frame.max() == 16
    assert np.isnan(ren_up.last_marker_uv_px).all()


def test_render_rejects_bad_input():
    ren = Renderer(CAM)
    with pytest.raises(ParameterError, match="p_WE_samples"):
        ren.render(np.zeros((2, 3)))
    with pytest.raises(ParameterError, match="links_W"):
        ren.render(np.zeros((1, 2)), links_W=np.zeros((2, 2)))
    with pytest.raises(ParameterError, match="noise_sigma"):
        RenderStyle(noise_sigma=-1.0)
    with pytest.raises(ParameterError, match="marker"):
        RenderStyle(marker=300)


def test_render_refuses_points_of_the_wrong_shape_by_name():
    from vsbase.errors import ParameterError
    cam = PinholeCamera.looking_down((0.0, 0.0), height_m=0.5, scale_px_per_m=1800.0)
    r = Renderer(cam)
    with pytest.raises(ParameterError, match=r"uv_samples_px with shape \(3,\)"):
        r.render_px(np.zeros(3), 3.0)
    with pytest.raises(ParameterError, match=r"target_px = \(1, 2, 3\)"):
        r.render_px(np.full((1, 2), 60.0), 3.0, target_px=(1, 2, 3))
    with pytest.raises(ParameterError, match=r"det R = -1"):
        PinholeCamera.from_pose(np.diag([1.0, 1.0, -1.0]), (0.0, 0.0, 1.0))
