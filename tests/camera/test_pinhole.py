"""PinholeCamera: projection against cv2.projectPoints, the planar model, handedness, validation."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from camera import PinholeCamera
from vsbase.errors import ParameterError
from vsbase.planar import PlanarCamera

# Both sides evaluate the same closed-form model in float64; the differences are
# round-off (~1e-13 relative on ~1e2..1e3 px), so 1e-9 px is a strict but safe bound.
TOL_CV_PX = 1e-9


def _random_camera(rng, distortion: bool) -> PinholeCamera:
    d = {}
    if distortion:
        d = dict(k1=rng.uniform(-0.3, 0.3), k2=rng.uniform(-0.1, 0.1), p1=rng.uniform(-2e-3, 2e-3),
                 p2=rng.uniform(-2e-3, 2e-3), k3=rng.uniform(-0.05, 0.05))
    rvec = rng.normal(0.0, 0.3, 3) + np.array([math.pi, 0.0, 0.0])   # roughly looking down
    return PinholeCamera(fx=rng.uniform(200, 2000), fy=rng.uniform(200, 2000), cx=rng.uniform(30, 300),
                         cy=rng.uniform(30, 300), rvec=tuple(rvec),
                         tvec=(rng.normal(0, 0.05), rng.normal(0, 0.05), rng.uniform(0.3, 1.0)),
                         width=640, height=480, **d)


def _cv_project(cam: PinholeCamera, P3: np.ndarray) -> np.ndarray:
    uv, _ = cv2.projectPoints(P3.reshape(-1, 1, 3), np.array(cam.rvec), np.array(cam.tvec), cam.K,
                              cam.dist_coeffs)
    return uv.reshape(-1, 2)


@pytest.mark.parametrize("distortion", [False, True])
def test_project_equals_cv2_projectPoints(distortion):
    rng = np.random.default_rng(1 if distortion else 2)
    for _ in range(40):
        cam = _random_camera(rng, distortion)
        P2 = rng.uniform(-0.15, 0.15, (50, 2))                    # plane points (z = 0)
        P3 = np.column_stack([rng.uniform(-0.15, 0.15, (50, 2)), rng.uniform(-0.05, 0.05, 50)])
        for P in (P2, P3):
            P3d = P if P.shape[1] == 3 else np.column_stack([P, np.zeros(len(P))])
            in_front = cam.to_camera(P)[:, 2] > 0
            assert in_front.all()
            np.testing.assert_allclose(cam.project(P), _cv_project(cam, P3d), rtol=0, atol=TOL_CV_PX)


@settings(max_examples=60, deadline=None)
@given(rx=st.floats(-3.0, 3.0), ry=st.floats(-3.0, 3.0), rz=st.floats(-3.0, 3.0),
       k1=st.floats(-0.5, 0.5), p1=st.floats(-0.01, 0.01), x=st.floats(-0.5, 0.5), y=st.floats(-0.5, 0.5))
def test_project_equals_cv2_any_pose(rx, ry, rz, k1, p1, x, y):
    cam = PinholeCamera(fx=800.0, fy=780.0, cx=320.0, cy=240.0, k1=k1, p1=p1, rvec=(rx, ry, rz),
                        tvec=(0.01, -0.02, 0.8), width=640, height=480)
    P = np.array([[x, y, 0.0]])
    uv = cam.project(P)
    if cam.to_camera(P)[0, 2] > 0:
        np.testing.assert_allclose(uv, _cv_project(cam, P), rtol=0, atol=1e-9 * max(1.0, np.abs(uv).max()))
    else:
        assert np.isnan(uv).all()


def test_points_behind_the_camera_are_nan():
    cam = PinholeCamera.looking_down((0.0, 0.0), height_m=0.5, scale_px_per_m=1000.0)
    P = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.5], [0.0, 0.0, 0.7], [0.01, 0.0, 0.49]])
    uv = cam.project(P)
    assert np.isfinite(uv[0]).all() and np.isfinite(uv[3]).all()
    assert np.isnan(uv[1]).all() and np.isnan(uv[2]).all()       # z_C = 0 and z_C < 0
    assert cam.project(np.array([0.0, 0.0])).shape == (2,)        # a single point


def test_skew_is_applied():
    a = PinholeCamera(fx=500.0, fy=500.0, cx=10.0, cy=10.0, skew=0.0)
    b = PinholeCamera(fx=500.0, fy=500.0, cx=10.0, cy=10.0, skew=20.0)
    P = np.array([[0.1, 0.2, 0.0]])                                 # x = 0.1, y = 0.2 at Z = 1
    np.testing.assert_allclose(b.project(P) - a.project(P), [[20.0 * 0.2, 0.0]], atol=1e-12)


@pytest.mark.parametrize("theta", [0.0, 0.4, -2.0, math.pi])
@pytest.mark.parametrize("center", [(0.0, 0.0), (0.05, 0.12)])
def test_planar_equals_full_model_for_perpendicular_axis(theta, center):
    cam = PinholeCamera.looking_down(center, height_m=0.7, scale_px_per_m=1800.0, rotation_rad=theta,
                                     width=128, height=128)
    pl = cam.planar()
    assert isinstance(pl, PlanarCamera)
    assert pl.h_px_per_m == pytest.approx(1800.0, rel=1e-12)        # h = f/Z
    assert pl.handedness == -1 == cam.handedness                    # looking down: mirror image
    assert math.cos(pl.theta_rad - theta) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(pl.O_W_m, center, atol=1e-12)
    np.testing.assert_allclose(pl.c_px, (63.5, 63.5), atol=0)
    P = np.random.default_rng(3).uniform(-0.05, 0.05, (200, 2)) + center
    # exact equality up to float64 round-off on ~1e2 px
    np.testing.assert_allclose(pl.to_image(P), cam.project(P), rtol=0, atol=1e-9)
    np.testing.assert_allclose(pl.to_world(cam.project(P)), P, rtol=0, atol=1e-12)


def test_looking_down_image_is_mirrored():
    """u grows with x and v with −y: the image of the robot frame is mirrored (docs/theory.md, handedness)."""
    cam = PinholeCamera.looking_down((0.0, 0.0), height_m=0.5, scale_px_per_m=1000.0)
    c, ex, ey = cam.project(np.array([[0.0, 0.0], [0.01, 0.0], [0.0, 0.01]]))
    du, dv = ex - c, ey - c
    np.testing.assert_allclose(du, [10.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(dv, [0.0, -10.0], atol=1e-9)
    assert np.linalg.det(np.column_stack([du, dv])) < 0             # orientation reversed
    assert cam.handedness == -1
    np.testing.assert_allclose(cam.planar().R_hat, np.diag([1.0, -1.0]), atol=1e-12)


def test_camera_looking_up_from_below_is_not_mirrored():
    # camera 0.5 m below the plane, optical axis +z_W, x_C = x_W, y_C = y_W
    cam = PinholeCamera.from_pose(np.eye(3), (0.0, 0.0, 0.5), fx=1000.0, fy=1000.0, cx=63.5, cy=63.5)
    assert np.allclose(cam.p_WC, [0.0, 0.0, -0.5])
    assert cam.handedness == +1
    pl = cam.planar()
    assert pl.handedness == +1
    c, ex, ey = cam.project(np.array([[0.0, 0.0], [0.01, 0.0], [0.0, 0.01]]))
    assert np.linalg.det(np.column_stack([ex - c, ey - c])) > 0
    P = np.random.default_rng(4).uniform(-0.05, 0.05, (50, 2))
    np.testing.assert_allclose(pl.to_image(P), cam.project(P), atol=1e-9)


@pytest.mark.parametrize("seed", range(20))
def test_handedness_is_the_sign_of_the_plane_jacobian(seed):
    rng = np.random.default_rng(seed)
    cam = _random_camera(rng, distortion=False)
    if rng.random() < 0.5:                                          # flip to look up from below
        R = np.diag([1.0, -1.0, -1.0]) @ cam.R_CW
        cam = PinholeCamera.from_pose(R, (0.0, 0.0, 0.6), fx=cam.fx, fy=cam.fy, cx=cam.cx, cy=cam.cy)
    J = np.empty((2, 2))
    c = cam.project(np.zeros(2))
    J[:, 0] = (cam.project(np.array([1e-4, 0.0])) - c) / 1e-4
    J[:, 1] = (cam.project(np.array([0.0, 1e-4])) - c) / 1e-4
    assert np.sign(np.linalg.det(J)) == cam.handedness


def test_looking_down_with_fov():
    cam = PinholeCamera.looking_down(height_m=0.5, fov_rad=math.radians(60), width=640, height=480)
    assert cam.fx == pytest.approx(320.0 / math.tan(math.radians(30)), rel=1e-12)
    assert cam.planar().h_px_per_m == pytest.approx(cam.fx / 0.5, rel=1e-12)
    assert (cam.cx, cam.cy) == (319.5, 239.5)


def test_planar_refuses_a_tilted_or_distorted_camera():
    tilted = PinholeCamera(fx=500.0, fy=500.0, cx=64.0, cy=64.0, rvec=(math.pi + 0.05, 0.0, 0.0),
                           tvec=(0.0, 0.0, 0.5))
    with pytest.raises(ParameterError, match="tilted"):
        tilted.planar()
    distorted = PinholeCamera.looking_down(height_m=0.5, scale_px_per_m=1000.0, k1=0.1)
    with pytest.raises(ParameterError, match="distortion"):
        distorted.planar()
    non_square = PinholeCamera(fx=500.0, fy=510.0, cx=64.0, cy=64.0, rvec=(math.pi, 0.0, 0.0))
    with pytest.raises(ParameterError, match="square"):
        non_square.planar()


@pytest.mark.parametrize("kwargs, field", [
    (dict(fx=0.0), "fx"), (dict(fy=-1.0), "fy"), (dict(cx=math.nan), "cx"), (dict(k1=math.inf), "k1"),
    (dict(width=0), "width"), (dict(fps=0.0), "fps"), (dict(exposure_s=-1e-3), "exposure_s"),
    (dict(exposure_s=0.1, fps=500.0), "exposure_s"), (dict(latency_s=-1.0), "latency_s"),
    (dict(rvec=(0.0, 1.0)), "rvec"), (dict(tvec=(0.0, math.nan, 1.0)), "tvec"),
])
def test_invalid_parameters_name_the_field(kwargs, field):
    base = dict(fx=500.0, fy=500.0, cx=64.0, cy=64.0)
    base.update(kwargs)
    with pytest.raises(ParameterError, match=field):
        PinholeCamera(**base)


def test_looking_down_argument_errors():
    with pytest.raises(ParameterError, match="exactly one"):
        PinholeCamera.looking_down(height_m=0.5)
    with pytest.raises(ParameterError, match="exactly one"):
        PinholeCamera.looking_down(height_m=0.5, scale_px_per_m=1000.0, fov_rad=1.0)
    with pytest.raises(ParameterError, match="height_m"):
        PinholeCamera.looking_down(height_m=0.0, scale_px_per_m=1000.0)
    with pytest.raises(ParameterError, match="points_W"):
        PinholeCamera.looking_down(height_m=0.5, scale_px_per_m=1000.0).project(np.zeros((3, 4)))


def test_project_xy_is_project_of_a_plane_point():
    rng = np.random.default_rng(4)
    cams = [PinholeCamera.looking_down((0.01, -0.02), height_m=0.5, scale_px_per_m=1800.0, rotation_rad=0.4),
            PinholeCamera.from_pose(cv2.Rodrigues(np.array([0.3, -0.2, 0.1]))[0] @ np.diag([1.0, -1.0, -1.0]),
                                    (0.01, 0.02, 0.6), fx=900.0, fy=910.0, cx=64.0, cy=60.0, k1=-0.2, p2=0.01)]
    for cam in cams:
        for x, y in rng.uniform(-2.0, 2.0, (400, 2)).tolist():     # far enough to pass behind the tilted one
            np.testing.assert_allclose(cam.project_xy(x, y), cam.project(np.array([x, y])), rtol=1e-12, atol=1e-9)


def test_sees_is_in_view_of_one_point():
    cam = PinholeCamera.looking_down((0.0, 0.0), height_m=0.5, scale_px_per_m=1800.0, width=64, height=48)
    rng = np.random.default_rng(2)
    uv = np.vstack([rng.uniform(-3.0, 70.0, (300, 2)), [[-0.5, -0.5], [63.5, 47.5], [63.51, 0.0], [np.nan, 1.0]]])
    for margin in (0.0, 2.0):
        want = cam.in_view(uv, margin)
        assert [cam.sees(u, v, margin) for u, v in uv.tolist()] == want.tolist()
        assert want.any() and not want.all()
