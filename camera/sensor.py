"""The synthetic camera sensor: render + track, or ground truth, with fault injection.

:class:`CameraSensor` implements the ``Sensor`` protocol of
``vservo/contracts.py``::

    frame_period_s, exposure_s, latency_s, blur_samples   (attributes)
    reset(rng)
    capture(t_s, p_WE_samples (k, 2) [m]) -> vsbase.measurement.Measurement

``t_s`` is the end of the exposure and becomes ``Measurement.t_capture_s``;
the runner delivers the measurement at ``t_s + latency_s``.  Before a capture
the runner may set ``sensor.links_W`` ((n, 2, 2) segment end points [m]) and
``sensor.target_px`` ((2,) [px]) to have them drawn; both default to None.

With ``render=False`` ("ground truth" mode) no image is made: the feature is
the exact image of the marker (the mean of the sample images, as the blurred
disc's centroid), still invalid (NaN) when it is behind the camera or outside
the image, occluded or dropped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from camera.pinhole import PinholeCamera
from camera.render import Renderer, RenderStyle
from camera.tracker import Tracker
from vsbase.errors import ParameterError
from vsbase.measurement import Measurement
from vsbase.params import check_finite, check_int, check_range

__all__ = ["FrameFaults", "CameraSensor"]

_NAN2 = np.array([np.nan, np.nan])
_NAN2.setflags(write=False)


@dataclass(frozen=True)
class FrameFaults:
    """Injected camera faults.

    Parameters
    ----------
    drop_prob : float
        Probability in [0, 1) that a frame is lost (reported invalid,
        reason ``"dropped frame"``, no image), drawn from the sensor's rng.
    occlusions_s : tuple of (t0, t1)
        Capture-time windows [s], ``t0 <= t_s < t1``, in which the marker is
        not drawn (the tracker then reports it missing; ground-truth mode
        reports ``"occluded"``).
    salt_pepper : float
        Fraction in [0, 1) of pixels forced to 0/255 in every rendered frame.
    """

    drop_prob: float = 0.0
    occlusions_s: tuple[tuple[float, float], ...] = ()
    salt_pepper: float = 0.0

    def __post_init__(self) -> None:
        check_range("drop_prob", self.drop_prob, 0.0, 1.0, hi_open=True)
        check_range("salt_pepper", self.salt_pepper, 0.0, 1.0, hi_open=True)
        windows = []
        for i, w in enumerate(self.occlusions_s):
            try:
                t0, t1 = w
            except (TypeError, ValueError):
                raise ParameterError(f"occlusions_s[{i}] = {w!r} is not allowed: expected (t0, t1) [s]") \
                    from None
            t0 = check_finite(f"occlusions_s[{i}][0]", t0)
            t1 = check_finite(f"occlusions_s[{i}][1]", t1)
            if t1 <= t0:
                raise ParameterError(f"occlusions_s[{i}] = {w!r} is not allowed: expected t0 < t1")
            windows.append((t0, t1))
        object.__setattr__(self, "occlusions_s", tuple(windows))

    def occluded(self, t_s: float) -> bool:
        """True when ``t_s`` lies in an occlusion window."""
        return any(t0 <= t_s < t1 for t0, t1 in self.occlusions_s)


def _all_finite(P: np.ndarray) -> bool:
    if P.size > 16:
        return bool(np.isfinite(P).all())
    for v in P.flat:
        if not math.isfinite(v):
            return False
    return True


class CameraSensor:
    """Synthetic camera + tracker satisfying ``vservo.contracts.Sensor``.

    Parameters
    ----------
    camera : PinholeCamera
        Supplies ``frame_period_s = 1/fps``, ``exposure_s`` and ``latency_s``.
    renderer : Renderer, optional
        Default ``Renderer(camera, style)``.
    tracker : Tracker, optional
        Default ``Tracker()``.
    blur_samples : int
        Positions the runner samples over the exposure (>= 1).  The runner
        may pass fewer (duplicates merged, one sample for a zero exposure):
        :meth:`capture` accepts any ``k >= 1`` and averages the marker over them.
    render : bool
        False: ground-truth mode (no image, exact projection).
    style : RenderStyle, optional
        Used when ``renderer`` is None (marker radius, grey levels, noise).
    faults : FrameFaults
    keep_frame : bool
        Attach a copy of the rendered image to each Measurement (``frame``).
    """

    def __init__(self, camera: PinholeCamera, renderer: Renderer | None = None,
                 tracker: Tracker | None = None, *, blur_samples: int = 1, render: bool = True,
                 style: RenderStyle | None = None, faults: FrameFaults | None = None,
                 keep_frame: bool = True):
        if not isinstance(camera, PinholeCamera):
            raise ParameterError(f"camera = {camera!r} is not allowed: expected a PinholeCamera")
        check_int("blur_samples", blur_samples, 1, 1000)
        if renderer is not None and renderer.camera is not camera:
            raise ParameterError("renderer is not allowed: it was built for another camera")
        if faults is not None and not isinstance(faults, FrameFaults):
            raise ParameterError(f"faults = {faults!r} is not allowed: expected a FrameFaults")
        self.camera = camera
        self.frame_period_s = 1.0 / camera.fps
        self.exposure_s = camera.exposure_s
        self.latency_s = camera.latency_s
        self.blur_samples = int(blur_samples)
        self.render = bool(render)
        self.renderer = renderer or Renderer(camera, style)
        self.tracker = tracker or Tracker()
        self.faults = faults or FrameFaults()
        self.keep_frame = bool(keep_frame)
        #: optional (n, 2, 2) link segments [m] and target [px] drawn in the next frames
        self.links_W: np.ndarray | None = None
        self.target_px: np.ndarray | None = None
        #: true feature [px] of the last capture (mean of the sample projections)
        self.last_true_uv_px = _NAN2
        self._rng = np.random.default_rng(0)

    def reset(self, rng: np.random.Generator) -> None:
        """Seed the noise and faults with ``rng`` and forget the tracker's state."""
        if not isinstance(rng, np.random.Generator):
            raise ParameterError(f"rng = {rng!r} is not allowed: expected a numpy Generator")
        self._rng = rng
        self.renderer.reset(rng)
        self.tracker.reset()
        self.last_true_uv_px = _NAN2

    def true_uv_px(self, p_WE_samples: np.ndarray) -> np.ndarray:
        """Exact image [px] of the marker: the mean of the sample images in front of the camera
        (NaN if none) — the centroid of the blurred marker the renderer draws."""
        su = sv = 0.0
        k = 0
        project = self.camera.project_xy
        for x, y in np.asarray(p_WE_samples, dtype=float).reshape(-1, 2).tolist():
            u, v = project(x, y)
            if u == u:   # not NaN: in front of the camera
                su += u
                sv += v
                k += 1
        return np.array([su / k, sv / k]) if k else _NAN2

    def capture(self, t_s: float, p_WE_samples: np.ndarray) -> Measurement:
        """One frame: ``p_WE_samples`` (k, 2) [m] are the positions over the exposure."""
        P = np.asarray(p_WE_samples, dtype=float)
        if P.ndim == 1:
            P = P[None, :]
        if P.ndim != 2 or P.shape[1] != 2 or P.shape[0] < 1 or not _all_finite(P):
            raise ParameterError(f"p_WE_samples with shape {np.shape(p_WE_samples)} is not allowed: "
                                 "expected finite (k, 2) positions [m], k >= 1")
        t_s = float(t_s)
        faults = self.faults
        if faults.drop_prob > 0.0 and self._rng.random() < faults.drop_prob:
            self.last_true_uv_px = _NAN2
            return Measurement(t_capture_s=t_s, uv_px=_NAN2, valid=False, reason="dropped frame")
        occluded = bool(faults.occlusions_s) and faults.occluded(t_s)
        if not self.render:
            uv = self.true_uv_px(P)
            self.last_true_uv_px = uv
            if occluded:
                return Measurement(t_s, _NAN2, False, "occluded")
            u, v = uv.tolist()
            if not math.isfinite(u):
                return Measurement(t_s, _NAN2, False, "marker behind the camera")
            if not self.camera.sees(u, v):
                return Measurement(t_s, _NAN2, False,
                                   f"marker out of view (u, v = {uv[0]:.1f}, {uv[1]:.1f} px)")
            return Measurement(t_s, uv, True)
        frame = self.renderer.render(P, links_W=self.links_W, target_px=self.target_px,
                                     draw_marker=not occluded,
                                     salt_pepper=faults.salt_pepper or None)
        self.last_true_uv_px = (self.true_uv_px(P) if occluded
                                else self.renderer.last_marker_uv_px)
        res = self.tracker.track(frame)
        reason = res.reason
        if occluded and not res.valid:
            reason += " [fault: occluded]"
        return Measurement(t_capture_s=t_s, uv_px=res.uv_px, valid=res.valid, reason=reason,
                           frame=frame.copy() if self.keep_frame else None)
