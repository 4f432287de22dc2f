"""Replay: frames of a source through the tracker into a feature table and ``features.csv``.

``vservo replay SOURCE --out DIR [--fps F]`` (the CLI) calls
:func:`camera.sources.open_source`, :func:`track_source` and
:func:`write_features_csv`.  ``features.csv`` starts with the columns
``frame,t_s,u_px,v_px,valid`` (u right, v down, OpenCV pixel centres; valid
0/1; u, v are ``nan`` when invalid), then ``reason``, with lens intrinsics
``u_undist_px,v_undist_px`` (:func:`camera.lens.undistort_px`) and, when the
source has a sidecar, ``u_true_px,v_true_px``.

When most frames are invalid (more than half), the summary's ``warnings``
name the dominant reason and the option to try (:func:`invalid_hint`).
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from camera.sources import FrameSource
from camera.tracker import Tracker
from vsbase.errors import ParameterError

__all__ = ["FeatureTable", "track_source", "check_init_px", "write_features_csv", "read_features_csv",
           "FEATURE_COLUMNS", "invalid_hint", "reason_key", "reason_counts", "dominant_reason_warning",
           "undistort_table"]

FEATURE_COLUMNS = ("frame", "t_s", "u_px", "v_px", "valid")

#: a size reason naming the band around the expected area → what to try (before _HINTS)
_BAND_HINTS = (
    ("blob too large", "the blob is larger than area_ratio × the marker's expected area (learnt from the first "
                       "acquisition, or tracker.marker_radius_px): a marker that grows in the image, or a "
                       "smaller blob acquired first? raise `--set tracker.area_ratio=...` or give "
                       "`--set tracker.marker_radius_px=...`; a dark marker? `--set tracker.polarity=dark`"),
    ("blob too small", "the blob is smaller than the marker's expected area / area_ratio (learnt from the first "
                       "acquisition, or tracker.marker_radius_px): a marker that shrinks in the image, or a "
                       "larger blob acquired first? raise `--set tracker.area_ratio=...` or give "
                       "`--set tracker.marker_radius_px=...`"),
)
#: reason (its start) → what to try
_HINTS = (
    ("blob too large", "a dark marker? `--set tracker.polarity=dark`; or a larger marker: raise "
                       "`--set tracker.max_area_px=...`"),
    ("no blob near the predicted position", "the marker moves faster than the gate: raise "
                                            "`--set tracker.gate_px=...`"),
    ("no blob", "nothing stands out from the local background by tracker.local_offset grey levels: a dark "
                "marker? `--set tracker.polarity=dark`; a faint one? lower `--set tracker.local_offset=...`"),
    ("ambiguous", "two blobs look alike: give the marker's start `--set tracker.init_px=[u,v]`"),
    ("blob too small", "a small marker? lower `--set tracker.min_area_px=...`"),
    ("blob not disc-shaped", "an elongated or blurred marker? raise `--set tracker.max_compactness=...`"),
    ("blob touches the image border", "the marker is partly out of view in these frames; if it is in view, a "
                                      "dark marker? `--set tracker.polarity=dark`"),
    ("no marker pixels", "set `--set tracker.weight_floor=...` below the marker's grey level"),
)


def invalid_hint(reason: str) -> str:
    """The option to try for an invalid frame's ``reason`` ("" when none).

    A size reason points at the limit it names: ``max_area_px``/``min_area_px``, or
    ``area_ratio`` (the band around the expected marker area) when that one refused the blob.
    """
    if "area_ratio" in reason:
        for start, hint in _BAND_HINTS:
            if reason.startswith(start):
                return hint
    for start, hint in _HINTS:
        if reason.startswith(start):
            return hint
    return ""


def reason_key(reason: str) -> str:
    """The kind of an invalid frame's ``reason``: its text before the details in brackets."""
    return reason.split(" (")[0]


def reason_counts(reasons, missing: str | None = None) -> dict[str, int]:
    """Invalid frames per :func:`reason_key` (empty reasons skipped, or counted as ``missing`` when given)."""
    counts: dict[str, int] = {}
    for r in reasons:
        if r or missing is not None:
            key = reason_key(r or missing)
            counts[key] = counts.get(key, 0) + 1
    return counts


def dominant_reason_warning(counts: dict[str, int], n_frames: int,
                            hints: dict[str, str] | None = None) -> str | None:
    """A warning when more than half of ``n_frames`` are invalid: the dominant reason and its hint.

    ``counts``: invalid frames per reason (its text before `` (``); ``hints``: the hint to give for a
    reason when its frames' full reasons call for another than :func:`invalid_hint` of the short one
    (a size limit: ``area_ratio`` rather than ``max_area_px``).
    """
    invalid = sum(counts.values())
    if n_frames == 0 or invalid * 2 <= n_frames:
        return None
    reason, k = max(counts.items(), key=lambda kv: kv[1])
    hint = (hints or {}).get(reason, invalid_hint(reason))
    return (f"{invalid} of {n_frames} frames ({100.0 * invalid / n_frames:.0f} %) are invalid, most of them "
            f"({k}) with \"{reason}\"" + (f" — {hint}" if hint else ""))


@dataclass
class FeatureTable:
    """Tracked features of a source, one row per frame.

    Attributes
    ----------
    frame : int64 (n,)
    t_s : float (n,) [s]
    u_px, v_px : float (n,) [px], NaN when invalid
    valid : bool (n,)
    reason : list of str (n,)
    u_true_px, v_true_px : float (n,) or None
        Ground truth from the source's sidecar, when present.
    u_undist_px, v_undist_px : float (n,) or None
        Undistorted coordinates [px] when lens intrinsics were given.
    summary : dict
        ``frames``, ``valid``, ``invalid``, ``decode_s``, ``track_s``,
        ``decode_fps``, ``track_fps`` (frames per second of each stage; with
        two frames or more, tracking counts from the second frame on),
        ``first_track_s`` (the first frame's tracking, which also loads the
        compiled kernels),
        ``fps`` (the source's frame rate), ``frame_size``, ``warnings``,
        ``reasons`` (count per invalid reason), and with truth
        ``rms_error_px`` / ``max_error_px`` over the valid frames.
    """

    frame: np.ndarray
    t_s: np.ndarray
    u_px: np.ndarray
    v_px: np.ndarray
    valid: np.ndarray
    reason: list[str]
    u_true_px: np.ndarray | None = None
    v_true_px: np.ndarray | None = None
    u_undist_px: np.ndarray | None = None
    v_undist_px: np.ndarray | None = None
    summary: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.frame)

    @property
    def uv_px(self) -> np.ndarray:
        """(n, 2) features [px]."""
        return np.column_stack([self.u_px, self.v_px])

    def errors_px(self) -> np.ndarray:
        """(n,) distance [px] from the sidecar truth (NaN when invalid or no truth)."""
        if self.u_true_px is None:
            return np.full(len(self), np.nan)
        return np.hypot(self.u_px - self.u_true_px, self.v_px - self.v_true_px)


def check_init_px(tracker: Tracker, frame_size: tuple[int, int]) -> None:
    """Refuse (ParameterError) a ``tracker.init_px`` outside the source's frame (its size known once opened)."""
    init = tracker.params.init_px
    w, h = frame_size
    if init is None or w <= 0 or h <= 0:
        return
    u, v = init
    if not (0.0 <= u <= w - 1 and 0.0 <= v <= h - 1):
        raise ParameterError(f"tracker.init_px = [{u:g}, {v:g}] is not allowed: it lies outside the {w}×{h} px "
                             f"frame of the source (expected u in [0, {w - 1}], v in [0, {h - 1}] px)",
                             key="tracker.init_px")


def track_source(source: FrameSource, tracker: Tracker | None = None, *,
                 max_frames: int | None = None) -> FeatureTable:
    """Run every frame of ``source`` through ``tracker`` (default ``Tracker()``).

    Decoding and tracking are timed separately (``time.perf_counter``).  The
    first frame's tracking, which loads the compiled kernels, is reported
    apart (``first_track_s``) and, with two frames or more, left out of
    ``track_s`` and ``track_fps``: they give the steady rate.  A
    ``tracker.init_px`` outside the frame is refused (ParameterError) before
    the first frame is tracked.  A source error (truncated file, a frame of another size) propagates as
    FrameSourceError.
    """
    tracker = tracker or Tracker()
    check_init_px(tracker, tuple(getattr(source, "frame_size", (0, 0))))
    tracker.reset()
    frames, ts, us, vs, oks, reasons = [], [], [], [], [], []
    t_decode = t_track = 0.0
    t_first = math.nan
    it = iter(source)
    clock = time.perf_counter
    while max_frames is None or len(frames) < max_frames:
        t0 = clock()
        try:
            i, t, img = next(it)
        except StopIteration:
            t_decode += clock() - t0
            break
        t1 = clock()
        res = tracker.track(img)
        t2 = clock()
        t_decode += t1 - t0
        if frames:
            t_track += t2 - t1
        else:
            t_first = t2 - t1
        frames.append(i)
        ts.append(t)
        us.append(res.uv_px[0])
        vs.append(res.uv_px[1])
        oks.append(res.valid)
        reasons.append(res.reason)
    table = FeatureTable(frame=np.asarray(frames, dtype=np.int64), t_s=np.asarray(ts, dtype=float),
                         u_px=np.asarray(us, dtype=float), v_px=np.asarray(vs, dtype=float),
                         valid=np.asarray(oks, dtype=bool), reason=reasons)
    truth = getattr(source, "truth", None)
    n = len(frames)
    n_steady, t_steady = (n - 1, t_track) if n > 1 else (n, 0.0 if n == 0 else t_first)
    if truth is not None and n:
        idx = table.frame
        table.u_true_px = np.asarray(truth["u_true_px"], float)[idx]
        table.v_true_px = np.asarray(truth["v_true_px"], float)[idx]
    counts = reason_counts(reasons)
    hint_counts: dict[str, dict[str, int]] = {}   # per reason: how many of its frames call for each hint
    for r in reasons:
        if r:
            per = hint_counts.setdefault(reason_key(r), {})
            h = invalid_hint(r)
            per[h] = per.get(h, 0) + 1
    summary = {
        "source": getattr(source, "path", ""),
        "frames": n,
        "valid": int(table.valid.sum()),
        "invalid": int(n - table.valid.sum()),
        "fps": float(getattr(source, "fps", math.nan)),
        "frame_size": list(getattr(source, "frame_size", (0, 0))),
        "decode_s": t_decode,
        "track_s": t_steady,
        "first_track_s": t_first,
        "decode_fps": n / t_decode if t_decode > 0 else math.inf,
        "track_fps": n_steady / t_steady if t_steady > 0 else math.inf,
        "reasons": counts,
        "warnings": list(getattr(source, "warnings", [])),
    }
    hints = {key: max(per.items(), key=lambda kv: kv[1])[0] for key, per in hint_counts.items()}
    warning = dominant_reason_warning(counts, n, hints)
    if warning:
        summary["warnings"].append(warning)
    if table.u_true_px is not None:
        e = table.errors_px()[table.valid]
        e = e[np.isfinite(e)]
        summary["rms_error_px"] = float(np.sqrt(np.mean(e ** 2))) if e.size else math.nan
        summary["max_error_px"] = float(e.max()) if e.size else math.nan
    table.summary = summary
    return table


def undistort_table(table: FeatureTable, K, dist) -> FeatureTable:
    """Fill ``table.u_undist_px, v_undist_px`` from the lens intrinsics (``cv2.undistortPoints``)."""
    from camera.lens import lens_arrays, undistort_px
    k, d = lens_arrays(K, dist)
    uv = undistort_px(table.uv_px, k, d)
    table.u_undist_px, table.v_undist_px = uv[:, 0], uv[:, 1]
    return table


def write_features_csv(path: str | Path, table: FeatureTable) -> Path:
    """Write ``table`` as CSV: ``frame,t_s,u_px,v_px,valid,reason[,u_undist_px,v_undist_px][,u_true_px,v_true_px]``."""
    p = Path(path)
    if not p.parent.is_dir():
        raise ParameterError(f"path = {str(p)!r} is not allowed: the directory {str(p.parent)!r} "
                             "does not exist")
    truth = table.u_true_px is not None
    und = table.u_undist_px is not None
    with p.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(FEATURE_COLUMNS + ("reason",) + (("u_undist_px", "v_undist_px") if und else ())
                   + (("u_true_px", "v_true_px") if truth else ()))
        for k in range(len(table)):
            row = [int(table.frame[k]), f"{table.t_s[k]:.9g}", f"{table.u_px[k]:.6f}",
                   f"{table.v_px[k]:.6f}", int(bool(table.valid[k])), table.reason[k]]
            if und:
                row += [f"{table.u_undist_px[k]:.6f}", f"{table.v_undist_px[k]:.6f}"]
            if truth:
                row += [f"{table.u_true_px[k]:.6f}", f"{table.v_true_px[k]:.6f}"]
            w.writerow(row)
    return p


def read_features_csv(path: str | Path) -> FeatureTable:
    """Read back a file written by :func:`write_features_csv`."""
    p = Path(path)
    try:
        with p.open(newline="") as fh:
            rows = list(csv.DictReader(fh))
    except OSError as exc:
        raise ParameterError(f"{p}: cannot be read ({exc})") from None
    except (UnicodeDecodeError, csv.Error):  # a binary file, a NUL byte
        raise ParameterError(f"{p}: is not a CSV text file (expected the columns "
                             f"{','.join(FEATURE_COLUMNS)})") from None
    if rows and not set(FEATURE_COLUMNS) <= set(rows[0]):
        raise ParameterError(f"{p}: expected the columns {','.join(FEATURE_COLUMNS)}")
    def col(name, tp=float):
        try:
            return np.asarray([tp(r[name]) for r in rows])
        except (TypeError, ValueError) as exc:
            raise ParameterError(f"{p}: column {name!r} holds a value that is not a number ({exc})") from None

    truth = bool(rows) and "u_true_px" in rows[0]
    und = bool(rows) and "u_undist_px" in rows[0]
    return FeatureTable(frame=col("frame", int).astype(np.int64), t_s=col("t_s"), u_px=col("u_px"),
                        v_px=col("v_px"), valid=col("valid", int).astype(bool),
                        reason=[r.get("reason", "") for r in rows],
                        u_true_px=col("u_true_px") if truth else None,
                        v_true_px=col("v_true_px") if truth else None,
                        u_undist_px=col("u_undist_px") if und else None,
                        v_undist_px=col("v_undist_px") if und else None)
