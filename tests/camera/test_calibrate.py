"""camera.calibrate: the planar camera from point pairs, against the known model (vsbase.planar)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from camera.calibrate import fit_planar_camera, fit_problems
from vsbase.planar import PlanarCamera


@pytest.mark.parametrize("handedness", [-1, 1])
@pytest.mark.parametrize("outliers", [0.0, 0.2])
def test_the_fit_recovers_the_model_with_noise_and_outliers(handedness, outliers):
    rng = np.random.default_rng(3 + handedness)
    true = PlanarCamera(h_px_per_m=1800.0, theta_rad=math.radians(30.0), handedness=handedness,
                        O_W_m=(0.12, -0.03), c_px=(63.5, 63.5))
    X = true.O_W_m + rng.uniform(-0.01, 0.01, (600, 2))
    uv = true.to_image(X) + rng.normal(0.0, 0.05, (600, 2))        # 0.05 px tracking noise
    bad = rng.random(600) < outliers
    uv[bad] = rng.uniform(0, 128, (int(bad.sum()), 2))               # frames that followed something else
    fit = fit_planar_camera(X, uv, c_px=(63.5, 63.5))
    assert fit.handedness == handedness
    assert fit.h_px_per_m == pytest.approx(1800.0, rel=1e-3)
    assert abs(fit.theta_deg - 30.0) < 0.02
    np.testing.assert_allclose(fit.O_W_m, true.O_W_m, atol=2e-5)
    assert fit.rms_px < 0.1 and fit.n_inliers >= 0.95 * (~bad).sum()
    assert fit.other_inliers < 0.5 * fit.n_inliers
    assert fit_problems(fit) == []
    np.testing.assert_allclose(fit.planar().to_image(X[~bad]), uv[~bad], atol=0.3)


def test_poor_fits_say_what_is_missing():
    rng = np.random.default_rng(0)
    cam = PlanarCamera(h_px_per_m=1800.0, theta_rad=0.3, c_px=(64.0, 64.0))
    X = rng.uniform(-0.001, 0.001, (100, 2))                          # ±1.8 px: no coverage
    fit = fit_planar_camera(X, cam.to_image(X))
    assert any("covers only" in p for p in fit_problems(fit))
    X = rng.uniform(-0.01, 0.01, (100, 2))
    uv = cam.to_image(X)
    uv[:60] = rng.uniform(0, 128, (60, 2))                            # most pairs wrong
    assert any("of the 100 pairs fit" in p for p in fit_problems(fit_planar_camera(X, uv)))
