"""Synthetic frames of the scene: marker disc, links, target, motion blur, sensor noise.

The end-effector marker is a disc of radius ``r_m`` [m] drawn as a circle of
radius ``r_px = r_m · sqrt(fx fy)/Z_C`` [px] around the projected centre
(exact for an optical axis perpendicular to the plane without distortion; a
tilted camera would see an ellipse, which is not modelled).  Each pixel gets
the analytic anti-aliasing weight

.. math::  c(d) = \\mathrm{clip}(r_{px} + \\tfrac12 - d,\\; 0,\\; 1),

``d`` the distance [px] from the pixel centre to the disc centre — the
signed-distance approximation of the pixel's area coverage.  Its image-moment
centroid is unbiased to ≈ 0.01 px RMS for r = 4–5 px (measured in
``tests/camera/test_render_track.py``), better than ``cv2.circle(LINE_AA,
shift=8)`` (≈ 0.02 px in v).  Motion blur averages ``c`` over the ``k``
sampled positions of the exposure.  The pixel is blended
``I ← I + (marker − I)·c̄``.

Links and the target are drawn at grey levels (default 48) below the
tracker's default weight floor (half-way between the background estimate and
the threshold 128, ≈ 72), so they create no candidate blob and add no weight to
the centroid.  Noise: additive Gaussian ``σ`` [grey levels], then optional
salt-and-pepper (a fraction of pixels set to 0 or 255), both from the
generator given to :meth:`Renderer.reset` (seeded runs are reproducible).

The returned frame is an internal buffer reused by the next call (no
allocation per frame): copy it if you keep it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from camera.pinhole import PinholeCamera
from vsbase.errors import ParameterError
from vsbase.params import check_choice, check_int, check_nonnegative, check_positive, check_range

__all__ = ["RenderStyle", "Renderer"]

_SHIFT = 8                      # fractional bits for cv2 drawing (1/256 px)
_ONE = 1 << _SHIFT


@dataclass(frozen=True)
class RenderStyle:
    """How the scene is drawn.

    Parameters
    ----------
    marker_radius_m : float
        Marker disc radius [m] (default 2.5 mm: 4.5 px at h = 1800 px/m).
    background, marker, links, target : int
        Grey levels [0, 255].  Keep ``links`` and ``target`` below the
        tracker's weight floor (≈ (background + threshold)/2) so that they do
        not disturb the tracker.
    link_width_px : int
        Line thickness of the links [px].
    target_arm_px : float
        Half-length of the target cross [px].
    noise_sigma : float
        Gaussian sensor noise [grey levels], >= 0.
    salt_pepper : float
        Fraction of pixels forced to 0 or 255, in [0, 1).
    color : {"grey", "bgr"}
        Output: (H, W) uint8 or (H, W, 3) uint8 (grey replicated).
    """

    marker_radius_m: float = 0.0025
    background: int = 16
    marker: int = 240
    links: int = 48
    target: int = 48
    link_width_px: int = 2
    target_arm_px: float = 3.0
    noise_sigma: float = 0.0
    salt_pepper: float = 0.0
    color: str = "grey"

    def __post_init__(self) -> None:
        check_positive("marker_radius_m", self.marker_radius_m)
        for name in ("background", "marker", "links", "target"):
            check_int(name, getattr(self, name), 0, 255)
        check_int("link_width_px", self.link_width_px, 1, 64)
        check_nonnegative("target_arm_px", self.target_arm_px)
        check_nonnegative("noise_sigma", self.noise_sigma)
        check_range("salt_pepper", self.salt_pepper, 0.0, 1.0, hi_open=True)
        check_choice("color", self.color, ("grey", "bgr"))


class Renderer:
    """Draws frames of one camera.

    Parameters
    ----------
    camera : PinholeCamera
    style : RenderStyle
    """

    def __init__(self, camera: PinholeCamera, style: RenderStyle | None = None):
        if not isinstance(camera, PinholeCamera):
            raise ParameterError(f"camera = {camera!r} is not allowed: expected a PinholeCamera")
        self.camera = camera
        self.style = style or RenderStyle()
        H, W = camera.height, camera.width
        self._grey = np.empty((H, W), np.uint8)
        self._bgr = np.empty((H, W, 3), np.uint8) if self.style.color == "bgr" else None
        self._noise = np.empty((H, W), np.float32) if self.style.noise_sigma > 0 else None
        self._xs = np.arange(W, dtype=np.float64)
        self._ys = np.arange(H, dtype=np.float64)[:, None]
        self._xr = np.arange(max(H, W), dtype=np.float64)
        if camera.has_distortion:
            self._H = None
        else:   # [U, V, Z_C] = K [r1 r2 t] [x, y, 1]  (plane z = 0)
            Rt = np.column_stack([camera.R_CW[:, 0], camera.R_CW[:, 1], camera.t_C])
            self._H = (camera.K @ Rt).tolist()
        self._f = math.sqrt(camera.fx * camera.fy)
        bg, M = float(self.style.background), float(self.style.marker)
        self._B = M - bg                               # may be < 0 (dark marker)
        self._Bxs = self._B * self._xs
        self._Bys = self._B * self._ys
        self._bg0 = bg + 0.5                           # + 0.5: round on the uint8 cast
        self._lo, self._hi = min(bg, M), max(bg, M) + 0.5
        self._rng = np.random.default_rng(0)
        #: true centroid [px] of the marker drawn by the last call (mean of the sample images)
        self.last_marker_uv_px = np.full(2, np.nan)

    def reset(self, rng: np.random.Generator) -> None:
        """Use ``rng`` for the noise from now on."""
        self._rng = rng

    # ------------------------------------------------------------------ public
    def render(self, p_WE_samples: np.ndarray, *, links_W: np.ndarray | None = None,
               target_px: np.ndarray | None = None, draw_marker: bool = True,
               salt_pepper: float | None = None) -> np.ndarray:
        """A frame with the marker at the plane points ``p_WE_samples`` (k, 2) [m].

        ``links_W`` (n, 2, 2) [m]: segment end points in the plane;
        ``target_px`` (2,) [px]: the reference drawn as a small cross;
        ``draw_marker = False`` renders an occluded marker; ``salt_pepper``
        overrides the style's fraction.  Samples behind the camera are skipped.
        """
        P = np.asarray(p_WE_samples, dtype=float)
        if P.ndim == 1:
            P = P[None, :]
        if P.ndim != 2 or P.shape[1] != 2 or P.shape[0] < 1:
            raise ParameterError(f"p_WE_samples with shape {np.shape(p_WE_samples)} is not allowed: "
                                 "expected (k, 2) [m], k >= 1")
        samples = self._project_samples(P) if draw_marker else []
        return self._compose(samples, self._links_px(links_W), target_px, salt_pepper)

    def render_px(self, uv_samples_px: np.ndarray | None, radius_px, *, links_px=None,
                  target_px=None, salt_pepper: float | None = None) -> np.ndarray:
        """Image-space rendering: marker samples ``(k, 2)`` [px] of radius ``radius_px`` [px].

        ``uv_samples_px = None`` draws no marker; samples with NaN coordinates are skipped.
        """
        samples = []
        if uv_samples_px is not None:
            uv = np.atleast_2d(np.asarray(uv_samples_px, dtype=float))
            if uv.ndim != 2 or uv.shape[1] != 2:
                raise ParameterError(f"uv_samples_px with shape {np.shape(uv_samples_px)} is not allowed: "
                                     "expected (k, 2) image points [px]")
            r = np.broadcast_to(np.asarray(radius_px, dtype=float), (uv.shape[0],))
            samples = [(u, v, rr) for (u, v), rr in zip(uv.tolist(), r.tolist())
                       if math.isfinite(u) and math.isfinite(v) and math.isfinite(rr) and rr > 0]
        links = None if links_px is None else np.asarray(links_px, dtype=float).reshape(-1, 4).tolist()
        return self._compose(samples, links, target_px, salt_pepper)

    # ------------------------------------------------------------------ internals
    def _project_samples(self, P: np.ndarray) -> list[tuple[float, float, float]]:
        """``(u, v, r_px)`` of each sample in front of the camera."""
        rm = self.style.marker_radius_m
        out = []
        if self._H is not None:          # no distortion: plane homography, scalar math
            (h00, h01, h02), (h10, h11, h12), (h20, h21, h22) = self._H
            for x, y in P.tolist():
                z = h20 * x + h21 * y + h22
                if z > 0.0:
                    out.append(((h00 * x + h01 * y + h02) / z, (h10 * x + h11 * y + h12) / z,
                                rm * self._f / z))
            return out
        uv = self.camera.project(P)
        r = rm * self.camera.scale_px_per_m(P)
        for (u, v), rr in zip(uv.tolist(), r.tolist()):
            if math.isfinite(u) and math.isfinite(v) and math.isfinite(rr):
                out.append((u, v, rr))
        return out

    def _compose(self, samples, links_px, target_px, salt_pepper) -> np.ndarray:
        st = self.style
        img = self._grey
        img.fill(st.background)
        plain = True
        if links_px is not None:
            H, W = img.shape
            m = st.link_width_px + 2.0     # beyond the line's half width, caps and anti-aliasing
            for ax, ay, bx, by in links_px:
                if math.isfinite(ax) and math.isfinite(ay) and math.isfinite(bx) and math.isfinite(by):
                    plain = False          # drawn (even if it misses the frame, as before)
                    if _meets_rect(ax, ay, bx, by, -m, -m, W - 1.0 + m, H - 1.0 + m):
                        cv2.line(img, _fix2(ax, ay), _fix2(bx, by), st.links, st.link_width_px, cv2.LINE_AA,
                                 _SHIFT)
        if target_px is not None:
            t = np.asarray(target_px, dtype=float).ravel()
            if t.shape != (2,):
                raise ParameterError(f"target_px = {target_px!r} is not allowed: expected (u, v) [px]")
            if np.all(np.isfinite(t)):
                d = st.target_arm_px
                cv2.line(img, _fix(t - (d, 0)), _fix(t + (d, 0)), st.target, 1, cv2.LINE_AA, _SHIFT)
                cv2.line(img, _fix(t - (0, d)), _fix(t + (0, d)), st.target, 1, cv2.LINE_AA, _SHIFT)
                plain = False
        if len(samples) == 1 and plain:
            u, v, r = samples[0]
            self._draw_one(u, v, r)
            self.last_marker_uv_px = np.array([u, v])
        elif samples:
            self._draw_disc(samples, plain)
            k = len(samples)
            self.last_marker_uv_px = np.array([sum(s[0] for s in samples) / k,
                                               sum(s[1] for s in samples) / k])
        else:
            self.last_marker_uv_px = np.full(2, np.nan)
        if self._noise is not None:
            self._rng.standard_normal(dtype=np.float32, out=self._noise)
            cv2.scaleAdd(self._noise, st.noise_sigma, img.astype(np.float32), self._noise)
            np.clip(self._noise, 0.0, 255.0, out=self._noise)
            np.rint(self._noise, out=self._noise)
            img[...] = self._noise
        sp = st.salt_pepper if salt_pepper is None else salt_pepper
        if sp > 0.0:
            n = int(self._rng.binomial(img.size, sp))
            if n:
                idx = self._rng.integers(0, img.size, n)
                flat = img.reshape(-1)
                flat[idx[: n // 2]] = 0
                flat[idx[n // 2:]] = 255
        if self._bgr is not None:
            cv2.cvtColor(img, cv2.COLOR_GRAY2BGR, dst=self._bgr)
            return self._bgr
        return img

    def _links_px(self, links_W) -> list | None:
        """Segments ``[(u0, v0, u1, v1), ...]`` [px] of ``links_W`` (n, 2, 2) [m] (NaN behind the camera)."""
        if links_W is None:
            return None
        L = np.asarray(links_W, dtype=float)
        if L.ndim != 3 or L.shape[1:] != (2, 2):
            raise ParameterError(f"links_W with shape {np.shape(links_W)} is not allowed: "
                                 "expected (n, 2, 2) segment end points [m]")
        if self._H is None:
            return self.camera.project(L.reshape(-1, 2)).reshape(-1, 4).tolist()
        (h00, h01, h02), (h10, h11, h12), (h20, h21, h22) = self._H
        out = []
        nan = math.nan
        for x0, y0, x1, y1 in L.reshape(-1, 4).tolist():
            z0 = h20 * x0 + h21 * y0 + h22
            z1 = h20 * x1 + h21 * y1 + h22
            if z0 > 0.0 and z1 > 0.0:
                out.append(((h00 * x0 + h01 * y0 + h02) / z0, (h10 * x0 + h11 * y0 + h12) / z0,
                            (h00 * x1 + h01 * y1 + h02) / z1, (h10 * x1 + h11 * y1 + h12) / z1))
            else:
                out.append((nan, nan, nan, nan))
        return out

    def _draw_one(self, u: float, v: float, r: float) -> None:
        """One disc on a uniform background (the fast path, no blending needed).

        ``bg + (M − bg)·clip(r + ½ − d, 0, 1)`` is written directly as
        ``clip(A − B d, bg, M)`` with ``B = M − bg``, ``A = bg + B (r + ½)``;
        the distances are computed pre-scaled by B (``_Bxs = B·x``).
        """
        H, W = self._grey.shape
        R = r + 1.0
        x0 = int(u - R)                     # floor for u − R >= 0; clipped below
        y0 = int(v - R)
        x1 = int(u + R) + 2
        y1 = int(v + R) + 2
        x0 = x0 if x0 > 0 else 0
        y0 = y0 if y0 > 0 else 0
        x1 = x1 if x1 < W else W
        y1 = y1 if y1 < H else H
        if x1 <= x0 or y1 <= y0:
            return
        B, lo, hi = self._B, self._lo, self._hi
        d = np.hypot(self._Bxs[x0:x1] - B * u, self._Bys[y0:y1] - B * v)     # |B|·d
        if B > 0:
            np.subtract(self._bg0 + B * (r + 0.5), d, out=d)
        else:
            np.add(d, self._bg0 + B * (r + 0.5), out=d)
        np.maximum(d, lo, out=d)
        np.minimum(d, hi, out=d)
        self._grey[y0:y1, x0:x1] = d

    def _draw_disc(self, samples, plain: bool) -> None:
        """Blend the blur-averaged analytic coverage of the discs into the grey buffer."""
        H, W = self._grey.shape
        if len(samples) == 1:
            u, v, r = samples[0]
            umin = umax = u
            vmin = vmax = v
            R = r + 1.0
        else:
            us, vs, rs = zip(*samples)
            umin, umax, vmin, vmax, R = min(us), max(us), min(vs), max(vs), max(rs) + 1.0
        x0 = max(int(math.floor(umin - R)), 0)
        x1 = min(int(math.ceil(umax + R)) + 1, W)
        y0 = max(int(math.floor(vmin - R)), 0)
        y1 = min(int(math.ceil(vmax + R)) + 1, H)
        if x1 <= x0 or y1 <= y0:
            return
        patch = self._grey[y0:y1, x0:x1]
        k = len(samples)
        S = np.array(samples)
        # d = |(x, y) − (u, v)| for every sample at once, from the separable squares (sqrt of the
        # sum instead of hypot: it can differ in the last bit, which changed no pixel of 20,000
        # random blurred frames); then the coverage clip(r + ½ − d, 0, 1), averaged in sample order
        dx = np.subtract.outer(S[:, 0], self._xr[x0:x1])
        dx *= dx
        dy = np.subtract.outer(S[:, 1], self._xr[y0:y1])
        dy *= dy
        d = np.add(dx[:, None, :], dy[:, :, None])
        np.sqrt(d, out=d)
        np.subtract((S[:, 2] + 0.5)[:, None, None], d, out=d)
        np.maximum(d, 0.0, out=d)
        np.minimum(d, 1.0, out=d)
        cov = d[0] if k == 1 else np.add.reduce(d, axis=0)
        if k > 1:
            cov *= 1.0 / k
        out = patch.astype(np.float64)
        blend = float(self.style.marker) - out
        blend *= cov
        out += blend
        out += 0.5
        patch[...] = out


def _meets_rect(ax: float, ay: float, bx: float, by: float, x0: float, y0: float, x1: float,
                y1: float) -> bool:
    """Whether the segment ``a–b`` meets the rectangle ``[x0, x1] × [y0, y1]`` (Liang–Barsky)."""
    dx, dy = bx - ax, by - ay
    lo, hi = 0.0, 1.0
    for p, q in ((-dx, ax - x0), (dx, x1 - ax), (-dy, ay - y0), (dy, y1 - ay)):
        if p == 0.0:
            if q < 0.0:
                return False
        else:
            r = q / p
            if p < 0.0:
                if r > hi:
                    return False
                if r > lo:
                    lo = r
            else:
                if r < lo:
                    return False
                if r < hi:
                    hi = r
    return True


def _fix2(x: float, y: float) -> tuple[int, int]:
    """A point [px] as cv2 fixed-point integers with ``_SHIFT`` fractional bits."""
    return (int(round(x * _ONE)), int(round(y * _ONE)))


def _fix(p) -> tuple[int, int]:
    """A point [px] as cv2 fixed-point integers with ``_SHIFT`` fractional bits."""
    return (int(round(float(p[0]) * _ONE)), int(round(float(p[1]) * _ONE)))
