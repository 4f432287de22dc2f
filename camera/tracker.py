"""Marker tracker: local-background threshold, connected components, marker selection, grey centroid.

Per frame:

1. Search region: a ``(2·h + 1)²`` window (``h = max(roi_half_px, 3·r)``,
   ``r`` the expected marker radius [px]) centred on the position predicted
   from the last valid frames (constant velocity), or the whole frame when
   there is no prediction (first frame, after a loss).  A search window
   without a valid marker is retried on the full frame in the same frame,
   still with the prediction's gate.
2. Threshold: ``threshold_mode = "local"`` (default) subtracts the local
   background ``B`` and marks ``I − B > local_offset``.  On the full frame ``B``
   is a grey opening with a square larger than the marker
   (``cv2.morphologyEx``), which removes the marker, glints and thin links but
   keeps the slowly varying light; in a search window it is the plane through
   the medians of the window's sides
   (:func:`camera.kernels.subtract_plane_background`);
   ``"fixed"``: ``I > threshold``; ``"otsu"``: Otsu's threshold clamped to
   ``>= otsu_min``.  For a dark marker the region is inverted first (``255 − I``).
3. Connected components (8-connected), components of at most
   ``speck_area_px`` pixels ignored, and the marker *selected* among the
   others (:func:`camera.kernels.select_blob`): plausible area and disc-like
   shape (second moments), close to the prediction (a hard gate of
   ``gate_px`` while tracking: a far blob is never a jump target), the area
   near the marker's (``marker_radius_px``, or learnt from a confident first
   acquisition).  Glints and specks never invalidate a frame that has a
   plausible marker.  At acquisition the most plausible blob wins; two
   equally plausible ones give ``"ambiguous"`` with both positions
   (``init_px`` names the start).  A chosen blob touching the image border is
   invalid (a partly visible marker has a biased centroid).  After a miss the
   prediction coasts for ``coast_frames`` frames before the track is dropped.
   An invalid frame is reported with its reason and NaN coordinates, never
   filled in.
4. Sub-pixel centroid of the grey weights ``w = max(I − f, 0)`` over the blob's
   bounding box padded by ``pad_px`` (other components zeroed):

   .. math::  u = m_{10}/m_{00},\\quad v = m_{01}/m_{00},\\qquad
              m_{pq} = \\sum_{x,y} x^p y^q\\, w(x, y)

   with OpenCV pixel-centre coordinates (integer values at pixel centres).  In
   local mode ``I`` is the background-subtracted image and the floor ``f`` is
   ``local_offset``; otherwise ``f`` defaults to half-way between the
   background estimate (mean of the below-threshold pixels of the search
   region, refreshed on every full-frame search and every 32 frames) and the
   threshold, so that links and the target, drawn darker than ``f``, add no
   weight.  Measured with the renderer (r = 4–5 px): ≈ 0.01 px RMS without
   noise and with σ = 2 grey levels.  ``weighting="binary"`` uses the plain
   blob centroid instead (quantised: ~0.1 px errors).

Steps 3–4 run in one compiled kernel (:func:`camera.kernels.track_region`)
or, with ``backend="opencv"``, in OpenCV (``cv2.connectedComponentsWithStats``
and ``cv2.moments``, the same :func:`~camera.kernels.select_blob`);
``tests/camera/test_kernels.py`` checks that the two agree.  OpenCV does the
colour conversion, the inversion, the median filter, the opening and the Otsu
threshold in both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np

from camera.kernels import (
    AMBIGUOUS,
    CRIT_SIZE,
    IMAGE_BORDER,
    INFO_SIZE,
    NO_BLOB,
    NO_PIXELS,
    NOT_DISC,
    NOT_NEAR,
    ROI_BORDER,
    TOO_LARGE,
    TOO_SMALL,
    VALID,
    select_blob,
    subtract_plane_background,
    track_region,
)
from vsbase.errors import ParameterError
from vsbase.measurement import Measurement
from vsbase.params import check_choice, check_finite, check_int, check_nonnegative, check_positive, check_range

__all__ = ["TrackerParams", "TrackResult", "Tracker"]

_NAN2 = np.array([np.nan, np.nan])
_NAN2.setflags(write=False)
#: _FLOOR_LUTS[f][i] = max(i − f, 0): the grey weights for floor f (the OpenCV backend)
_FLOOR_LUTS = np.clip(np.arange(256)[None, :] - np.arange(256)[:, None], 0, 255).astype(np.uint8)
_BG_REFRESH = 32
_U8 = np.dtype(np.uint8)


@dataclass(frozen=True)
class TrackerParams:
    """Tracker settings (the defaults handle glints, a second marker, uneven light and compression).

    Parameters
    ----------
    polarity : {"bright", "dark"}
        Bright marker on a darker background (default) or the reverse.
    threshold_mode : {"local", "fixed", "otsu"}
        ``"local"`` (default): marker where the image exceeds the local
        background by more than ``local_offset``; ``"fixed"``: ``threshold``;
        ``"otsu"``: Otsu's threshold of the region, clamped to ``>= otsu_min``.
    threshold : int
        Fixed threshold [grey level]; a pixel is marker when ``I > threshold``
        (``I < threshold`` for a dark marker).
    otsu_min : int
        Lower clamp of the Otsu threshold (after inversion for a dark marker),
        so that a frame of background noise gives "no blob".
    local_offset : int
        Local mode: contrast over the local background [grey levels] a marker
        pixel needs (also the floor of the grey weights).
    background_px : int
        Local mode: side of the opening's square [px] (odd); 0 = automatic,
        ``2·ceil(1.5·r) + 3`` for the expected radius ``r``.
    min_area_px, max_area_px : float
        Plausible blob area [px²] (16 px²: a 3×3 glint is never a marker; a marker of radius below
        2.3 px is too small for sub-pixel accuracy anyway).
    speck_area_px : int
        Components of at most this many pixels are ignored (0: none ignored).
    roi_half_px : int
        Least half-size of the search window around the prediction [px];
        0 searches the full frame every time.
    gate_px : float
        While tracking, only a blob whose centroid is within this distance
        [px] of the predicted position can be the marker.
    coast_frames : int
        Frames the prediction survives without a valid marker before the
        track is dropped (then the next frame is an acquisition).
    marker_radius_px : float or None
        Expected marker radius [px] (an experiment knows it: marker radius ×
        scale); None: learnt from the first confident acquisition.
    init_px : (float, float) or None
        Where the marker is in the first frame [px]; the first acquisition
        then only accepts a blob within ``2·gate_px`` of it.
    max_compactness : float
        Largest plausible compactness ``2π(μ20 + μ02)/A`` (1 for a disc,
        1.25 for a 2:1 ellipse, 1.5 for two touching discs).
    area_ratio : float
        With a reference area ``A_ref`` a plausible blob has
        ``A_ref/area_ratio <= A <= A_ref·area_ratio``.
    weighting : {"grey", "binary"}
    weight_floor : float or None
        Fixed floor ``f`` of the grey weights [grey level, after inversion
        for a dark marker and the background subtraction]; None = automatic
        (see module docstring).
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
        ``tests/camera/test_kernels.py``); the kernel is faster.
    """

    polarity: str = "bright"
    threshold_mode: str = "local"
    threshold: int = 128
    otsu_min: int = 64
    local_offset: int = 56
    background_px: int = 0
    min_area_px: float = 16.0
    max_area_px: float = 5000.0
    speck_area_px: int = 2
    roi_half_px: int = 16
    gate_px: float = 12.0
    coast_frames: int = 5
    marker_radius_px: float | None = None
    init_px: tuple[float, float] | None = None
    max_compactness: float = 1.4
    area_ratio: float = 2.0
    weighting: str = "grey"
    weight_floor: float | None = None
    pad_px: int = 2
    reject_border: bool = True
    median_px: int = 0
    backend: str = "compiled"

    def __post_init__(self) -> None:
        check_choice("polarity", self.polarity, ("bright", "dark"))
        check_choice("threshold_mode", self.threshold_mode, ("local", "fixed", "otsu"))
        check_int("threshold", self.threshold, 0, 254)
        check_int("otsu_min", self.otsu_min, 0, 254)
        check_int("local_offset", self.local_offset, 1, 254)
        check_int("background_px", self.background_px, 0, 1001)
        if self.background_px and self.background_px % 2 == 0:
            raise ParameterError(f"background_px = {self.background_px!r} is not allowed: expected 0 "
                                 "(automatic) or an odd number of pixels")
        check_positive("min_area_px", self.min_area_px)
        check_positive("max_area_px", self.max_area_px)
        if self.max_area_px < self.min_area_px:
            raise ParameterError(f"max_area_px = {self.max_area_px!r} is not allowed: expected "
                                 f">= min_area_px = {self.min_area_px!r}")
        check_int("speck_area_px", self.speck_area_px, 0, 1000)
        check_int("roi_half_px", self.roi_half_px, 0, 1 << 14)
        check_positive("gate_px", self.gate_px)
        check_int("coast_frames", self.coast_frames, 0, 10000)
        if self.marker_radius_px is not None:
            check_range("marker_radius_px", self.marker_radius_px, 0.5, 1000.0)
        if self.init_px is not None:
            if len(self.init_px) != 2:
                raise ParameterError(f"init_px = {self.init_px!r} is not allowed: expected [u, v] [px]")
            for i, c in enumerate(self.init_px):
                check_finite(f"init_px[{i}]", c)
        check_range("max_compactness", self.max_compactness, 1.0, 10.0)
        check_range("area_ratio", self.area_ratio, 1.0, 100.0, lo_open=True)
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
        "" when valid, else starts with one of :data:`camera.kernels.TRACK_STATUS`
        ("no blob", "ambiguous", "blob too small", "blob too large", "blob
        touches the image border", "no blob near the predicted position",
        "blob not disc-shaped", "no marker pixels").
    area_px : int
        Area of the chosen blob [px²] (0 when none).
    threshold : float
        Threshold used [grey level] (local mode: the local background at the
        chosen blob, or the region's mean, plus ``local_offset``).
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


_AMBIGUITY_MARGIN = 0.3   #: cost difference below which two blobs are equally plausible (select_blob)
_AREA_EMA = 0.1           #: weight of a new valid frame's area in the learnt reference area


class Tracker:
    """Stateful marker tracker.

    The state: the last valid position and velocity (the prediction and its
    gate), the frames missed since, the reference area of the marker and the
    background estimate of the non-local threshold modes.
    """

    def __init__(self, params: TrackerParams | None = None):
        if params is not None and not isinstance(params, TrackerParams):
            raise ParameterError(f"params = {params!r} is not allowed: expected a TrackerParams")
        self.params = p = params or TrackerParams()
        self._dark = p.polarity == "dark"
        self._local = p.threshold_mode == "local"
        #: threshold applied after the inversion of a dark-marker region
        self._T = p.local_offset if self._local else (p.threshold if not self._dark else 255 - p.threshold)
        #: the kernel's fixed arguments (see camera.kernels.track_region)
        self._setup = np.array([p.reject_border, p.pad_px, p.speck_area_px, p.weighting == "grey"], dtype=np.int64)
        self._crit = np.full(CRIT_SIZE, np.nan)
        self._crit[0], self._crit[1] = p.min_area_px, p.max_area_px
        floor = p.weight_floor if p.weight_floor is not None else (float(p.local_offset) if self._local else -1.0)
        self._crit[2] = floor
        self._crit[7], self._crit[8], self._crit[9] = p.max_compactness, p.area_ratio, _AMBIGUITY_MARGIN
        self._cand = np.empty(64, dtype=np.int64)
        self._info = np.empty(INFO_SIZE)
        self._kernels: dict[int, np.ndarray] = {}
        self._diff = np.empty((0, 0), np.uint8)    # the search window's background-subtracted image
        self._scratch = np.empty(0)
        self.reset()

    def reset(self) -> None:
        """Forget the track (and the learnt marker area): the next frame is an acquisition."""
        p = self.params
        self._last: tuple[float, float] | None = None
        self._vel = (0.0, 0.0)
        self._miss = 0
        self._hint: tuple[float, float] | None = None
        self._init = p.init_px is not None
        self._aref = math.pi * p.marker_radius_px ** 2 if p.marker_radius_px is not None else -1.0
        self._bg: float | None = None
        self._bg_age = 0
        self._found = (math.nan, math.nan)

    @property
    def last_uv_px(self) -> np.ndarray | None:
        """The last valid position [px] while the track lives (None when lost: the next search is
        an acquisition of the full frame)."""
        return None if self._last is None else np.array(self._last)

    @property
    def marker_area_px(self) -> float | None:
        """The reference area of the marker [px²] (given or learnt; None before the first acquisition)."""
        return None if self._aref <= 0.0 else self._aref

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
        p = self.params
        H, W = frame.shape[:2]
        crit = self._crit
        crit[6] = self._aref
        last = self._last
        if last is not None:                       # tracking: constant-velocity prediction, hard gate
            k = self._miss + 1
            pu, pv = last[0] + k * self._vel[0], last[1] + k * self._vel[1]
            # the gate widens only by the distance the speed could be wrong by over the missed frames
            speed = math.hypot(self._vel[0], self._vel[1])
            crit[3], crit[4], crit[5] = pu, pv, p.gate_px + 0.5 * self._miss * speed
        elif self._init:                           # the user's start position
            pu, pv = p.init_px
            crit[3], crit[4], crit[5] = pu, pv, 2.0 * p.gate_px
        elif self._hint is not None:               # after a loss: the last position as a hint, no gate
            pu, pv = self._hint
            crit[3], crit[4], crit[5] = pu, pv, -p.gate_px
        else:
            pu = pv = math.nan
            crit[3] = crit[4] = crit[5] = math.nan
        res = None
        if last is not None and p.roi_half_px > 0:
            h = p.roi_half_px
            if self._aref > 0.0:
                h = max(h, int(3.0 * math.sqrt(self._aref / math.pi)) + 1)
            uc, vc = int(pu + 0.5), int(pv + 0.5)
            x0 = uc - h if uc > h else 0
            y0 = vc - h if vc > h else 0
            x1 = min(uc + h + 1, W)
            y1 = min(vc + h + 1, H)
            if x1 > x0 and y1 > y0 and (x1 - x0 < W or y1 - y0 < H):
                res = self._search(frame, x0, x1, y0, y1, W, H, True)
        if res is None or not res.valid:
            res = self._search(frame, 0, W, 0, H, W, H, False)
        if res.valid:
            u, v = self._found
            if last is not None:
                k = self._miss + 1
                self._vel = ((u - last[0]) / k, (v - last[1]) / k)
            else:
                self._vel = (0.0, 0.0)
            self._last, self._miss, self._init = (u, v), 0, False
            a = float(res.area_px)
            self._aref = a if self._aref <= 0.0 else (1.0 - _AREA_EMA) * self._aref + _AREA_EMA * a
        elif last is not None:
            self._miss += 1
            if self._miss > p.coast_frames:
                self._hint, self._last, self._miss, self._vel = last, None, 0, (0.0, 0.0)
        return res

    # ------------------------------------------------------------------ internals
    def _opening_kernel(self, n: int) -> np.ndarray:
        ker = self._kernels.get(n)
        if ker is None:
            ker = self._kernels[n] = np.ones((n, n), np.uint8)
        return ker

    def _background_side(self, W: int, H: int) -> int:
        """Side [px] of the opening's square: larger than the (expected) marker, odd."""
        p = self.params
        if p.background_px:
            return p.background_px
        if self._aref > 0.0:
            r = math.sqrt(self._aref / math.pi)
        elif p.marker_radius_px is not None:
            r = p.marker_radius_px
        else:
            r = min(math.sqrt(p.max_area_px / math.pi), min(W, H) / 4.0)
        return 2 * math.ceil(1.5 * r) + 3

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
        background = None
        if self._local:
            if roi:   # a small window: a plane through its sides' medians (compiled, a few µs)
                hh, ww = region.shape
                if self._diff.shape[0] < hh or self._diff.shape[1] < ww:
                    self._diff = np.empty((max(hh, self._diff.shape[0]), max(ww, self._diff.shape[1])), np.uint8)
                    self._scratch = np.empty(max(self._diff.shape))
                diff = self._diff[:hh, :ww]
                background = subtract_plane_background(region, diff, self._scratch)
            else:     # the full frame: a grey opening with a square larger than the marker
                background = cv2.morphologyEx(region, cv2.MORPH_OPEN, self._opening_kernel(self._background_side(W, H)))
                diff = cv2.subtract(region, background)
            region = diff
        elif p.threshold_mode == "otsu":
            T = int(cv2.threshold(region, 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)[0])
            T = T if T >= p.otsu_min else p.otsu_min
        auto_floor = self._crit[2] < 0.0
        # background estimate (non-local modes): refreshed on full-frame searches and every _BG_REFRESH frames
        new_bg = auto_floor and (not roi or self._bg is None or self._bg_age >= _BG_REFRESH)
        verdict = track_region if p.backend == "compiled" else _track_region_opencv
        info = self._info
        status, u, v, area, n_specks, n_cand, bg = verdict(
            region, x0, y0, x1, y1, W, H, roi, T, -1.0 if new_bg or not auto_floor else self._bg,
            self._setup, self._crit, self._cand, info)
        if isinstance(background, float):
            thr = background + T
        elif background is not None:
            iu, iv = info[2], info[3]
            if iu == iu:
                at = float(background[min(max(int(iv + 0.5) - y0, 0), y1 - y0 - 1),
                                      min(max(int(iu + 0.5) - x0, 0), x1 - x0 - 1)])
            else:
                at = cv2.mean(background)[0]
            thr = at + T
        else:
            thr = float(T)
        thr_report = thr if not self._dark else 255.0 - thr
        search = "roi" if roi else "full"
        if auto_floor and (status == VALID or status == NO_BLOB):
            if new_bg:
                self._bg, self._bg_age = bg, 0
            self._bg_age += 1
        if status == VALID:
            self._found = (u, v)
            return TrackResult(np.array([u, v]), True, "", area, thr_report, search)
        return TrackResult(_NAN2, False, self._reason(status, area, n_specks, n_cand), area, thr_report, search)

    def _size_reason(self, status: int, area: int) -> str:
        """Why a blob's size was refused, naming every limit it broke (the ones :func:`select_blob` applies).

        ``min_area_px``/``max_area_px`` always; with a reference area ``A_ref`` (the expected
        area: from ``marker_radius_px`` or the first acquisition, then following the marker's
        measured area) also the band ``A_ref/area_ratio .. A_ref·area_ratio``.
        """
        p, crit = self.params, self._crit
        aref, ratio = float(crit[6]), float(crit[8])
        if status == TOO_LARGE:
            word, rel, fixed, lim = "large", ">", "max_area_px", p.max_area_px
            broke_fixed = area > p.max_area_px
            band = aref * ratio
            broke_band = aref > 0.0 and area > band
            band_text = f"area_ratio × expected area = {ratio:g} × {aref:.1f} = {band:.1f} px"
        else:
            word, rel, fixed, lim = "small", "<", "min_area_px", p.min_area_px
            broke_fixed = area < p.min_area_px
            band = aref / ratio if aref > 0.0 else 0.0
            broke_band = aref > 0.0 and area < band
            band_text = f"expected area / area_ratio = {aref:.1f} / {ratio:g} = {band:.1f} px"
        limits = ([f"{fixed} = {lim:g}"] if broke_fixed else []) + ([band_text] if broke_band else [])
        if not limits:   # not expected (the kernel applies these limits); never an empty comparison
            limits = [f"{fixed} = {lim:g}"]
        expected = f", expected ≈ {aref:.0f} px" if aref > 0.0 and not broke_band else ""
        return f"blob too {word} ({area} px {rel} " + f" and {rel} ".join(limits) + f"{expected})"

    def _reason(self, status: int, area: int, n_specks: int, n_cand: int) -> str:
        p, info, crit = self.params, self._info, self._crit
        if status == NO_BLOB:
            reason = "no blob above the threshold"
        elif status == AMBIGUOUS:
            reason = (f"ambiguous: two equally plausible blobs at ({info[2]:.1f}, {info[3]:.1f}) and "
                      f"({info[0]:.1f}, {info[1]:.1f}) px (give the start with tracker.init_px = [u, v])")
        elif status == TOO_SMALL or status == TOO_LARGE:
            reason = self._size_reason(status, area)
        elif status == ROI_BORDER:
            reason = "blob touches the ROI border"
        elif status == IMAGE_BORDER:
            reason = f"blob touches the image border (partly out of view, at ({info[2]:.1f}, {info[3]:.1f}) px)"
        elif status == NOT_NEAR:
            reason = (f"no blob near the predicted position ({crit[3]:.1f}, {crit[4]:.1f}) px "
                      f"(gate {crit[5]:.3g} px; {n_cand} blob(s) elsewhere)")
        elif status == NOT_DISC:
            reason = (f"blob not disc-shaped ({area} px, compactness {info[4]:.2f} > max_compactness = "
                      f"{p.max_compactness:g})")
        else:
            reason = "no marker pixels above the weight floor"
        if n_specks:
            reason += f" ({n_specks} specks of <= {p.speck_area_px} px ignored)"
        return reason


def _track_region_opencv(region, x0, y0, x1, y1, W, H, roi, T, bg, setup, crit, cand_areas, info) -> tuple:
    """:func:`camera.kernels.track_region` with OpenCV (same arguments, same verdict)."""
    reject_border, pad, speck, grey = (int(v) for v in setup)
    nan = math.nan
    _, binary = cv2.threshold(region, T, 255, cv2.THRESH_BINARY)
    # 32-bit labels: a noisy frame can have more than 65535 components (16-bit labels make OpenCV raise)
    n, labels, stats, cents = cv2.connectedComponentsWithStats(binary, connectivity=8, ltype=cv2.CV_32S)
    h, w = region.shape
    nc = n - 1
    area = stats[:, cv2.CC_STAT_AREA].astype(np.int64)
    bx0 = stats[:, cv2.CC_STAT_LEFT].astype(np.int64)
    by0 = stats[:, cv2.CC_STAT_TOP].astype(np.int64)
    bx1 = bx0 + stats[:, cv2.CC_STAT_WIDTH] - 1
    by1 = by0 + stats[:, cv2.CC_STAT_HEIGHT] - 1
    lab = labels.ravel()
    yy, xx = np.divmod(np.arange(lab.size, dtype=np.int64), w)
    sx = np.bincount(lab, weights=xx, minlength=n).astype(np.float64)
    sy = np.bincount(lab, weights=yy, minlength=n).astype(np.float64)
    sxx = np.bincount(lab, weights=xx * xx, minlength=n).astype(np.float64)
    syy = np.bincount(lab, weights=yy * yy, minlength=n).astype(np.float64)
    status, i, n_specks, n_cand = select_blob(nc, area, bx0, by0, bx1, by1, sx, sy, sxx, syy, w, h, x0, y0, x1,
                                              y1, W, H, roi, bool(reject_border), speck, crit, cand_areas, info)
    a = int(area[i]) if i > 0 else 0
    if status != VALID:
        return status, nan, nan, a, n_specks, n_cand, bg
    if not grey:
        return VALID, float(cents[i, 0]) + x0, float(cents[i, 1]) + y0, a, n_specks, n_cand, bg
    floor = float(crit[2])
    if floor < 0.0:
        if bg < 0.0:
            bg = cv2.mean(region, mask=cv2.bitwise_not(binary))[0]
        floor = 0.5 * (bg + T)
    px0, py0 = max(int(bx0[i]) - pad, 0), max(int(by0[i]) - pad, 0)
    px1, py1 = min(int(bx1[i]) + 1 + pad, w), min(int(by1[i]) + 1 + pad, h)
    # w = max(I - f, 0) through a look-up table (f rounded to a grey level), other blobs zeroed
    wts = cv2.LUT(region[py0:py1, px0:px1], _FLOOR_LUTS[min(max(int(round(floor)), 0), 255)])
    lb = labels[py0:py1, px0:px1]
    wts[(lb != 0) & (lb != i)] = 0
    m = cv2.moments(wts)
    if m["m00"] <= 0.0:
        return NO_PIXELS, nan, nan, a, n_specks, n_cand, bg
    return VALID, (m["m10"] / m["m00"] + px0) + x0, (m["m01"] / m["m00"] + py0) + y0, a, n_specks, n_cand, bg
