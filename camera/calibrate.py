"""The planar camera from point pairs: plane points ``X`` [m] and their images ``X_i`` [px].

Model (the papers' planar camera, :class:`vsbase.planar.PlanarCamera`):

.. math::  X_i = h\\,R(\\theta)\\,F\\,(X - O) + C_i

For each handedness ``F ∈ {I, diag(1, −1)}`` the map ``F X → X_i`` is a similarity
(rotation, uniform scale, translation), fitted robustly by OpenCV's
``cv2.estimateAffinePartial2D`` with RANSAC (inliers within ``threshold_px``) and
its Levenberg–Marquardt refinement on the inliers: ``[[a, −b, t_u], [b, a, t_v]]``
gives ``h = √(a² + b²)``, ``θ = atan2(b, a)`` and, for a chosen image point
``C_i``, ``O = (h R F)⁻¹ (C_i − t)``.  The handedness with more inliers (then the
smaller residual) wins.  :func:`fit_problems` lists what makes a fit unusable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from vsbase.errors import ParameterError
from vsbase.planar import PlanarCamera, handedness_matrix, rot2

__all__ = ["PlanarFit", "fit_planar_camera", "fit_problems"]


@dataclass(frozen=True)
class PlanarFit:
    """A fitted planar camera and how well it fits.

    Attributes
    ----------
    h_px_per_m, theta_rad, handedness, O_W_m, c_px
        The model's parameters (``c_px`` as asked, ``O_W_m`` [m] its plane point).
    rms_px, max_px : float
        Residual ``|X_i − model(X)|`` [px] over the inliers: RMS and largest.
    n_pairs, n_inliers : int
    extent_px : (float, float)
        Spread of the inliers' images [px]: the 5–95 % range in u and in v.
    other_rms_px : float
        The inlier RMS [px] of the best fit with the other handedness.
    other_inliers : int
        Its inliers (a clear handedness has far fewer there).
    """

    h_px_per_m: float
    theta_rad: float
    handedness: int
    O_W_m: tuple[float, float]
    c_px: tuple[float, float]
    rms_px: float
    max_px: float
    n_pairs: int
    n_inliers: int
    extent_px: tuple[float, float]
    other_rms_px: float
    other_inliers: int = 0

    @property
    def inlier_share(self) -> float:
        return self.n_inliers / self.n_pairs if self.n_pairs else 0.0

    @property
    def theta_deg(self) -> float:
        return math.degrees(self.theta_rad)

    def planar(self) -> PlanarCamera:
        return PlanarCamera(h_px_per_m=self.h_px_per_m, theta_rad=self.theta_rad, handedness=self.handedness,
                            O_W_m=self.O_W_m, c_px=self.c_px)


def _similarity(src: np.ndarray, dst: np.ndarray, threshold_px: float):
    M, inl = cv2.estimateAffinePartial2D(src.reshape(-1, 1, 2), dst.reshape(-1, 1, 2), method=cv2.RANSAC,
                                         ransacReprojThreshold=threshold_px, maxIters=5000, confidence=0.999,
                                         refineIters=20)
    if M is None:
        return None
    inl = inl.reshape(-1).astype(bool)
    res = np.hypot(*(src @ M[:, :2].T + M[:, 2] - dst).T)
    return M, inl, res


def fit_planar_camera(X_m, uv_px, *, c_px=(0.0, 0.0), threshold_px: float = 1.0) -> PlanarFit:
    """Fit ``X_i = h R(θ) F (X − O) + C_i`` to the pairs ``X_m`` (n, 2) [m] and ``uv_px`` (n, 2) [px].

    Rows with a non-finite value are left out; at least 3 pairs are needed.
    Raises ParameterError when no similarity can be fitted.
    """
    X = np.asarray(X_m, dtype=float).reshape(-1, 2)
    uv = np.asarray(uv_px, dtype=float).reshape(-1, 2)
    if X.shape != uv.shape:
        raise ParameterError(f"X_m with shape {X.shape} and uv_px with shape {uv.shape} are not allowed: "
                             "expected as many plane points as image points")
    ok = np.all(np.isfinite(X), axis=1) & np.all(np.isfinite(uv), axis=1)
    X, uv = X[ok], uv[ok]
    if len(X) < 3:
        raise ParameterError(f"calibration needs at least 3 pairs of a plane point and a valid image point; "
                             f"got {len(X)}")
    fits = []
    for s in (-1, 1):
        r = _similarity(X * (1.0, s), uv, threshold_px)
        if r is not None:
            M, inl, res = r
            rms = float(np.sqrt(np.mean(res[inl] ** 2))) if inl.any() else math.inf
            fits.append((int(inl.sum()), -rms, s, M, inl, res))
    if not fits:
        raise ParameterError("calibration failed: no similarity fits the pairs (are the points all in one place?)")
    fits.sort(key=lambda f: (f[0], f[1]), reverse=True)
    n_in, neg_rms, s, M, inl, res = fits[0]
    other = -fits[1][1] if len(fits) > 1 else math.inf
    other_n = fits[1][0] if len(fits) > 1 else 0
    a, b = M[0, 0], M[1, 0]
    h = math.hypot(a, b)
    theta = math.atan2(b, a)
    A = h * rot2(theta) @ handedness_matrix(s)
    c = np.asarray(c_px, dtype=float)
    O = np.linalg.solve(A, c - M[:, 2])
    q = uv[inl]
    extent = (0.0, 0.0)
    if n_in:
        extent = tuple(float(np.percentile(q[:, j], 95) - np.percentile(q[:, j], 5)) for j in range(2))
    worst = float(res[inl].max()) if n_in else math.inf
    return PlanarFit(h_px_per_m=h, theta_rad=theta, handedness=s, O_W_m=(float(O[0]), float(O[1])),
                     c_px=(float(c[0]), float(c[1])), rms_px=-neg_rms, max_px=worst,
                     n_pairs=len(X), n_inliers=n_in, extent_px=extent, other_rms_px=other,
                     other_inliers=other_n)


def fit_problems(fit: PlanarFit, *, max_rms_px: float = 0.5, min_inlier_share: float = 0.6,
                 min_inliers: int = 20, min_extent_px: float = 10.0) -> list[str]:
    """What makes ``fit`` unusable (empty when it is good): residual, inliers, coverage of the image."""
    out = []
    if fit.n_inliers < min_inliers:
        out.append(f"only {fit.n_inliers} pairs fit (need >= {min_inliers}): record longer, or more frames with "
                   "a valid marker")
    if fit.inlier_share < min_inlier_share:
        out.append(f"only {100 * fit.inlier_share:.0f} % of the {fit.n_pairs} pairs fit the model (need >= "
                   f"{100 * min_inlier_share:.0f} %): the joint log and the video may not be aligned in time "
                   "(--time-offset-s) or not of the same run")
    if fit.rms_px > max_rms_px:
        out.append(f"residual {fit.rms_px:.3g} px RMS > {max_rms_px:g} px: the plane points and the images do not "
                   "follow one planar camera (lens distortion? give lens.K/lens.dist)")
    if min(fit.extent_px) < min_extent_px:
        out.append(f"the marker covers only {fit.extent_px[0]:.1f} × {fit.extent_px[1]:.1f} px of the image "
                   f"(need >= {min_extent_px:g} px in u and in v): move the robot over a larger area")
    return out
