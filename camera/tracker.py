"""Marker tracker: threshold, connected components, grey-weighted image-moment centroid.

Per frame:

1. Search region: a ``(2·roi_half_px + 1)²`` window centred on the last
   valid position, or the whole frame when the marker was lost (or on the
   first frame).  A failed ROI search is retried on the full frame in the same
   frame (re-acquisition).
2. Binary threshold (fixed, or Otsu clamped to ``>= otsu_min``); for a dark
   marker the region is inverted first (``255 − I``), so everything below
   reads as "bright".
3. Connected components (8-connected).  Components of at most
   ``speck_area_px`` pixels are ignored (salt noise).  Validity: no candidate
   → ``"no blob"``; more than one → ``"several candidates"``; area outside
   ``[min_area_px, max_area_px]`` → ``"blob too small"`` / ``"blob too
   large"``; touching the image border → ``"blob touches the image border"``
   (a partly visible marker has a biased centroid).  An invalid frame is
   reported with its reason and NaN coordinates, never filled in.
4. Sub-pixel centroid of the grey weights ``w = max(I − f, 0)`` over the blob's
   bounding box padded by ``pad_px`` (other components zeroed):

   .. math::  u = m_{10}/m_{00},\\quad v = m_{01}/m_{00},\\qquad
              m_{pq} = \\sum_{x,y} x^p y^q\\, w(x, y)

   with OpenCV pixel-centre coordinates (integer values at pixel centres).
   The floor ``f`` defaults to half-way between the background estimate (mean
   of the below-threshold pixels of the search region, refreshed on every
   full-frame search and every 32 frames) and the threshold, so that links
   and the target, drawn darker than ``f``, add no weight.  Measured with the
   renderer (r = 4–5 px): ≈ 0.01 px RMS without noise and with σ = 2 grey
   levels.
   ``weighting="binary"`` uses the plain blob centroid instead (quantised:
   ~0.1 px errors).

Steps 2–4 run in one compiled kernel (:func:`camera.kernels.track_region`)
or, with ``backend="opencv"``, in OpenCV (``cv2.connectedComponentsWithStats``
and ``cv2.moments``); ``tests/camera/test_kernels.py`` checks that the two
agree.  OpenCV does the colour conversion, the inversion, the median filter and
the Otsu threshold in both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np

from camera.kernels import (
    IMAGE_BORDER,
    NO_BLOB,
    NO_PIXELS,
    ROI_BORDER,
    SEVERAL,
    TOO_LARGE,
    TOO_SMALL,
    VALID,
    blob_verdict,
    track_region,
)
from vsbase.errors import ParameterError
from vsbase.measurement import Measurement
from vsbase.params import check_choice, check_int, check_nonnegative, check_positive

__all__ = ["TrackerParams", "TrackResult", "Tracker"]

_NAN2 = np.array([np.nan, np.nan])
_NAN2.setflags(write=False)
#: _FLOOR_LUTS[f][i] = max(i − f, 0): the grey weights for floor f (the OpenCV backend)
_FLOOR_LUTS = np.clip(np.arange(256)[None, :] - np.arange(256)[:, None], 0, 255).astype(np.uint8)
_BG_REFRESH = 32
_U8 = np.dtype(np.uint8)


@dataclass(frozen=True)
class TrackerParams:
    """Tracker settings.

    Parameters
    ----------
    polarity : {"bright", "dark"}
        Bright marker on a darker background (default) or the reverse.
    threshold_mode : {"fixed", "otsu"}
    threshold : int
        Fixed threshold [grey level]; a pixel is marker when ``I > threshold``
        (``I < threshold`` for a dark marker).
    otsu_min : int
        Lower clamp of the Otsu threshold (after inversion for a dark marker),
        so that a frame of background noise gives "no blob".
    min_area_px, max_area_px : float
        Plausible blob area [px²].
    speck_area_px : int
        Components of at most this many pixels are ignored (0: none ignored).
    roi_half_px : int
        Half-size of the search window around the last position [px];
        0 searches the full frame every time.
    weighting : {"grey", "binary"}
    weight_floor : float or None
        Fixed floor ``f`` of the grey weights [grey level, after inversion
        for a dark marker]; None = automatic (see module docstring).
    pad_px : int
        Padding of the blob's bounding box for the grey centroid [px].
    reject_border : bool
        Report a blob touching the image border as invalid.
    median_px : int
        Aperture of a median filter applied to the searched region first (0: none;
        3 or 5 remove salt-and-pepper noise at the cost of a small edge bias).
    backend : {"compiled", "opencv"}
        Who labels the blobs and takes the centroid: the compiled kernel
        (:func:`camera.kernels.track_region`, the default) or OpenCV
        (``cv2.threshold``, ``cv2.connectedComponentsWithStats``, ``cv2.LUT`` and
        ``cv2.moments``).  Both give the same verdicts and centroids (to 1e-9 px,
        ``tests/camera/test_kernels.py``); the kernel is faster (6 against 25 µs a frame).
    """

    polarity: str = "bright"
    threshold_mode: str = "fixed"
    threshold: int = 128
    otsu_min: int = 64
    min_area_px: float = 4.0
    max_area_px: float = 5000.0
    speck_area_px: int = 2
    roi_half_px: int = 16
    weighting: str = "grey"
    weight_floor: float | None = None
    pad_px: int = 2
    reject_border: bool = True
    median_px: int = 0
    backend: str = "compiled"

    def __post_init__(self) -> None:
        check_choice("polarity", self.polarity, ("bright", "dark"))
        check_choice("threshold_mode", self.threshold_mode, ("fixed", "otsu"))
        check_int("threshold", self.threshold, 0, 254)
        check_int("otsu_min", self.otsu_min, 0, 254)
        check_positive("min_area_px", self.min_area_px)
        check_positive("max_area_px", self.max_area_px)
        if self.max_area_px < self.min_area_px:
            raise ParameterError(f"max_area_px = {self.max_area_px!r} is not allowed: expected "
                                 f">= min_area_px = {self.min_area_px!r}")
        check_int("speck_area_px", self.speck_area_px, 0, 1000)
        check_int("roi_half_px", self.roi_half_px, 0, 1 << 14)
        check_choice("weighting", self.weighting, ("grey", "binary"))
        if self.weight_floor is not None:
            check_nonnegative("weight_floor", self.weight_floor)
        check_int("pad_px", self.pad_px, 0, 64)
        check_choice("reject_border", self.reject_border, (True, False))
        check_choice("median_px", self.median_px, (0, 3, 5))
        check_choice("backend", self.backend, ("compiled", "opencv"))


class TrackResult(NamedTuple):
    """The tracker's verdict on one frame (an immutable named tuple: cheap to create).

    Attributes
    ----------
    uv_px : ndarray (2,)
        Centroid [px] (OpenCV pixel centres); NaN when invalid.
    valid : bool
    reason : str
        "" when valid, else starts with one of "no blob", "several
        candidates", "blob too small", "blob too large", "blob touches the
        image border", "no marker pixels".
    area_px : int
        Area of the chosen blob [px²] (0 when none).
    threshold : float
        Threshold used [grey level].
    search : str
        "roi" or "full": where the blob was searched last.
    """

    uv_px: np.ndarray
    valid: bool
    reason: str = ""
    area_px: int = 0
    threshold: float = float("nan")
    search: str = "full"

    def to_measurement(self, t_capture_s: float, frame: np.ndarray | None = None) -> Measurement:
        """The shared :class:`vsbase.measurement.Measurement` record of this result."""
        return Measurement(t_capture_s=t_capture_s, uv_px=self.uv_px, valid=self.valid,
                           reason=self.reason, frame=frame)


class Tracker:
    """Stateful marker tracker (the state is the last valid position, for the ROI)."""

    def __init__(self, params: TrackerParams | None = None):
        if params is not None and not isinstance(params, TrackerParams):
            raise ParameterError(f"params = {params!r} is not allowed: expected a TrackerParams")
        self.params = params or TrackerParams()
        self._last: tuple[float, float] | None = None
        self._roi_half = self.params.roi_half_px
        self._dark = self.params.polarity == "dark"
        #: threshold applied after the inversion of a dark-marker region
        self._T = self.params.threshold if not self._dark else 255 - self.params.threshold
        self._bg: float | None = None
        self._bg_age = 0
        p = self.params
        #: the kernel's fixed arguments (see camera.kernels.track_region)
        self._setup = np.array([p.reject_border, p.pad_px, p.speck_area_px, p.weighting == "grey"], dtype=np.int64)
        self._crit = np.array([p.min_area_px, p.max_area_px, -1.0 if p.weight_floor is None else p.weight_floor])
        self._cand = np.empty(64, dtype=np.int64)
        self._found = (math.nan, math.nan)   # the last valid position found by _search

    def reset(self) -> None:
        """Forget the last position: the next frame is searched in full."""
        self._last = None
        self._bg = None

    def track(self, frame: np.ndarray) -> TrackResult:
        """Find the marker in ``frame`` ((H, W) or (H, W, 3) BGR, uint8)."""
        if type(frame) is not np.ndarray or frame.dtype is not _U8 or not (
                frame.ndim == 2 or (frame.ndim == 3 and frame.shape[2] in (1, 3, 4))) or frame.size == 0:
            if not (isinstance(frame, np.ndarray) and frame.dtype == np.uint8 and frame.size > 0
                    and frame.ndim in (2, 3) and (frame.ndim == 2 or frame.shape[2] in (1, 3, 4))):
                raise ParameterError(
                    f"frame with shape {getattr(frame, 'shape', None)} and dtype "
                    f"{getattr(frame, 'dtype', None)} is not allowed: expected uint8 (H, W) or "
                    "(H, W, 3)")
        H, W = frame.shape[:2]
        last = self._last
        if last is not None and self._roi_half > 0:
            h = self._roi_half
            uc, vc = int(last[0] + 0.5), int(last[1] + 0.5)     # round (positions are >= -0.5)
            x0 = uc - h if uc > h else 0
            y0 = vc - h if vc > h else 0
            x1 = min(uc + h + 1, W)
            y1 = min(vc + h + 1, H)
            if x1 > x0 and y1 > y0:
                res = self._search(frame, x0, x1, y0, y1, W, H, True)
                if res.valid:
                    self._last = self._found
                    return res
        res = self._search(frame, 0, W, 0, H, W, H, False)
        self._last = self._found if res.valid else None
        return res

    @property
    def last_uv_px(self) -> np.ndarray | None:
        """The last valid position [px] (None when lost: the next search is full-frame)."""
        return None if self._last is None else np.array(self._last)

    # ------------------------------------------------------------------ internals
    def _search(self, frame, x0, x1, y0, y1, W, H, roi: bool) -> TrackResult:
        p = self.params
        region = frame[y0:y1, x0:x1]
        if region.ndim == 3:
            code = {1: None, 3: cv2.COLOR_BGR2GRAY, 4: cv2.COLOR_BGRA2GRAY}[region.shape[2]]
            region = region[:, :, 0] if code is None else cv2.cvtColor(region, code)
        if self._dark:
            region = cv2.bitwise_not(region)
        if p.median_px:
            region = cv2.medianBlur(region, p.median_px)
        T = self._T
        if p.threshold_mode == "otsu":
            T = int(cv2.threshold(region, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)[0])
            T = T if T >= p.otsu_min else p.otsu_min
        auto_floor = p.weight_floor is None
        # background estimate: refreshed on full-frame searches and every _BG_REFRESH frames
        new_bg = auto_floor and (not roi or self._bg is None or self._bg_age >= _BG_REFRESH)
        verdict = track_region if p.backend == "compiled" else _track_region_opencv
        status, u, v, area, n_specks, n_cand, bg = verdict(
            region, x0, y0, x1, y1, W, H, roi, T, -1.0 if new_bg or not auto_floor else self._bg,
            self._setup, self._crit, self._cand)
        thr_report = float(T if not self._dark else 255 - T)
        search = "roi" if roi else "full"
        if status == VALID or status == NO_PIXELS:
            if new_bg:
                self._bg, self._bg_age = bg, 0
            self._bg_age += 1
        if status == VALID:
            self._found = (u, v)
            return TrackResult(np.array([u, v]), True, "", area, thr_report, search)
        if status == NO_BLOB:
            reason = "no blob above the threshold"
        elif status == SEVERAL:
            areas = sorted(self._cand[:min(n_cand, self._cand.size)].tolist())[::-1][:5]
            reason = f"several candidates ({n_cand} blobs, areas {areas} px)"
        elif status == TOO_SMALL:
            reason = f"blob too small ({area} px < min_area_px = {p.min_area_px:g})"
        elif status == TOO_LARGE:
            reason = f"blob too large ({area} px > max_area_px = {p.max_area_px:g})"
        elif status == ROI_BORDER:
            reason = "blob touches the ROI border"
        elif status == IMAGE_BORDER:
            reason = "blob touches the image border (partly out of view)"
        else:
            reason = "no marker pixels above the weight floor"
        if n_specks:
            reason += f" ({n_specks} specks of <= {p.speck_area_px} px ignored)"
        return TrackResult(_NAN2, False, reason, area, thr_report, search)


def _track_region_opencv(region, x0, y0, x1, y1, W, H, roi, T, bg, setup, crit, cand_areas) -> tuple:
    """:func:`camera.kernels.track_region` with OpenCV (same arguments, same verdict)."""
    reject_border, pad, speck, grey = (int(v) for v in setup)
    nan = math.nan
    _, binary = cv2.threshold(region, T, 255, cv2.THRESH_BINARY)
    n, labels, stats, cents = cv2.connectedComponentsWithStats(binary, connectivity=8, ltype=cv2.CV_16U)
    areas = stats[1:, cv2.CC_STAT_AREA]
    cand = np.flatnonzero(areas > speck)
    n_specks, n_cand = (n - 1) - cand.size, cand.size
    k = min(n_cand, cand_areas.size)
    cand_areas[:k] = areas[cand[:k]]
    i = int(cand[0]) + 1 if n_cand == 1 else 0
    bx, by, bw, bh, a = stats[i].tolist()
    a = a if n_cand == 1 else 0
    h, w = region.shape
    status = blob_verdict(n_cand, a, bx, by, bw, bh, w, h, x0, y0, x1, y1, W, H, roi, bool(reject_border), crit)
    if status != VALID:
        return status, nan, nan, a, n_specks, n_cand, bg
    if not grey:
        return VALID, float(cents[i, 0]) + x0, float(cents[i, 1]) + y0, a, n_specks, n_cand, bg
    floor = float(crit[2])
    if floor < 0.0:
        if bg < 0.0:
            bg = cv2.mean(region, mask=cv2.bitwise_not(binary))[0]
        floor = 0.5 * (bg + T)
    px0, py0 = max(bx - pad, 0), max(by - pad, 0)
    px1, py1 = min(bx + bw + pad, w), min(by + bh + pad, h)
    # w = max(I - f, 0) through a look-up table (f rounded to a grey level), other blobs zeroed
    wts = cv2.LUT(region[py0:py1, px0:px1], _FLOOR_LUTS[min(max(int(round(floor)), 0), 255)])
    lab = labels[py0:py1, px0:px1]
    wts[(lab != 0) & (lab != i)] = 0
    m = cv2.moments(wts)
    if m["m00"] <= 0.0:
        return NO_PIXELS, nan, nan, a, n_specks, n_cand, bg
    return VALID, (m["m10"] / m["m00"] + px0) + x0, (m["m01"] / m["m00"] + py0) + y0, a, n_specks, n_cand, bg
