"""A video drawn from a run's log, for runs with no camera in the loop (the computed-torque circle).

A witness camera looks straight down at the robot: the links (from the
logged joint angles through the model's kinematics), the end-effector marker,
the desired path and the desired point.  Nothing of this reaches the
controller; the video only shows what the robot did, at real time.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from camera import PinholeCamera, Recorder, Renderer, RenderStyle
from vservo.runlog import RunLog

__all__ = ["witness_camera", "write_log_video"]


def witness_camera(points_W: np.ndarray, width_px: int = 320, height_px: int = 320, margin: float = 0.15,
                   fps: float = 50.0) -> PinholeCamera:
    """A camera looking down at the plane that frames ``points_W`` (n, 2) [m] with a margin."""
    P = np.asarray(points_W, dtype=float)
    lo, hi = P.min(axis=0), P.max(axis=0)
    span = float(np.max(hi - lo)) * (1.0 + 2.0 * margin) or 0.1
    scale = min(width_px, height_px) / span
    return PinholeCamera.looking_down(tuple(0.5 * (lo + hi)), height_m=1.0, scale_px_per_m=scale,
                                      rotation_rad=0.0, width=width_px, height=height_px, fps=fps,
                                      exposure_s=0.0, latency_s=0.0)


def write_log_video(out_dir: Path, log: RunLog, joint_points, segments: list[tuple[int, int]],
                    p_ref_m: np.ndarray, *, fps: float = 50.0, name: str = "camera.mp4") -> list[Path]:
    """Draw ``log`` at ``fps`` frames per simulated second into ``out_dir / name`` (mp4v) and its sidecar.

    Parameters
    ----------
    log : RunLog
        With ``t_s``, ``q1..qn``, ``x_m``, ``y_m``.
    joint_points : callable
        ``q → (k, 2)`` joint positions [m] (the model's kinematics).
    segments : list of (int, int)
        The links as pairs of indices into ``joint_points(q)``.
    p_ref_m : (T, 2) array
        The desired end-effector position at each log row [m].
    """
    t = log["t_s"]
    n = 0
    while f"q{n + 1}" in log:
        n += 1
    q = np.stack([log[f"q{i + 1}"] for i in range(n)], axis=1)
    rows = np.unique(np.searchsorted(t, np.arange(t[0], t[-1] + 1e-12, 1.0 / fps) - 1e-12))
    pts = np.concatenate([np.asarray(joint_points(q[k])) for k in rows[:: max(1, len(rows) // 20)]]
                         + [p_ref_m])
    cam = witness_camera(pts, fps=fps)
    # a 3 px marker and light links on the dark background (the camera is 1 m up: fx px = fx px/m)
    renderer = Renderer(cam, RenderStyle(marker_radius_m=3.0 / cam.fx, links=150, link_width_px=3))
    path_px = np.round(cam.project(np.column_stack([p_ref_m, np.zeros(len(p_ref_m))]))).astype(np.int32)
    rec = Recorder(Path(out_dir) / name, fps, (cam.width, cam.height), color=True)
    try:
        for k in rows:
            J = np.asarray(joint_points(q[k]))
            links = np.array([[J[a], J[b]] for a, b in segments])
            grey = renderer.render(np.array([[log["x_m"][k], log["y_m"][k]]]), links_W=links)
            img = cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)
            cv2.polylines(img, [path_px.reshape(-1, 1, 2)], False, (0, 160, 0), 1, cv2.LINE_AA)
            ref = cam.project(np.array([[*p_ref_m[k], 0.0]]))[0]
            if np.all(np.isfinite(ref)):
                cv2.drawMarker(img, (int(round(ref[0])), int(round(ref[1]))), (0, 220, 0), cv2.MARKER_CROSS, 12, 1)
            cv2.putText(img, f"t = {t[k]:6.3f} s", (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1,
                        cv2.LINE_AA)
            rec.write(img, float(t[k]), p_true_m=(log["x_m"][k], log["y_m"][k]))
    finally:
        rec.close()
    return [rec.path, rec.sidecar]
