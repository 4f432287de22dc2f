"""The full pinhole camera (OpenCV model) and the planar model it implies.

A world point ``X_W`` [m] maps to the camera frame by the OpenCV pose
convention (``rvec``/``tvec``, world → camera)

.. math::  X_C = R_{CW} X_W + t_C ,\\qquad x = X_C/Z_C,\\; y = Y_C/Z_C,

is distorted with OpenCV's Brown–Conrady coefficients
(``r^2 = x^2 + y^2``)

.. math::
    x' = x(1 + k_1 r^2 + k_2 r^4 + k_3 r^6) + 2 p_1 x y + p_2 (r^2 + 2x^2)\\\\
    y' = y(1 + k_1 r^2 + k_2 r^4 + k_3 r^6) + p_1 (r^2 + 2y^2) + 2 p_2 x y

and lands on the pixel ``u = f_x x' + s\\,y' + c_x``, ``v = f_y y' + c_y`` [px]
(OpenCV pixel centres: u right, v down, integer values at pixel centres).

For an optical axis perpendicular to the robot plane ``z_W = 0`` at distance
``Z`` (and no distortion, square pixels, no skew) this is exactly the planar
model (docs/theory.md), ``X_i = h R(θ) F (X − O) + C_i`` with ``h = f/Z``
(:meth:`PinholeCamera.planar`).  A camera above the plane looking down
(optical axis ``−z_W``) sees the plane from its ``+z`` side and, with v
pointing down, gives a mirror image: ``F = diag(1, −1)``, handedness −1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from vsbase.errors import ParameterError
from vsbase.params import check_finite, check_int, check_nonnegative, check_positive, exposure_fits
from vsbase.planar import PlanarCamera

__all__ = ["PinholeCamera"]

_SCALAR_MAX = 16   # up to this many points, project's element-wise tail runs on plain floats


def _vec3(name: str, value) -> tuple[float, float, float]:
    try:
        seq = tuple(np.asarray(value, dtype=float).reshape(-1))
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {value!r} is not allowed: expected 3 finite numbers") from None
    if len(seq) != 3:
        raise ParameterError(f"{name} = {value!r} is not allowed: expected 3 finite numbers")
    return tuple(check_finite(f"{name}[{i}]", float(v)) for i, v in enumerate(seq))


@dataclass(frozen=True)
class PinholeCamera:
    """A pinhole camera with OpenCV intrinsics, distortion, pose and timing.

    Parameters
    ----------
    fx, fy : float
        Focal lengths [px], > 0.
    cx, cy : float
        Principal point [px] (OpenCV pixel centres; the image centre is
        ``((width − 1)/2, (height − 1)/2)``).
    skew : float
        ``K[0, 1]`` [px].  Note: ``cv2.projectPoints`` ignores it; this class
        applies it (``u = fx x' + skew y' + cx``).
    k1, k2, p1, p2, k3 : float
        OpenCV distortion coefficients (dimensionless).
    rvec : 3 floats
        Rotation vector of ``R_CW`` (Rodrigues, world → camera) [rad].
    tvec : 3 floats
        ``t_C`` [m]: the world origin in the camera frame, ``X_C = R_CW X_W + t_C``.
    width, height : int
        Image size [px].
    fps : float
        Frame rate [1/s]; ``frame_period_s = 1/fps``.
    exposure_s : float
        Exposure time [s] (0 = instantaneous), at most one frame period.
    latency_s : float
        Capture-to-controller delay [s], >= 0.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    skew: float = 0.0
    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0
    rvec: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tvec: tuple[float, float, float] = (0.0, 0.0, 1.0)
    width: int = 128
    height: int = 128
    fps: float = 500.0
    exposure_s: float = 0.0
    latency_s: float = 0.0
    _R_CW: np.ndarray = field(init=False, repr=False, compare=False)
    _t: np.ndarray = field(init=False, repr=False, compare=False)
    _distorted: bool = field(init=False, repr=False, compare=False)
    _R_rows: tuple = field(init=False, repr=False, compare=False)     # R_CW and t_C as floats
    _t_list: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        check_positive("fx", self.fx)
        check_positive("fy", self.fy)
        for name in ("cx", "cy", "skew", "k1", "k2", "p1", "p2", "k3"):
            check_finite(name, getattr(self, name))
        object.__setattr__(self, "rvec", _vec3("rvec", self.rvec))
        object.__setattr__(self, "tvec", _vec3("tvec", self.tvec))
        check_int("width", self.width, 1, 1 << 15)
        check_int("height", self.height, 1, 1 << 15)
        check_positive("fps", self.fps)
        check_nonnegative("exposure_s", self.exposure_s)
        if not exposure_fits(self.exposure_s, self.fps):
            raise ParameterError(
                f"exposure_s = {self.exposure_s!r} is not allowed: expected 0 <= exposure_s <= "
                f"1/fps = {1.0 / self.fps:g} s")
        check_nonnegative("latency_s", self.latency_s)
        R, _ = cv2.Rodrigues(np.asarray(self.rvec, dtype=np.float64).reshape(3, 1))
        R.setflags(write=False)
        object.__setattr__(self, "_R_CW", R)
        t = np.asarray(self.tvec, dtype=float)
        t.setflags(write=False)
        object.__setattr__(self, "_t", t)
        object.__setattr__(self, "_R_rows", tuple(tuple(r) for r in R.tolist()))
        object.__setattr__(self, "_t_list", tuple(t.tolist()))
        object.__setattr__(self, "_distorted", any(getattr(self, n) != 0.0 for n in ("k1", "k2", "p1", "p2", "k3")))

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_pose(cls, R_CW: np.ndarray, t_C, **kwargs) -> PinholeCamera:
        """Build from a rotation matrix ``R_CW`` (3×3, proper) and ``t_C`` [m]."""
        R = np.asarray(R_CW, dtype=float)
        if R.shape != (3, 3) or not np.all(np.isfinite(R)):
            raise ParameterError(f"R_CW = {R_CW!r} is not allowed: expected a finite 3x3 matrix")
        err, det = float(np.abs(R.T @ R - np.eye(3)).max()), float(np.linalg.det(R))
        if err > 1e-9 or det < 0:
            raise ParameterError(f"R_CW is not allowed: expected a proper rotation (RᵀR = I, det R = +1); "
                                 f"got max|RᵀR − I| = {err:.3g}, det R = {det:.6g}")
        rvec, _ = cv2.Rodrigues(R)
        return cls(rvec=tuple(rvec.ravel()), tvec=tuple(np.asarray(t_C, float).ravel()), **kwargs)

    @classmethod
    def looking_down(cls, center_W=(0.0, 0.0), *, height_m: float = 0.5,
                     scale_px_per_m: float | None = None, fov_rad: float | None = None,
                     rotation_rad: float = 0.0, width: int = 128, height: int = 128,
                     fps: float = 500.0, exposure_s: float = 0.0, latency_s: float = 0.0,
                     **distortion) -> PinholeCamera:
        """A camera at ``height_m`` above ``center_W`` looking straight down (axis ``−z_W``).

        Parameters
        ----------
        center_W : 2 floats
            Plane point [m] on the optical axis; it images at the image centre
            ``((width − 1)/2, (height − 1)/2)``.
        height_m : float
            Distance ``Z`` [m] from the camera centre to the plane.
        scale_px_per_m, fov_rad : float
            Give exactly one: the planar scale ``h = f/Z`` [px/m] or the
            horizontal field of view [rad] (``f = (width/2)/tan(fov/2)``).
        rotation_rad : float
            The planar model's ``θ`` [rad]: the camera is turned about the
            optical axis so that ``planar().theta_rad == rotation_rad``.
        **distortion
            ``k1, k2, p1, p2, k3`` (optional).

        Notes
        -----
        With ``rotation_rad = 0`` the camera axes in W are ``x_C = x_W``,
        ``y_C = −y_W``, ``z_C = −z_W``: ``u`` grows with ``x``, ``v`` with
        ``−y`` — a mirror image, handedness −1, ``F = diag(1, −1)``.  Turning
        the camera by ψ about ``z_W`` gives ``R_CW = R_CW0 R_z(−ψ)``, whose
        in-plane block is ``F R(−ψ) = R(ψ) F``; hence ``θ = ψ``.
        """
        Z = check_positive("height_m", height_m)
        if (scale_px_per_m is None) == (fov_rad is None):
            raise ParameterError(
                f"scale_px_per_m = {scale_px_per_m!r}, fov_rad = {fov_rad!r} is not allowed: "
                "give exactly one of them")
        check_int("width", width, 1, 1 << 15)
        if scale_px_per_m is not None:
            f = check_positive("scale_px_per_m", scale_px_per_m) * Z
        else:
            fov = check_finite("fov_rad", fov_rad)
            if not 0.0 < fov < math.pi:
                raise ParameterError(f"fov_rad = {fov_rad!r} is not allowed: expected 0 < fov_rad < pi")
            f = 0.5 * width / math.tan(0.5 * fov)
        c = np.asarray(center_W, dtype=float).reshape(-1)
        if c.shape != (2,) or not np.all(np.isfinite(c)):
            raise ParameterError(f"center_W = {center_W!r} is not allowed: expected 2 finite numbers [m]")
        psi = check_finite("rotation_rad", rotation_rad)
        R_CW0 = np.diag([1.0, -1.0, -1.0])
        cp, sp = math.cos(psi), math.sin(psi)
        Rz_minus = np.array([[cp, sp, 0.0], [-sp, cp, 0.0], [0.0, 0.0, 1.0]])
        R_CW = R_CW0 @ Rz_minus
        p_WC = np.array([c[0], c[1], Z])       # camera centre in W
        t_C = -R_CW @ p_WC
        return cls.from_pose(R_CW, t_C, fx=f, fy=f, cx=(width - 1) / 2.0, cy=(height - 1) / 2.0,
                             width=width, height=height, fps=fps, exposure_s=exposure_s,
                             latency_s=latency_s, **distortion)

    # ------------------------------------------------------------------ derived
    @property
    def R_CW(self) -> np.ndarray:
        """Rotation world → camera (3×3, read-only)."""
        return self._R_CW

    @property
    def t_C(self) -> np.ndarray:
        """World origin in the camera frame [m]."""
        return np.asarray(self.tvec, dtype=float)

    @property
    def p_WC(self) -> np.ndarray:
        """Camera centre in the world frame [m]: ``−R_CWᵀ t_C``."""
        return -self._R_CW.T @ self.t_C

    @property
    def K(self) -> np.ndarray:
        """Camera matrix ``[[fx, skew, cx], [0, fy, cy], [0, 0, 1]]`` [px]."""
        return np.array([[self.fx, self.skew, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def dist_coeffs(self) -> np.ndarray:
        """OpenCV distortion vector ``(k1, k2, p1, p2, k3)``."""
        return np.array([self.k1, self.k2, self.p1, self.p2, self.k3])

    @property
    def has_distortion(self) -> bool:
        return self._distorted

    @property
    def frame_period_s(self) -> float:
        return 1.0 / self.fps

    @property
    def handedness(self) -> int:
        """+1 or −1: −1 when the image of the plane ``z_W = 0`` is a mirror image.

        The camera sees the plane from its ``+z_W`` side (mirror, −1) when its
        optical axis points down, ``(R_CW)[2, 2] = z_C · z_W < 0``, and from
        below (+1) when it points up.  Exactly the sign of the determinant of
        the plane → image Jacobian for a distortion-free camera with
        ``fx fy > 0``; undefined (ParameterError) when the axis lies in the plane.
        """
        r = float(self._R_CW[2, 2])
        if abs(r) < 1e-12:
            raise ParameterError("handedness is undefined: the optical axis lies in the robot plane")
        return -1 if r < 0 else 1

    # ------------------------------------------------------------------ projection
    def to_camera(self, points_W: np.ndarray) -> np.ndarray:
        """Camera-frame coordinates ``X_C = R_CW X_W + t_C`` [m], (N, 3)."""
        P = self._as_points3(points_W)
        return P @ self._R_CW.T + self._t

    def project(self, points_W: np.ndarray) -> np.ndarray:
        """Pixel coordinates [px] of world points.

        Parameters
        ----------
        points_W : array, shape (N, 2) or (N, 3) (or a single (2,)/(3,) point)
            Plane points ``(x, y)`` (z = 0) or 3-D points [m].

        Returns
        -------
        ndarray, shape (N, 2) (or (2,))
            ``(u, v)`` [px]; NaN for points behind the camera (``Z_C <= 0``).
            Equals ``cv2.projectPoints`` when ``skew == 0``.
        """
        single = np.ndim(points_W) == 1
        X = self.to_camera(points_W)
        if X.shape[0] <= _SCALAR_MAX:
            uv = np.array([self._project_one(p) for p in X.tolist()]).reshape(-1, 2)
            return uv[0] if single else uv
        z = X[:, 2]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            x = X[:, 0] / z
            y = X[:, 1] / z
            if self._distorted:
                r2 = x * x + y * y
                radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
                xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x)
                yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y
            else:
                xd, yd = x, y
            uv = np.empty((X.shape[0], 2))
            uv[:, 0] = self.fx * xd + self.skew * yd + self.cx
            uv[:, 1] = self.fy * yd + self.cy
        uv[~(z > 0.0)] = np.nan
        return uv[0] if single else uv

    def project_xy(self, x: float, y: float) -> tuple[float, float]:
        """:meth:`project` of one plane point ``(x, y, 0)`` [m] on plain floats → ``(u, v)`` [px]
        (NaN behind the camera); the same arithmetic without numpy's per-call cost."""
        (r00, r01, _), (r10, r11, _), (r20, r21, _) = self._R_rows
        t0, t1, t2 = self._t_list
        return self._project_one([r00 * x + r01 * y + t0, r10 * x + r11 * y + t1, r20 * x + r21 * y + t2])

    def _project_one(self, p: list) -> tuple[float, float]:
        """The element-wise tail of :meth:`project` for one camera-frame point, on plain floats
        (the same operations in the same order: identical results, without numpy's per-call cost)."""
        X, Y, z = p
        if not z > 0.0:
            return math.nan, math.nan
        x = X / z
        y = Y / z
        if self._distorted:
            with np.errstate(over="ignore", invalid="ignore"):   # overflow gives inf, as numpy's
                x, y = np.float64(x), np.float64(y)
                r2 = x * x + y * y
                radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3))
                xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x)
                yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y
                return float(self.fx * xd + self.skew * yd + self.cx), float(self.fy * yd + self.cy)
        return self.fx * x + self.skew * y + self.cx, self.fy * y + self.cy

    def scale_px_per_m(self, points_W: np.ndarray) -> np.ndarray:
        """Local image scale ``sqrt(fx fy)/Z_C`` [px/m] at plane/3-D points (NaN behind)."""
        z = self.to_camera(points_W)[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            s = math.sqrt(self.fx * self.fy) / z
        return np.where(z > 0.0, s, np.nan)

    def in_view(self, uv_px: np.ndarray, margin_px: float = 0.0) -> np.ndarray:
        """True where ``uv_px`` (N, 2) lies inside the image, ``margin_px`` from its border."""
        uv = np.atleast_2d(np.asarray(uv_px, dtype=float))
        lo, hi_u, hi_v = self._view_box(margin_px)
        return (uv[:, 0] >= lo) & (uv[:, 0] <= hi_u) & (uv[:, 1] >= lo) & (uv[:, 1] <= hi_v)

    def sees(self, u: float, v: float, margin_px: float = 0.0) -> bool:
        """:meth:`in_view` of one image point ``(u, v)`` [px] on plain floats (False for NaN)."""
        lo, hi_u, hi_v = self._view_box(margin_px)
        return lo <= u <= hi_u and lo <= v <= hi_v

    def _view_box(self, margin_px: float) -> tuple[float, float, float]:
        """``(lo, hi_u, hi_v)``: the image covers pixel centres ``-0.5 … width − 0.5`` (OpenCV)."""
        lo = -0.5 + margin_px
        return lo, self.width - 0.5 - margin_px, self.height - 0.5 - margin_px

    # ------------------------------------------------------------------ planar model
    def planar(self, tol: float = 1e-9) -> PlanarCamera:
        """The planar model ``X_i = h R(θ) F (X − O) + C_i`` this camera implies (docs/theory.md).

        Exact (not a fit): valid only when the optical axis is perpendicular
        to the plane (``|R_CW[2, 2]| ≥ 1 − tol``), the plane is in front of
        the camera, there is no distortion, no skew and square pixels
        (``|fx − fy| ≤ tol·fx``).  Otherwise the full model is not a
        similarity and ParameterError is raised — use :meth:`project`.

        Then ``Z_C = t_z`` for every plane point, ``h = f/Z``, the in-plane
        block ``A = R_CW[:2, :2]`` equals ``R(θ) F`` with
        ``F = diag(1, det A)``, ``θ = atan2(A[1, 0], A[0, 0])``; ``O`` is the
        foot of the optical axis on the plane and ``C_i = (cx, cy)``.
        """
        R = self._R_CW
        tilt = math.acos(min(1.0, abs(float(R[2, 2]))))
        problems = []
        if 1.0 - abs(float(R[2, 2])) > tol:
            problems.append(f"the optical axis is tilted {math.degrees(tilt):.3g} deg from the plane normal")
        if self.has_distortion:
            problems.append(f"distortion {tuple(self.dist_coeffs)} is not zero")
        if self.skew != 0.0:
            problems.append(f"skew = {self.skew!r} is not zero")
        if abs(self.fx - self.fy) > tol * self.fx:
            problems.append(f"pixels are not square (fx = {self.fx!r}, fy = {self.fy!r})")
        Z = float(self.tvec[2])
        if not problems and Z <= 0.0:
            problems.append(f"the plane is behind the camera (Z = {Z!r} m)")
        if problems:
            raise ParameterError("planar() is not allowed for this camera: " + "; ".join(problems)
                                 + " (the planar model needs a perpendicular axis, no distortion, "
                                 "no skew, square pixels)")
        A = R[:2, :2]
        F = -1 if np.linalg.det(A) < 0 else 1
        theta = math.atan2(float(A[1, 0]), float(A[0, 0]))
        # foot of the optical axis: X_C = (0, 0, Z)  →  X_W = R_CWᵀ (X_C − t_C)
        O_W = R.T @ (np.array([0.0, 0.0, Z]) - self.t_C)
        return PlanarCamera(h_px_per_m=self.fx / Z, theta_rad=theta, handedness=F,
                            O_W_m=(float(O_W[0]), float(O_W[1])), c_px=(float(self.cx), float(self.cy)))

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _as_points3(points_W: np.ndarray) -> np.ndarray:
        P = np.asarray(points_W, dtype=float)
        if P.ndim == 1:
            P = P[None, :]
        if P.ndim != 2 or P.shape[1] not in (2, 3):
            raise ParameterError(
                f"points_W with shape {np.shape(points_W)} is not allowed: expected (N, 2) or (N, 3) [m]")
        if P.shape[1] == 2:
            P = np.hstack([P, np.zeros((P.shape[0], 1))])
        return P
