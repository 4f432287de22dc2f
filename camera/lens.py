"""Lens distortion: OpenCV intrinsics ``K`` and distortion ``dist``, and undistorted feature points.

``cv2.undistortPoints(uv, K, dist, P=K)`` inverts the distortion model
(``k1, k2, p1, p2[, k3[, k4, k5, k6]]``) and maps the ideal normalised points
back to pixels with the same ``K``, so the undistorted coordinates are in the
image's own pixel frame [px].  A calibration file is what OpenCV's
``cv2.FileStorage`` writes (YAML/XML/JSON) with the nodes ``camera_matrix``
(or ``K``) and ``distortion_coefficients`` (or ``dist_coeffs``, ``D``).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from vsbase.errors import ParameterError

__all__ = ["lens_arrays", "load_opencv_calibration", "undistort_px"]

_K_NODES = ("camera_matrix", "K", "cameraMatrix")
_D_NODES = ("distortion_coefficients", "dist_coeffs", "distCoeffs", "D", "dist")


def lens_arrays(K, dist) -> tuple[np.ndarray, np.ndarray]:
    """``K`` (9 numbers, row-major, or 3×3) and ``dist`` (4, 5, 8, 12 or 14 numbers), checked."""
    k = np.asarray(K, dtype=float).reshape(-1)
    d = np.asarray(dist, dtype=float).reshape(-1)
    if k.size != 9 or not np.all(np.isfinite(k)):
        raise ParameterError(f"lens.K = {list(k)!r} is not allowed: expected 9 finite numbers "
                             "[fx, 0, cx, 0, fy, cy, 0, 0, 1] (row-major 3×3)")
    k = k.reshape(3, 3)
    if k[0, 0] <= 0 or k[1, 1] <= 0 or not np.allclose(k[2], (0.0, 0.0, 1.0)):
        raise ParameterError(f"lens.K = {k.reshape(-1).tolist()!r} is not allowed: expected fx, fy > 0 and the last "
                             "row [0, 0, 1]")
    if d.size not in (4, 5, 8, 12, 14) or not np.all(np.isfinite(d)):
        raise ParameterError(f"lens.dist = {list(d)!r} is not allowed: expected 4, 5, 8, 12 or 14 finite "
                             "numbers (k1, k2, p1, p2[, k3, ...])")
    return k, d


def load_opencv_calibration(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """``(K, dist)`` from an OpenCV calibration file (``cv2.FileStorage``: YAML, XML or JSON)."""
    p = Path(path)
    if not p.is_file():
        raise ParameterError(f"lens.calibration_file = {str(p)!r} is not allowed: no such file")
    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
    try:
        if not fs.isOpened():
            raise ParameterError(f"{p}: cannot be read as an OpenCV calibration file (YAML, XML or JSON)")

        def node(names):
            for n in names:
                m = fs.getNode(n)
                if not m.empty():
                    mat = m.mat()
                    return mat if mat is not None else [m.at(i).real() for i in range(m.size())]
            return None

        K, D = node(_K_NODES), node(_D_NODES)
    finally:
        fs.release()
    if K is None or D is None:
        raise ParameterError(f"{p}: expected the nodes camera_matrix and distortion_coefficients")
    return lens_arrays(K, D)


def undistort_px(uv_px: np.ndarray, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """(n, 2) undistorted pixel coordinates [px] of ``uv_px`` (NaN rows stay NaN)."""
    uv = np.asarray(uv_px, dtype=float).reshape(-1, 2)
    out = np.full(uv.shape, np.nan)
    ok = np.all(np.isfinite(uv), axis=1)
    if ok.any():
        pts = uv[ok].reshape(-1, 1, 2)
        out[ok] = cv2.undistortPoints(pts, K, dist, P=K).reshape(-1, 2)
    return out
