"""Camera benchmark: render + track of a 128×128 frame, and tracker throughput on video frames.

``python -m experiments.benchmarks.bench_camera`` prints a table; :func:`run` returns the
numbers (median of ``repeats``).  Targets (issue 4): render + track ≤ 30 µs
per 128×128 frame; tracking with the ROI ≥ 2,000 frames/s on 640×480 frames
from a video, decoding reported separately.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from camera import PinholeCamera, Recorder, Renderer, RenderStyle, Tracker, VideoFileSource

TARGET_RENDER_TRACK_US = 30.0
TARGET_TRACK_FPS = 2000.0


def _path(n: int, amp_m: float) -> np.ndarray:
    t = np.arange(n) / 500.0
    return np.column_stack([amp_m * np.cos(2 * np.pi * 2 * t), 0.8 * amp_m * np.sin(2 * np.pi * 3 * t)])


def _camera(width: int, height: int) -> PinholeCamera:
    return PinholeCamera.looking_down((0.0, 0.0), height_m=0.5, scale_px_per_m=1800.0, width=width,
                                      height=height, fps=500.0)


def _render_track_us(n: int = 2000, chunk: int = 200) -> tuple[float, float, float]:
    """µs per frame of render + track, render only, track only (ROI) on 128×128.

    Each figure is the median over chunks of ``chunk`` frames, so that a burst
    of scheduler noise on a shared machine does not dominate one repeat.
    """
    cam = _camera(128, 128)
    ren, tr = Renderer(cam, RenderStyle(marker_radius_m=4.5 / 1800.0)), Tracker()
    P = [p[None] for p in _path(n, 0.012)]
    frames = [ren.render(p).copy() for p in P]
    clock = time.perf_counter
    both, rend, track = [], [], []
    for c in range(0, n, chunk):
        part = P[c:c + chunk]
        t0 = clock()
        for p in part:
            tr.track(ren.render(p))
        t1 = clock()
        for p in part:
            ren.render(p)
        t2 = clock()
        for f in frames[c:c + chunk]:
            tr.track(f)
        t3 = clock()
        k = len(part)
        both.append((t1 - t0) / k * 1e6)
        rend.append((t2 - t1) / k * 1e6)
        track.append((t3 - t2) / k * 1e6)
    return statistics.median(both), statistics.median(rend), statistics.median(track)


def _make_video(path: Path, width: int, height: int, n: int) -> None:
    cam = _camera(width, height)
    ren = Renderer(cam, RenderStyle(marker_radius_m=4.5 / 1800.0, noise_sigma=2.0))
    ren.reset(np.random.default_rng(0))
    amp = 0.3 * min(width, height) / 1800.0
    with Recorder(path, cam.fps, (width, height)) as rec:
        for k, p in enumerate(_path(n, amp)):
            rec.write(ren.render(p[None]), k / cam.fps, ren.last_marker_uv_px, p)


def _video_rates(path: Path) -> tuple[float, float, float]:
    """(decode fps, tracking fps with ROI, RMS error px) for the video at ``path``."""
    clock = time.perf_counter
    t0 = clock()
    with VideoFileSource(path) as src:
        frames = [f for _, _, f in src]
        truth = np.column_stack([src.truth["u_true_px"], src.truth["v_true_px"]])
    t1 = clock()
    tr = Tracker()
    uv = np.empty((len(frames), 2))
    t2 = clock()
    for k, f in enumerate(frames):
        uv[k] = tr.track(f).uv_px
    t3 = clock()
    rms = float(np.sqrt(np.nanmean(np.sum((uv - truth) ** 2, axis=1))))
    return len(frames) / (t1 - t0), len(frames) / (t3 - t2), rms


def run(repeats: int = 5, n_frames: int = 400) -> dict:
    """Median over ``repeats`` of every measurement (see the module docstring)."""
    out: dict = {}
    _render_track_us(400)                                        # warm-up
    rt = [_render_track_us() for _ in range(repeats)]
    out["render_track_128_us"] = statistics.median(r[0] for r in rt)
    out["render_128_us"] = statistics.median(r[1] for r in rt)
    out["track_128_us"] = statistics.median(r[2] for r in rt)
    with tempfile.TemporaryDirectory() as d:
        for (w, h) in ((128, 128), (640, 480)):
            for ext in ("avi", "mp4"):
                path = Path(d) / f"bench_{w}x{h}.{ext}"
                _make_video(path, w, h, n_frames)
                rates = [_video_rates(path) for _ in range(repeats)]
                tag = f"{w}x{h}" + ("" if ext == "avi" else "_mp4")
                out[f"decode_{tag}_fps"] = statistics.median(r[0] for r in rates)
                out[f"track_{tag}_fps"] = statistics.median(r[1] for r in rates)
                out[f"track_{tag}_rms_px"] = statistics.median(r[2] for r in rates)
    out["targets"] = {"render_track_128_us": TARGET_RENDER_TRACK_US,
                      "track_640x480_fps": TARGET_TRACK_FPS}
    out["pass"] = bool(out["render_track_128_us"] <= TARGET_RENDER_TRACK_US
                       and out["track_640x480_fps"] >= TARGET_TRACK_FPS)
    return out


def main() -> None:
    r = run()
    rows = [
        ("render + track 128x128", f"{r['render_track_128_us']:.1f} us", f"<= {TARGET_RENDER_TRACK_US:g} us"),
        ("  render only", f"{r['render_128_us']:.1f} us", ""),
        ("  track only (ROI)", f"{r['track_128_us']:.1f} us", ""),
        ("decode FFV1 128x128", f"{r['decode_128x128_fps']:.0f} frames/s", "(reported)"),
        ("track 128x128 video (ROI)", f"{r['track_128x128_fps']:.0f} frames/s", ""),
        ("decode FFV1 640x480", f"{r['decode_640x480_fps']:.0f} frames/s", "(reported)"),
        ("track 640x480 FFV1 video (ROI)", f"{r['track_640x480_fps']:.0f} frames/s",
         f">= {TARGET_TRACK_FPS:g}"),
        ("RMS error 640x480 FFV1 (sigma 2)", f"{r['track_640x480_rms_px']:.3f} px", ""),
        ("decode mp4v 640x480", f"{r['decode_640x480_mp4_fps']:.0f} frames/s", "(reported)"),
        ("track 640x480 mp4v video (ROI)", f"{r['track_640x480_mp4_fps']:.0f} frames/s", ""),
        ("RMS error 640x480 mp4v (sigma 2)", f"{r['track_640x480_mp4_rms_px']:.3f} px", ""),
    ]
    w = max(len(a) for a, _, _ in rows)
    print(f"{'camera benchmark (median of 5 repeats)':<{w}}  {'measured':>18}  target")
    for a, b, c in rows:
        print(f"{a:<{w}}  {b:>18}  {c}")
    print("PASS" if r["pass"] else "FAIL")


if __name__ == "__main__":
    main()
