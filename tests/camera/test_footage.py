"""The tracker's defaults on footage made outside the project (issue 12).

Each scene: a 300-frame path of a 4.5 px disc (:mod:`tests.camera.footage`, rendered
independently of :mod:`camera.render`), tracked frame after frame by ``Tracker()`` with its
defaults (``polarity = "dark"`` for the dark marker).  Checked on the frames where the marker is
fully in view: the share of valid frames (>= 99 %; >= 97 % with a second marker), the RMS error
of the valid frames (<= 0.1 px clean, <= 0.2 px uneven or compressed), no valid frame more than
1 px off (no jump to another blob), and no valid frame while the marker is only partly in view.
"""

from __future__ import annotations

import numpy as np
import pytest

from camera import Tracker, TrackerParams, VideoFileSource
from tests.camera import footage as fg


def _score(tracker, frames, truth):
    uv = np.array([tracker.track(f).uv_px for f in frames])
    valid = np.isfinite(uv[:, 0])
    err = np.hypot(*(uv - truth).T)
    out = np.array([fg.partly_out(u, v) for u, v in truth])
    visible = np.array([not fg.partly_out(u, v, margin=1.0) for u, v in truth])
    share = valid[visible].mean()
    rms = float(np.sqrt(np.mean(err[valid] ** 2)))
    return share, rms, float(np.max(err[valid])), int(np.sum(valid & out)), valid


def _check(share, rms, worst, n_partial_valid, *, min_share=0.99, max_rms=0.1):
    assert share >= min_share, share
    assert rms <= max_rms, rms
    assert worst <= 1.0, worst
    assert n_partial_valid == 0


def _glints(truth):
    # a glint 4 px beyond the disc's edge at the path's top-right corner, and one far from the path
    k = int(np.argmax(truth[:, 0] + truth[:, 1]))
    d = truth[k] - (64.0, 64.0)
    near = truth[k] + (fg.R_PX + 4.0) * d / np.linalg.norm(d)
    return [tuple(near), (10.0, 118.0), (118.0, 10.0)]


@pytest.mark.parametrize("compress", [None, "jpeg"])
def test_glints_near_and_far_from_the_path(compress):
    rng = np.random.default_rng(1)
    truth = fg.path()
    glints = _glints(truth)
    frames = [fg.frame(fg.flat(), [(u, v, fg.R_PX)], glints=glints, rng=rng) for u, v in truth]
    if compress:
        frames = [fg.jpeg(f) for f in frames]
    # measured: clean 0.011 px RMS, JPEG q75 0.05 px RMS; all frames valid
    _check(*_score(Tracker(), frames, truth)[:4], max_rms=0.1 if compress is None else 0.2)


@pytest.mark.parametrize("from_start", [False, True])
def test_a_second_identical_marker_passing_close_by(from_start):
    rng = np.random.default_rng(2)
    truth = fg.path()
    k0 = 75
    # the other marker comes in from 60 px away, passes 11 px from the tracked one at frame k0 and leaves;
    # it shows up 40 frames before k0 (defaults), or is there from the first frame (then the start is
    # ambiguous and tracker.init_px names it)
    k = np.arange(len(truth))
    gap = 11.0 + 49.0 * np.clip(np.abs(k - k0) / 40.0, 0.0, 1.0)
    ang = 0.7 + 0.02 * (k - k0)
    other = truth + gap[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])
    shown = np.ones(len(k), bool) if from_start else np.abs(k - k0) <= 40
    frames = [fg.frame(fg.flat(), [(u, v, fg.R_PX)] + ([(a, b, fg.R_PX)] if s else []), rng=rng)
              for (u, v), (a, b), s in zip(truth, other, shown)]
    assert np.min(np.hypot(*(other - truth).T)) == pytest.approx(11.0)
    tr = Tracker(TrackerParams(init_px=tuple(truth[0]))) if from_start else Tracker()
    share, rms, worst, n_partial, _ = _score(tr, frames, truth)
    _check(share, rms, worst, n_partial, min_share=0.97)      # measured: all frames valid, 0.010 px RMS


def test_the_first_frame_with_two_markers_is_ambiguous_without_init_px():
    rng = np.random.default_rng(2)
    f = fg.frame(fg.flat(), [(30.0, 40.0, fg.R_PX), (90.0, 70.0, fg.R_PX)], rng=rng)
    res = Tracker().track(f)
    assert not res.valid and res.reason.startswith("ambiguous") and "(30.0, 40.0)" in res.reason


@pytest.mark.parametrize("compress", [None, "jpeg"])
def test_a_background_lit_unevenly_across_the_frame(compress):
    rng = np.random.default_rng(3)
    bg = fg.uneven()
    assert bg.max() - bg.min() > 100.0
    truth = fg.path()
    frames = [fg.frame(bg, [(u, v, fg.R_PX)], marker=250.0, rng=rng) for u, v in truth]
    if compress:
        frames = [fg.jpeg(f) for f in frames]
    _check(*_score(Tracker(), frames, truth)[:4], max_rms=0.2)
    # the first frame is searched in full: no false blob from the bright side
    res = Tracker().track(frames[0])
    assert res.valid and np.hypot(*(res.uv_px - truth[0])) < 0.2


@pytest.mark.parametrize("fourcc, ext", [("MJPG", "avi"), ("mp4v", "mp4")])
def test_motion_jpeg_and_mp4_videos(tmp_path, fourcc, ext):
    rng = np.random.default_rng(4)
    truth = fg.path()
    glints = _glints(truth)
    frames = [fg.frame(fg.flat(40.0), [(u, v, fg.R_PX)], glints=glints, rng=rng) for u, v in truth]
    path = fg.write_video(tmp_path / f"clip.{ext}", frames, fourcc)
    with VideoFileSource(path) as src:
        decoded = [f for _, _, f in src]
    assert len(decoded) == len(frames)
    _check(*_score(Tracker(), decoded, truth)[:4], max_rms=0.2)


def test_a_dark_marker_on_a_bright_background():
    rng = np.random.default_rng(5)
    truth = fg.path()
    frames = [fg.frame(fg.flat(220.0), [(u, v, fg.R_PX)], marker=30.0, rng=rng) for u, v in truth]
    _check(*_score(Tracker(TrackerParams(polarity="dark")), frames, truth)[:4])


def test_a_marker_entering_and_leaving_the_frame():
    rng = np.random.default_rng(6)
    n = 300
    t = np.arange(n)
    truth = np.column_stack([-12.0 + 152.0 * t / (n - 1), 50.0 + 20.0 * np.sin(2 * np.pi * t / n)])
    glints = [(64.0, 110.0)]
    frames = [fg.frame(fg.flat(), [(u, v, fg.R_PX)], glints=glints, rng=rng) for u, v in truth]
    share, rms, worst, n_partial, valid = _score(Tracker(), frames, truth)
    _check(share, rms, worst, n_partial)
    assert not valid[:3].any() and not valid[-3:].any()             # out of view at both ends
