"""CameraSensor: the Sensor protocol, ground-truth mode, fault injection, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from camera import CameraSensor, FrameFaults, PinholeCamera, RenderStyle
from vsbase.errors import ParameterError
from vsbase.measurement import Measurement
from vservo.contracts import Sensor  # tests may import vservo; the camera package does not

CAM = PinholeCamera.looking_down((0.0, 0.0), height_m=0.5, scale_px_per_m=1800.0, fps=250.0,
                                 exposure_s=2e-3, latency_s=4e-3)
STYLE = RenderStyle(marker_radius_m=4.5 / 1800.0)


def test_satisfies_the_sensor_protocol():
    s = CameraSensor(CAM, style=STYLE, blur_samples=3)
    assert isinstance(s, Sensor)
    assert s.frame_period_s == pytest.approx(1 / 250.0)
    assert (s.exposure_s, s.latency_s, s.blur_samples) == (2e-3, 4e-3, 3)
    s.reset(np.random.default_rng(0))
    m = s.capture(0.1, np.array([[0.001, 0.0], [0.0015, 0.0], [0.002, 0.0]]))
    assert isinstance(m, Measurement)
    assert m.t_capture_s == 0.1 and m.valid and m.reason == ""
    assert m.uv_px.shape == (2,)
    assert m.frame is not None and m.frame.shape == (128, 128) and m.frame.dtype == np.uint8
    np.testing.assert_allclose(m.uv_px, CAM.project(np.array([0.0015, 0.0])), atol=0.05)


def test_rendered_matches_ground_truth_mode():
    a = CameraSensor(CAM, style=STYLE)
    b = CameraSensor(CAM, style=STYLE, render=False)
    for s in (a, b):
        s.reset(np.random.default_rng(1))
    rng = np.random.default_rng(2)
    for k in range(50):
        p = rng.uniform(-0.02, 0.02, (1, 2))
        a.tracker.reset()     # independent positions: an acquisition each frame (a jump is not followed)
        ma, mb = a.capture(k * 4e-3, p), b.capture(k * 4e-3, p)
        assert ma.valid and mb.valid
        np.testing.assert_allclose(mb.uv_px, CAM.project(p[0]), atol=1e-12)   # exact projection
        assert np.linalg.norm(ma.uv_px - mb.uv_px) < 0.05
        assert mb.frame is None


@pytest.mark.parametrize("render", [True, False])
def test_out_of_view_is_invalid(render):
    s = CameraSensor(CAM, style=STYLE, render=render)
    s.reset(np.random.default_rng(0))
    m = s.capture(0.0, np.array([[0.2, 0.0]]))                  # 360 px right of the centre
    assert not m.valid and np.isnan(m.uv_px).all() and m.reason


@pytest.mark.parametrize("render", [True, False])
def test_occluded_frames_are_invalid_with_a_reason(render):
    faults = FrameFaults(occlusions_s=((0.02, 0.04), (0.1, 0.12)))
    s = CameraSensor(CAM, style=STYLE, render=render, faults=faults)
    s.reset(np.random.default_rng(0))
    t = np.arange(40) * s.frame_period_s
    ms = [s.capture(tk, np.array([[0.001 * np.sin(tk), 0.0]])) for tk in t]
    occluded = ((t >= 0.02) & (t < 0.04)) | ((t >= 0.1) & (t < 0.12))
    assert occluded.sum() == 10
    for m, occ in zip(ms, occluded):
        assert m.valid != occ
        if occ:
            assert np.isnan(m.uv_px).all()
            assert ("occluded" in m.reason) and (not render or m.reason.startswith("no blob"))
    # tracking resumes right after the occlusion
    assert ms[10].valid and ms[30].valid


def test_dropped_frames_are_seeded():
    s = CameraSensor(CAM, style=STYLE, faults=FrameFaults(drop_prob=0.3), render=False)

    def run(seed):
        s.reset(np.random.default_rng(seed))
        return np.array([s.capture(k * 4e-3, np.zeros((1, 2))).valid for k in range(400)])

    a, b, c = run(3), run(3), run(4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert 0.22 < 1 - a.mean() < 0.38                            # binomial(400, 0.3): ±4 sigma
    s.reset(np.random.default_rng(3))
    reasons = {s.capture(k * 4e-3, np.zeros((1, 2))).reason for k in range(50)}
    assert "dropped frame" in reasons


def test_noisy_runs_are_deterministic():
    s = CameraSensor(CAM, style=RenderStyle(marker_radius_m=4.5 / 1800.0, noise_sigma=2.0))

    def run(seed):
        s.reset(np.random.default_rng(seed))
        return np.array([s.capture(k * 4e-3, np.array([[0.001 * k, 0.0]])).uv_px for k in range(10)])

    np.testing.assert_array_equal(run(5), run(5))
    assert not np.array_equal(run(5), run(6))


def test_links_and_target_attributes_are_drawn():
    s = CameraSensor(CAM, style=STYLE)
    s.reset(np.random.default_rng(0))
    plain = s.capture(0.0, np.zeros((1, 2)))
    s.links_W = np.array([[[-0.02, -0.02], [0.0, 0.0]]])
    s.target_px = np.array([80.0, 40.0])
    busy = s.capture(4e-3, np.zeros((1, 2)))
    assert busy.valid and plain.valid
    assert (busy.frame != plain.frame).sum() > 20
    assert busy.frame[40, 80] == STYLE.target
    np.testing.assert_allclose(busy.uv_px, plain.uv_px, atol=0.02)


def test_salt_and_pepper_fault():
    s = CameraSensor(CAM, style=STYLE, faults=FrameFaults(salt_pepper=0.01))
    s.reset(np.random.default_rng(0))
    m = s.capture(0.0, np.zeros((1, 2)))
    n_salt = int((m.frame == 255).sum())
    assert 50 <= n_salt <= 120                                   # ~ 0.5 % of 16384 px
    # 0.5 % salt and pepper: isolated specks (≤ 2 px) are ignored, the marker is still found where it is
    assert m.valid, m.reason
    np.testing.assert_allclose(m.uv_px, s.last_true_uv_px, atol=0.25)


def test_bad_parameters():
    with pytest.raises(ParameterError, match="drop_prob"):
        FrameFaults(drop_prob=1.0)
    with pytest.raises(ParameterError, match="occlusions_s"):
        FrameFaults(occlusions_s=((0.2, 0.1),))
    with pytest.raises(ParameterError, match="blur_samples"):
        CameraSensor(CAM, blur_samples=0)
    with pytest.raises(ParameterError, match="camera"):
        CameraSensor("not a camera")
    s = CameraSensor(CAM)
    with pytest.raises(ParameterError, match="p_WE_samples"):
        s.capture(0.0, np.zeros((2, 3)))
    with pytest.raises(ParameterError, match="rng"):
        s.reset(42)


def test_the_truth_is_the_mean_of_the_sample_images_in_every_mode():
    # a tilted camera, where the image of the mean position is not the mean of the images
    import cv2
    R = cv2.Rodrigues(np.array([0.5, 0.2, 0.0]))[0] @ np.diag([1.0, -1.0, -1.0])
    cam = PinholeCamera.from_pose(R, (0.0, 0.0, 0.4), fx=900.0, fy=900.0, cx=64.0, cy=64.0, fps=250.0,
                                  exposure_s=2e-3)
    P = np.array([[-0.01, 0.0], [0.0, 0.004], [0.012, 0.008]])
    want = cam.project(P).mean(axis=0)
    assert np.linalg.norm(want - cam.project(P.mean(axis=0))) > 1e-3      # the two differ here
    faults = FrameFaults(occlusions_s=((1.0, 2.0),))
    for render in (True, False):
        s = CameraSensor(cam, style=STYLE, render=render, faults=faults, blur_samples=3)
        s.reset(np.random.default_rng(0))
        for t in (0.5, 1.5):                                                # visible, then occluded
            s.capture(t, P)
            np.testing.assert_allclose(s.last_true_uv_px, want, rtol=0, atol=1e-9)
