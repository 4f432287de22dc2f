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

Links (width ``link_width_px``) and the target cross (width 1 px) are
capsules with the same kind of coverage, ``clip(w/2 + ½ − d, 0, 1)`` with
``d`` the distance to the segment, blended in order before the marker, at grey
levels (default 48) below the tracker's default weight floor (half-way between
the background estimate and the threshold 128, ≈ 72), so they create no
candidate blob and add no weight to the centroid.  Noise: additive Gaussian
``σ`` [grey levels], then optional salt-and-pepper (a fraction of pixels set to
0 or 255), both from the generator given to :meth:`Renderer.reset` (seeded runs
are reproducible).

The pixel loops are compiled kernels (:mod:`camera.kernels`; a ``square``
frame with 3 blur samples and 6 links takes about 8 µs, the call included).  The
returned frame is an internal buffer reused by the next call (no
allocation per frame): copy it if you keep it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from camera.kernels import render_grey, render_plane
from camera.pinhole import PinholeCamera
from vsbase.errors import ParameterError
from vsbase.params import check_choice, check_int, check_nonnegative, check_positive, check_range

__all__ = ["RenderStyle", "Renderer"]

_NO_POINTS = np.empty((0, 2))
_NO_LINKS = np.empty((0, 2, 2))
_NO_SEGMENTS = np.empty((0, 6))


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
        if camera.has_distortion:
            self._H = None
        else:   # [U, V, Z_C] = K [r1 r2 t] [x, y, 1]  (plane z = 0)
            Rt = np.column_stack([camera.R_CW[:, 0], camera.R_CW[:, 1], camera.t_C])
            self._H = camera.K @ Rt
        self._f = math.sqrt(camera.fx * camera.fy)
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
        if self._H is None:          # distortion: project in Python, draw in pixels
            samples = self._project_samples(P) if draw_marker else []
            return self._compose(samples, self._links_px(links_W), target_px, salt_pepper)
        st = self.style
        L = _NO_LINKS if links_W is None else np.asarray(links_W, dtype=float)
        if L.ndim != 3 or L.shape[1:] != (2, 2):
            raise ParameterError(f"links_W with shape {np.shape(links_W)} is not allowed: "
                                 "expected (n, 2, 2) segment end points [m]")
        extra = _NO_SEGMENTS if target_px is None else self._target_segments(target_px)
        uv = np.empty(2)
        render_plane(self._grey, st.background, self._H, st.marker_radius_m * self._f,
                     P if draw_marker else _NO_POINTS, L, float(st.links), 0.5 * st.link_width_px, extra,
                     float(st.marker), uv)
        self.last_marker_uv_px = uv
        return self._finish(salt_pepper)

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
        """``(u, v, r_px)`` of each sample in front of the camera (the camera with distortion)."""
        rm = self.style.marker_radius_m
        out = []
        uv = self.camera.project(P)
        r = rm * self.camera.scale_px_per_m(P)
        for (u, v), rr in zip(uv.tolist(), r.tolist()):
            if math.isfinite(u) and math.isfinite(v) and math.isfinite(rr):
                out.append((u, v, rr))
        return out

    def _compose(self, samples, links_px, target_px, salt_pepper) -> np.ndarray:
        st = self.style
        img = self._grey
        segs = []
        if links_px is not None:
            g, w = float(st.links), 0.5 * st.link_width_px
            segs = [(ax, ay, bx, by, g, w) for ax, ay, bx, by in links_px]
        if target_px is not None:
            segs += self._target_segments(target_px).tolist()
        segments = np.array(segs, dtype=float).reshape(-1, 6)
        disc = np.array(samples, dtype=float).reshape(-1, 3)
        render_grey(img, st.background, segments, disc, float(st.marker))
        k = len(samples)
        if k == 1:
            self.last_marker_uv_px = disc[0, :2].copy()
        elif k:
            self.last_marker_uv_px = np.array([sum(s[0] for s in samples) / k,
                                               sum(s[1] for s in samples) / k])
        else:
            self.last_marker_uv_px = np.full(2, np.nan)
        return self._finish(salt_pepper)

    def _target_segments(self, target_px) -> np.ndarray:
        """The target cross as two pixel segments (rows of :func:`camera.kernels.render_grey`)."""
        t = np.asarray(target_px, dtype=float).ravel()
        if t.shape != (2,):
            raise ParameterError(f"target_px = {target_px!r} is not allowed: expected (u, v) [px]")
        u, v = t.tolist()
        d, g = self.style.target_arm_px, float(self.style.target)
        return np.array([(u - d, v, u + d, v, g, 0.5), (u, v - d, u, v + d, g, 0.5)])

    def _finish(self, salt_pepper) -> np.ndarray:
        """Noise, salt-and-pepper and the colour conversion of the drawn grey frame."""
        st = self.style
        img = self._grey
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
        """Segments ``[(u0, v0, u1, v1), ...]`` [px] of ``links_W`` (n, 2, 2) [m] (NaN behind the camera;
        the camera with distortion)."""
        if links_W is None:
            return None
        L = np.asarray(links_W, dtype=float)
        if L.ndim != 3 or L.shape[1:] != (2, 2):
            raise ParameterError(f"links_W with shape {np.shape(links_W)} is not allowed: "
                                 "expected (n, 2, 2) segment end points [m]")
        return self.camera.project(L.reshape(-1, 2)).reshape(-1, 4).tolist()
