"""Recording the synthetic camera: a video file plus a sidecar CSV of timestamps and ground truth.

``Recorder("run.avi", fps, (width, height))`` writes lossless FFV1 into an
AVI (``codec="FFV1"``, the default for ``.avi``) or MPEG-4 part 2 into an MP4
(``"mp4v"``, the default for ``.mp4``).  H.264 (``avc1``) cannot be written
with the opencv-python-headless wheel.  Next to the video it writes
``<stem>.frames.csv`` (e.g. ``run.frames.csv``) with the columns::

    frame,t_s,u_true_px,v_true_px,x_true_m,y_true_m

(true marker centroid in OpenCV pixels and the true end-effector position in
the world plane; NaN when unknown).  :class:`camera.sources.VideoFileSource`
reads the sidecar back: timestamps come from it, and the truth is carried into
the replayed feature table.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import cv2
import numpy as np

from vsbase.errors import FrameSourceError, ParameterError
from vsbase.params import check_int, check_positive

__all__ = ["Recorder", "SIDECAR_COLUMNS", "sidecar_path", "read_sidecar"]

SIDECAR_COLUMNS = ("frame", "t_s", "u_true_px", "v_true_px", "x_true_m", "y_true_m")
_DEFAULT_CODEC = {".avi": "FFV1", ".mp4": "mp4v", ".m4v": "mp4v", ".mov": "mp4v", ".mkv": "FFV1"}


def sidecar_path(video_path: str | Path) -> Path:
    """``<dir>/<stem>.frames.csv`` for ``<dir>/<stem>.<ext>``."""
    p = Path(video_path)
    return p.with_name(p.stem + ".frames.csv")


def read_sidecar(path: str | Path) -> dict[str, np.ndarray]:
    """The sidecar columns as float arrays (``frame`` as int64).

    Raises FrameSourceError naming the file when the header or a value is wrong.
    """
    p = Path(path)
    try:
        with p.open(newline="") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError) as exc:
        raise FrameSourceError(f"{p}: the sidecar CSV cannot be read ({exc})") from None
    if not rows or tuple(c.strip() for c in rows[0][:len(SIDECAR_COLUMNS)]) != SIDECAR_COLUMNS:
        raise FrameSourceError(f"{p}: the sidecar CSV must start with the header "
                               f"{','.join(SIDECAR_COLUMNS)}")
    n = len(SIDECAR_COLUMNS)
    data = np.empty((len(rows) - 1, n))
    for i, row in enumerate(rows[1:]):
        try:
            data[i] = [float(v) for v in row[:n]]
            if len(row) < n:
                raise ValueError
        except ValueError:
            raise FrameSourceError(f"{p}: line {i + 2} of the sidecar CSV is not {n} numbers: "
                                   f"{','.join(row)!r}") from None
    out = {c: data[:, j] for j, c in enumerate(SIDECAR_COLUMNS)}
    t, frame = out["t_s"], out["frame"]
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise FrameSourceError(f"{p}: line {bad[0] + 2}: t_s = {float(t[bad[0]])!r} is not allowed: the sidecar's "
                               "t_s column must be finite and increasing")
    for col, values in (("t_s", t), ("frame", frame)):
        d = np.diff(values)
        for kind, idx in (("duplicated", np.flatnonzero(d == 0)), ("backwards", np.flatnonzero(d < 0))):
            if idx.size:
                i = int(idx[0])
                raise FrameSourceError(
                    f"{p}: {kind} {col} at lines {i + 2} and {i + 3} ({float(values[i])!r} then "
                    f"{float(values[i + 1])!r}; "
                    f"{idx.size} place(s) in all): the sidecar's {col} column must be increasing")
    if not np.all(np.isfinite(frame)) or np.any(frame != np.round(frame)):
        raise FrameSourceError(f"{p}: the sidecar's frame column must hold whole frame numbers")
    out["frame"] = frame.astype(np.int64)
    return out


class Recorder:
    """Write frames to a video file and the sidecar CSV.

    Parameters
    ----------
    path : str or Path
        ``.avi`` (FFV1, lossless) or ``.mp4`` (mp4v, lossy).
    fps : float
        Container frame rate [1/s].
    size : (int, int)
        ``(width, height)`` [px].
    codec : str, optional
        FourCC; default by extension (above).
    color : bool
        Write 3-channel frames (grey frames are replicated); default False
        writes grey frames (still read back as BGR by OpenCV).

    Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, path: str | Path, fps: float, size: tuple[int, int], codec: str | None = None,
                 color: bool = False):
        self.path = Path(path)
        self.fps = check_positive("fps", fps)
        try:
            w, h = size
        except (TypeError, ValueError):
            raise ParameterError(f"size = {size!r} is not allowed: expected (width, height) [px]") from None
        self.size = (check_int("size[0]", w, 1), check_int("size[1]", h, 1))
        ext = self.path.suffix.lower()
        if codec is None:
            if ext not in _DEFAULT_CODEC:
                raise ParameterError(f"path = {str(self.path)!r} is not allowed: expected one of the "
                                     f"extensions {', '.join(_DEFAULT_CODEC)} (or give codec)")
            codec = _DEFAULT_CODEC[ext]
        if not isinstance(codec, str) or len(codec) != 4:
            raise ParameterError(f"codec = {codec!r} is not allowed: expected a 4-character FourCC")
        self.codec = codec
        self.color = bool(color)
        if not self.path.parent.is_dir():
            raise ParameterError(f"path = {str(self.path)!r} is not allowed: "
                                 f"the directory {str(self.path.parent)!r} does not exist")
        self._writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*codec), self.fps,
                                       self.size, self.color)
        if not self._writer.isOpened():
            raise ParameterError(f"{self.path}: cannot write a video with codec {codec!r} "
                                 "(this OpenCV build writes FFV1 in .avi and mp4v in .mp4, not avc1)")
        self.sidecar = sidecar_path(self.path)
        self._csv_fh = self.sidecar.open("w", newline="")
        self._csv = csv.writer(self._csv_fh)
        self._csv.writerow(SIDECAR_COLUMNS)
        self.n_frames = 0
        self._last_t = -math.inf

    def write(self, frame: np.ndarray, t_s: float, uv_true_px=(math.nan, math.nan),
              p_true_m=(math.nan, math.nan)) -> None:
        """Append one frame (uint8, (h, w) or (h, w, 3)) captured at ``t_s`` [s]."""
        if self._writer is None:
            raise ParameterError(f"{self.path}: the recorder is closed")
        f = np.asarray(frame)
        W, H = self.size
        if f.dtype != np.uint8 or f.shape[:2] != (H, W) or f.ndim not in (2, 3):
            raise ParameterError(f"frame with shape {f.shape} and dtype {f.dtype} is not allowed: "
                                 f"expected uint8 ({H}, {W}) or ({H}, {W}, 3)")
        t = float(t_s)
        if not math.isfinite(t) or t <= self._last_t:
            raise ParameterError(f"t_s = {t_s!r} is not allowed: expected finite and increasing "
                                 f"(last {self._last_t!r})")
        if self.color and f.ndim == 2:
            f = cv2.cvtColor(f, cv2.COLOR_GRAY2BGR)
        elif not self.color and f.ndim == 3:
            f = cv2.cvtColor(f, cv2.COLOR_BGR2GRAY)
        self._writer.write(f)
        u, v = (float(x) for x in uv_true_px)
        x, y = (float(x) for x in p_true_m)
        self._csv.writerow([self.n_frames, repr(t), repr(u), repr(v), repr(x), repr(y)])
        self._last_t = t
        self.n_frames += 1

    def close(self) -> None:
        """Finish the video and the sidecar (idempotent)."""
        if self._writer is not None:
            self._writer.release()
            self._writer = None
            self._csv_fh.close()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
