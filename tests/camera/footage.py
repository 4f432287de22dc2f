"""Test footage made without the project's renderer: supersampled discs on a given background.

Independent of :mod:`camera.render` (whose pixels the tracker was tuned on): each pixel's
coverage is the share of its ``ss × ss`` sub-pixel samples inside the disc, the frame is
``B·(1 − c) + M·c`` plus Gaussian noise, rounded and clipped to uint8; glints are sharp
squares at 255.  Compression goes through OpenCV's own encoders (JPEG, MJPG, mp4v).
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

W, H = 128, 128
R_PX = 4.5


def disc_coverage(shape, u, v, r, ss=8) -> np.ndarray:
    """(H, W) coverage in [0, 1] of the disc of centre ``(u, v)`` [px, OpenCV pixel centres], radius ``r``."""
    h, w = shape
    cov = np.zeros(shape)
    x0, x1 = max(int(math.floor(u - r - 1)), 0), min(int(math.ceil(u + r + 1)) + 1, w)
    y0, y1 = max(int(math.floor(v - r - 1)), 0), min(int(math.ceil(v + r + 1)) + 1, h)
    if x1 <= x0 or y1 <= y0:
        return cov
    off = (np.arange(ss) + 0.5) / ss - 0.5
    xs = (np.arange(x0, x1)[:, None] + off[None, :]).reshape(-1)      # sub-sample coordinates
    ys = (np.arange(y0, y1)[:, None] + off[None, :]).reshape(-1)
    inside = ((xs[None, :] - u) ** 2 + (ys[:, None] - v) ** 2) <= r * r
    cov[y0:y1, x0:x1] = inside.reshape(y1 - y0, ss, x1 - x0, ss).mean(axis=(1, 3))
    return cov


def frame(background: np.ndarray, discs, marker=240.0, glints=(), noise=2.0, rng=None, glint_px=3) -> np.ndarray:
    """One frame: ``discs`` [(u, v, r)], ``glints`` [(u, v)] (``glint_px`` squares at 255)."""
    img = background.astype(float).copy()
    for (u, v, r) in discs:
        c = disc_coverage(img.shape, u, v, r)
        img = img * (1.0 - c) + marker * c
    if noise and rng is not None:
        img += rng.normal(0.0, noise, img.shape)
    for (gu, gv) in glints:
        a = glint_px // 2
        img[int(gv) - a:int(gv) - a + glint_px, int(gu) - a:int(gu) - a + glint_px] = 255.0
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def path(n=300, center=(64.0, 64.0), amp=(36.0, 30.0)) -> np.ndarray:
    """(n, 2) a Lissajous path [px]: up to ~1.5 px per frame."""
    t = np.arange(n) / n
    return np.column_stack([center[0] + amp[0] * np.cos(2 * np.pi * 2 * t + 0.3),
                            center[1] + amp[1] * np.sin(2 * np.pi * 3 * t)])


def flat(level=16.0) -> np.ndarray:
    return np.full((H, W), level)


def uneven(lo=15.0, hi=150.0) -> np.ndarray:
    """Light rising from ``lo`` on the left to ``hi`` on the right, with a vignette (> 100 levels across)."""
    yy, xx = np.mgrid[:H, :W].astype(float)
    ramp = lo + (hi - lo) * xx / (W - 1)
    vignette = 1.0 - 0.15 * (((xx - 80) / W) ** 2 + ((yy - 50) / H) ** 2)
    return ramp * vignette


def jpeg(img: np.ndarray, quality=75) -> np.ndarray:
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    return cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)


def write_video(path: Path, frames, fourcc: str, fps=30.0) -> Path:
    h, w = frames[0].shape
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, (w, h), False)
    assert vw.isOpened(), fourcc
    for f in frames:
        vw.write(f)
    vw.release()
    return path


def partly_out(u, v, r=R_PX, size=(W, H), margin=0.0) -> bool:
    """The disc reaches beyond the image (pixel edges at −0.5 and size − 0.5), plus ``margin`` [px]."""
    w, h = size
    return u - r < -0.5 + margin or v - r < -0.5 + margin or u + r > w - 0.5 - margin or v + r > h - 0.5 - margin
