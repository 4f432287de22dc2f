"""Frame sources behind one interface: video file, image folder, live device.

Every source is an iterable of ``(index, t_s, frame)`` — ``index`` the
0-based frame number, ``t_s`` its timestamp [s], ``frame`` a uint8 image
((H, W) grey or (H, W, 3) BGR) — with the attributes ``path``, ``fps``
[1/s], ``frame_size`` ``(width, height)`` [px], ``warnings`` (list of str),
``truth`` (the sidecar columns, or None) and a :meth:`close` method; all are
context managers.  Anything unusable raises
:class:`vsbase.errors.FrameSourceError` (a ParameterError: CLI exit 2) whose
message starts with the path and says what is wrong.

FFmpeg's own messages on a damaged frame are off (``OPENCV_FFMPEG_LOGLEVEL``,
set on import unless given); a damaged file still gets its FrameSourceError.

Note: FFmpeg reports 25 fps for a container without a frame rate; that cannot
be told apart from a true 25 fps.  Only a missing, non-positive or absurd
(> 100 kHz) rate counts as "no usable frame rate".
"""

from __future__ import annotations

import math
import os
import re
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from camera.record import read_sidecar, sidecar_path
from vsbase.errors import FrameSourceError
from vsbase.params import MAX_FRAME_RATE_HZ, check_positive

__all__ = ["FrameSource", "VideoFileSource", "ImageFolderSource", "DeviceSource", "open_source",
           "natural_key"]

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".webp")
_EXACT_COUNT = (".avi", ".mp4", ".mov", ".m4v")     # containers whose frame count is exact

# FFmpeg's own messages while decoding (``[mjpeg @ 0x…] huffman table decode error`` on a damaged frame,
# written to file descriptor 2 by FFmpeg itself) are off: OpenCV reads OPENCV_FFMPEG_LOGLEVEL when it first
# starts FFmpeg, and -8 (AV_LOG_QUIET) costs nothing per frame, unlike silencing fd 2 around every read.
# Set OPENCV_FFMPEG_LOGLEVEL (16: errors) or OPENCV_FFMPEG_DEBUG yourself to see them.
if "OPENCV_FFMPEG_LOGLEVEL" not in os.environ and "OPENCV_FFMPEG_DEBUG" not in os.environ:
    os.environ["OPENCV_FFMPEG_LOGLEVEL"] = "-8"


def natural_key(name: str) -> list:
    """Sort key putting ``frame2`` before ``frame10``."""
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name)]


def _quiet(fn):
    """Call ``fn()`` with OpenCV's and FFmpeg's own messages off (our FrameSourceError says what is wrong).

    OpenCV's log level covers OpenCV's warnings; FFmpeg writes to the process's
    standard error itself (``moov atom not found``), so file descriptor 2 is
    pointed at the null device for the call.
    """
    log = getattr(getattr(cv2, "utils", None), "logging", None)
    level = log.getLogLevel() if log is not None else None
    if log is not None:
        log.setLogLevel(log.LOG_LEVEL_ERROR)
    try:
        sys.stderr.flush()
        saved, devnull = os.dup(2), os.open(os.devnull, os.O_WRONLY)
    except OSError:  # pragma: no cover - no file descriptor 2 to silence
        saved = devnull = None
    try:
        if saved is not None:
            os.dup2(devnull, 2)
        return fn()
    finally:
        if saved is not None:
            os.dup2(saved, 2)
            os.close(saved)
            os.close(devnull)
        if log is not None:
            log.setLogLevel(level)


def _check_fps(path, fps) -> float:
    try:
        return check_positive("fps", fps)
    except Exception:
        raise FrameSourceError(f"{path}: fps = {fps!r} is not allowed: expected a number > 0") from None


class FrameSource:
    """Common interface (see the module docstring)."""

    path: str = ""
    fps: float = math.nan
    frame_size: tuple[int, int] = (0, 0)

    def __init__(self) -> None:
        self.warnings: list[str] = []
        self.truth: dict[str, np.ndarray] | None = None

    def __iter__(self) -> Iterator[tuple[int, float, np.ndarray]]:  # pragma: no cover
        raise NotImplementedError

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _check_size(self, frame: np.ndarray, what: str) -> None:
        h, w = frame.shape[:2]
        if (w, h) != self.frame_size:
            raise FrameSourceError(f"{self.path}: {what} is {w}x{h} px, but the first frame is "
                                   f"{self.frame_size[0]}x{self.frame_size[1]} px (frames that change "
                                   "size are not supported)")


class VideoFileSource(FrameSource):
    """Frames of a video file (OpenCV / FFmpeg).

    Parameters
    ----------
    path : str or Path
    fps : float, optional
        Overrides the container's frame rate.  Timestamps come from the
        sidecar ``<stem>.frames.csv`` when it exists (refused when they are
        not finite, repeat or go backwards, or when its row count differs
        from the video's frame count), else ``index / fps``.
    """

    def __init__(self, path: str | Path, fps: float | None = None):
        super().__init__()
        p = Path(path)
        self.path = str(p)
        if not p.exists():
            raise FrameSourceError(f"{p}: no such file")
        if not p.is_file():
            raise FrameSourceError(f"{p}: not a regular file (give a video file, or a folder of images)")
        if p.stat().st_size == 0:
            raise FrameSourceError(f"{p}: the file is empty")
        self._cap = self._open()
        try:
            self._init_stream(p, fps)
        except FrameSourceError:
            self._cap.release()
            raise
        self._consumed = False

    def _init_stream(self, p: Path, fps: float | None) -> None:
        ok, first = self._cap.read()
        if not ok or first is None or first.size == 0:
            raise FrameSourceError(f"{p}: no frame can be decoded (truncated file or unreadable codec)")
        self._first = first
        self.frame_size = (int(first.shape[1]), int(first.shape[0]))
        n = self._cap.get(cv2.CAP_PROP_FRAME_COUNT)
        self.frame_count: int | None = int(n) if (math.isfinite(n) and 0 < n < 1e12) else None
        sc = sidecar_path(p)
        if sc.is_file():
            self.truth = read_sidecar(sc)
            rows = len(self.truth["t_s"])
            if self.frame_count is not None and rows != self.frame_count:
                raise FrameSourceError(f"{p}: the sidecar {sc.name} has {rows} rows but the video has "
                                       f"{self.frame_count} frames")
        if fps is not None:
            self.fps = _check_fps(p, fps)
        elif self.truth is not None and len(self.truth["t_s"]) >= 2:
            self.fps = float(f"{1.0 / np.median(np.diff(self.truth['t_s'])):.9g}")
        else:
            f = self._cap.get(cv2.CAP_PROP_FPS)
            if not (math.isfinite(f) and 0.0 < f <= MAX_FRAME_RATE_HZ):
                raise FrameSourceError(f"{p}: the video has no usable frame rate (it reports {f!r}); "
                                       "give fps (--fps)")
            self.fps = float(f)

    def _open(self) -> cv2.VideoCapture:
        cap = _quiet(lambda: cv2.VideoCapture(self.path, cv2.CAP_FFMPEG))
        if not cap.isOpened():
            raise FrameSourceError(f"{self.path}: cannot be opened as a video (not a video file, "
                                   "a truncated container or an unsupported codec)")
        return cap

    def __iter__(self) -> Iterator[tuple[int, float, np.ndarray]]:
        if self._consumed:                       # second pass: reopen
            self._cap.release()
            self._cap = self._open()
            ok, self._first = self._cap.read()
            if not ok:
                raise FrameSourceError(f"{self.path}: no frame can be decoded on reopening")
        self._consumed = True
        truth_t = None if self.truth is None else self.truth["t_s"]
        frame, i = self._first, 0
        while True:
            if truth_t is not None:
                if i >= len(truth_t):
                    raise FrameSourceError(f"{self.path}: frame {i} has no row in the sidecar "
                                           f"({len(truth_t)} rows)")
                t = float(truth_t[i])
            else:
                t = i / self.fps
            self._check_size(frame, f"frame {i}")
            yield i, t, frame
            i += 1
            ok, frame = self._cap.read()
            if not ok:
                break
        expected = self.frame_count if truth_t is None else len(truth_t)
        if expected is not None and i < expected:
            msg = f"{self.path}: truncated: only {i} of {expected} frames could be decoded"
            if truth_t is not None or Path(self.path).suffix.lower() in _EXACT_COUNT:
                raise FrameSourceError(msg)
            self.warnings.append(msg + " (the container's frame count may be an estimate)")

    def close(self) -> None:
        self._cap.release()


class ImageFolderSource(FrameSource):
    """Frames from the image files of a folder, in natural sort order.

    Parameters
    ----------
    path : str or Path
        Folder of images (extensions ``IMAGE_EXTENSIONS``); images are read
        as grey.
    fps : float
        Frame rate [1/s] (a folder has none of its own).

    The frame number of a file is the last integer in its name; timestamps
    are ``(number − first number) / fps`` when every file has one (so a gap
    keeps the time axis), else ``index / fps``.  Gaps in the numbering are
    listed in :attr:`warnings`; a number that repeats (``f1.png``,
    ``f01.png``) or goes backwards in name order (``a2.png``, ``b1.png``)
    would give duplicated or backwards timestamps and is refused
    (FrameSourceError).
    """

    def __init__(self, path: str | Path, fps: float | None):
        super().__init__()
        p = Path(path)
        self.path = str(p)
        if not p.exists():
            raise FrameSourceError(f"{p}: no such folder")
        if not p.is_dir():
            raise FrameSourceError(f"{p}: not a folder")
        files = sorted((f for f in p.iterdir() if f.is_file() and f.suffix.lower() in IMAGE_EXTENSIONS),
                       key=lambda f: natural_key(f.name))
        if not files:
            raise FrameSourceError(f"{p}: the folder has no image files ({', '.join(IMAGE_EXTENSIONS)})")
        if fps is None:
            raise FrameSourceError(f"{p}: an image folder has no frame rate; give fps (--fps)")
        self.fps = _check_fps(p, fps)
        self.files = files
        nums = [re.findall(r"\d+", f.stem) for f in files]
        self.numbers = [int(n[-1]) for n in nums] if all(nums) else None
        if self.numbers is not None:
            for a, b, fa, fb in zip(self.numbers, self.numbers[1:], files, files[1:]):
                if b - a > 1:
                    self.warnings.append(f"{p}: gap in numbering: {b - a - 1} frame(s) missing between "
                                         f"{fa.name} and {fb.name}")
                elif b == a:
                    raise FrameSourceError(
                        f"{p}: duplicate frame number {a}: {fa.name} and {fb.name} would have the same "
                        f"timestamp (frame k is at t = k / fps); remove one or renumber the files")
                elif b < a:
                    raise FrameSourceError(
                        f"{p}: frame numbers go backwards in name order: {fa.name} (frame {a}) is followed "
                        f"by {fb.name} (frame {b}), so time would go backwards (frame k is at t = k / fps); "
                        "rename the files so that their last numbers increase")
        first = self._read(files[0])
        self.frame_size = (int(first.shape[1]), int(first.shape[0]))
        self.frame_count = len(files)

    def _read(self, f: Path) -> np.ndarray:
        img = cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)
        if img is None or img.size == 0:
            raise FrameSourceError(f"{self.path}: {f.name} cannot be read as an image")
        return img

    def __iter__(self) -> Iterator[tuple[int, float, np.ndarray]]:
        n0 = self.numbers[0] if self.numbers is not None else 0
        for i, f in enumerate(self.files):
            img = self._read(f)
            self._check_size(img, f.name)
            k = (self.numbers[i] - n0) if self.numbers is not None else i
            yield i, k / self.fps, img


class DeviceSource(FrameSource):
    """A live camera (``cv2.VideoCapture(index)``); timestamps from the monotonic clock."""

    def __init__(self, index: int, fps: float | None = None):
        super().__init__()
        self.path = f"device {index}"
        self._cap = _quiet(lambda: cv2.VideoCapture(int(index)))
        if not self._cap.isOpened():
            raise FrameSourceError(f"{self.path}: the camera device cannot be opened")
        ok, first = self._cap.read()
        if not ok or first is None:
            self._cap.release()
            raise FrameSourceError(f"{self.path}: the camera delivers no frame")
        self._first = first
        self.frame_size = (int(first.shape[1]), int(first.shape[0]))
        f = self._cap.get(cv2.CAP_PROP_FPS) if fps is None else fps
        self.fps = float(f) if (f is not None and math.isfinite(f) and f > 0) else 30.0

    def __iter__(self) -> Iterator[tuple[int, float, np.ndarray]]:
        t0 = time.monotonic()
        frame, i = self._first, 0
        while frame is not None:
            self._check_size(frame, f"frame {i}")
            yield i, time.monotonic() - t0, frame
            i += 1
            ok, frame = self._cap.read()
            if not ok:
                break

    def close(self) -> None:
        self._cap.release()


def open_source(path_or_index: str | Path | int, fps: float | None = None) -> FrameSource:
    """A folder → :class:`ImageFolderSource`; an int (or a digit string that is
    not an existing path) → :class:`DeviceSource`; anything else → :class:`VideoFileSource`."""
    if isinstance(path_or_index, bool):
        raise FrameSourceError(f"{path_or_index!r}: not a path or a device index")
    if isinstance(path_or_index, int):
        return DeviceSource(path_or_index, fps)
    p = Path(path_or_index)
    if not p.exists() and str(path_or_index).isdigit():
        return DeviceSource(int(str(path_or_index)), fps)
    if p.is_dir():
        return ImageFolderSource(p, fps)
    return VideoFileSource(p, fps)
