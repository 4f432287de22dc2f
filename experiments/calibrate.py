"""``vservo calibrate RECORDING JOINT_LOG``: the planar camera from a recording and the robot's joint log.

The recording is a video (tracked with the default tracker, or ``--set
tracker.…``) or a ``features.csv`` of ``vservo replay``; the joint log a CSV with
``t_s`` and either the end-effector position ``x_m, y_m`` or the encoder
angles ``q1..qn`` [rad] (a run's own ``log.csv`` has both; ``--robot`` takes
``X = FK(q)`` with the robot model).  Each valid frame is paired with the
position interpolated at its capture time (``t_s + time_offset_s``), and
:func:`camera.calibrate.fit_planar_camera` fits ``X_i = h R(θ) F (X − O) + C_i``
robustly.  A poor fit (residual, share of pairs that fit, image coverage) is
refused with exit 2 naming what is missing; a good one is printed and written
as a TOML of the configuration keys ``[camera] scale_px_per_m, rotation_deg``
(and ``handedness`` when it is not the looking-down camera's −1), which
``vservo run``, ``check`` and ``replay`` accept with ``--config``.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from camera import Tracker, TrackerParams, open_source, read_features_csv, track_source
from camera.calibrate import PlanarFit, fit_planar_camera, fit_problems
from camera.replay import dominant_reason_warning, reason_counts
from vsbase.errors import ParameterError
from vsbase.params import check_finite, check_frame_rate, check_positive, from_mapping, parse_assignment
from vservo.session import check_output_file, same_file, write_text_atomic

__all__ = ["joint_log_positions", "calibrate", "calibration_toml"]


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    try:
        with path.open(newline="") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise ParameterError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    except (UnicodeDecodeError, csv.Error):  # a binary file, a NUL byte
        raise ParameterError(f"{path}: is not a CSV text file (a header line of column names, then rows "
                             "of numbers)") from None
    if len(rows) < 2:
        raise ParameterError(f"{path}: expected a header and at least one row")
    head = [h.strip() for h in rows[0]]
    body = [(k, r) for k, r in enumerate(rows[1:], start=2) if r]
    for line, r in body:
        if len(r) < len(head):
            raise ParameterError(f"{path}: line {line} has {len(r)} values, the header {len(head)} columns")
    try:
        data = np.array([[float(v) for v in r[:len(head)]] for _, r in body], dtype=float)
    except ValueError as exc:
        raise ParameterError(f"{path}: a value is not a number ({exc})") from None
    return {h: data[:, j] for j, h in enumerate(head)}


def _check_increasing(path: Path, t: np.ndarray) -> None:
    """The joint log's ``t_s`` must be finite and increase from row to row (it is interpolated)."""
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise ParameterError(f"{path}: t_s = {t[bad[0]]} (data row {bad[0] + 1}) is not allowed: expected "
                             "finite timestamps [s]")
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        k = back[0] + 1
        raise ParameterError(f"{path}: t_s does not increase: {t[k]:g} s (data row {k + 1}) after {t[k - 1]:g} s; "
                             "the joint log's rows must be in time order, one per time")


def joint_log_positions(path: str | Path, robot: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(t_s, X_m (n, 2))`` from a joint log: ``x_m, y_m`` as they are, or ``FK(q1..qn)`` of ``robot``."""
    p = Path(path)
    cols = _read_csv(p)
    if "t_s" not in cols:
        raise ParameterError(f"{p}: the joint log needs a t_s column (timestamps [s])")
    t = cols["t_s"]
    _check_increasing(p, t)
    if robot is None:
        if not {"x_m", "y_m"} <= set(cols):
            raise ParameterError(f"{p}: no x_m, y_m columns; give --robot three_rrr|five_bar to take the position "
                                 "from the encoder angles q1..qn by the robot's forward kinematics")
        return t, np.column_stack([cols["x_m"], cols["y_m"]])
    import robots
    if robot not in ("three_rrr", "five_bar"):
        raise ParameterError(f"--robot = {robot!r} is not allowed: expected three_rrr or five_bar")
    model = robots.three_rrr() if robot == "three_rrr" else robots.five_bar()
    names = [f"q{i + 1}" for i in range(model.n_active)]
    if not set(names) <= set(cols):
        raise ParameterError(f"{p}: the {robot} needs the columns {', '.join(names)} (encoder angles [rad])")
    Q = np.column_stack([cols[n] for n in names])
    X = np.full((len(t), 2), np.nan)
    for k, q in enumerate(Q):
        try:
            X[k] = model.fk(q)
        except Exception:  # noqa: BLE001 - an angle set the model cannot close: that row is left out
            pass
    return t, X


def _features(recording: str | Path, tracker_sets: list[str], fps: float | None):
    p = Path(recording)
    if p.suffix.lower() == ".csv":
        return read_features_csv(p)
    sets = dict(parse_assignment(s) for s in tracker_sets)
    for key in sets:
        if not key.startswith("tracker."):
            raise ParameterError(f"--set {key} is not allowed: calibrate takes only the tracker's keys, "
                                 f"tracker.… (e.g. --set tracker.polarity=dark)")
    params = from_mapping(TrackerParams, {k.removeprefix("tracker."): v for k, v in sets.items()},
                          prefix="tracker.")
    with open_source(p, fps=fps) as src:
        return track_source(src, Tracker(params)), src.frame_size


def calibrate(recording: str | Path, joint_log: str | Path, *, robot: str | None = None,
              time_offset_s: float = 0.0, tracker_sets: list[str] | None = None, fps: float | None = None,
              frame_size: tuple[int, int] | None = None, threshold_px: float = 1.0) -> tuple[PlanarFit, list[str]]:
    """The fit and its problems (empty: usable); ``C_i`` is the image centre."""
    check_finite("--time-offset-s", time_offset_s)
    check_positive("--threshold-px", threshold_px)
    if fps is not None:
        check_frame_rate("--fps", fps)
    t_log, X_log = joint_log_positions(joint_log, robot)   # a bad joint log is refused before the tracking
    feats = _features(recording, list(tracker_sets or []), fps)
    if isinstance(feats, tuple):
        table, size = feats
    else:
        table, size = feats, frame_size
    table.valid = table.valid & np.isfinite(table.u_px) & np.isfinite(table.v_px)  # a hand-edited features.csv
    _check_tracked(recording, table)
    if size is None:
        size = (int(np.nanmax(table.u_px[table.valid])) + 1, int(np.nanmax(table.v_px[table.valid])) + 1)
    ok = np.all(np.isfinite(X_log), axis=1)
    t_log, X_log = t_log[ok], X_log[ok]
    if len(t_log) < 2:
        raise ParameterError(f"{joint_log}: fewer than 2 usable rows")
    t = table.t_s + time_offset_s
    inside = table.valid & (t >= t_log[0]) & (t <= t_log[-1])
    if not inside.any():
        raise ParameterError(f"calibration refused: no valid frame lies within the joint log's time span "
                             f"[{t_log[0]:g}, {t_log[-1]:g}] s (frames {table.t_s[0]:g}–{table.t_s[-1]:g} s; "
                             "--time-offset-s shifts them)")
    X = np.column_stack([np.interp(t[inside], t_log, X_log[:, j]) for j in range(2)])
    uv = table.uv_px[inside]
    center = ((size[0] - 1) / 2.0, (size[1] - 1) / 2.0)
    fit = fit_planar_camera(X, uv, c_px=center, threshold_px=threshold_px)
    return fit, fit_problems(fit)


def _check_tracked(recording: str | Path, table) -> None:
    """Refuse a recording with no frame, or none tracked (naming the dominant reason and what to try)."""
    if len(table) == 0:
        raise ParameterError(f"calibration refused: {recording} has no frames")
    if not table.valid.any():
        counts = reason_counts(table.reason, missing="invalid (no reason recorded)")
        why = dominant_reason_warning(counts, len(table)) or f"none of its {len(table)} frames is valid"
        raise ParameterError(f"calibration refused: no frame of {recording} was tracked: {why}")


def calibration_toml(fit: PlanarFit, source: str) -> str:
    """The TOML ``vservo run/check/replay --config`` accept (comments carry the rest of the fit)."""
    lines = [
        f"# vservo calibrate: planar camera fitted from {source}",
        f"# h = {fit.h_px_per_m:.6g} px/m, theta = {fit.theta_deg:.5f} deg, handedness = {fit.handedness:+d}, "
        f"O = ({fit.O_W_m[0]:.6g}, {fit.O_W_m[1]:.6g}) m at C_i = ({fit.c_px[0]:g}, {fit.c_px[1]:g}) px",
        f"# residual {fit.rms_px:.4f} px RMS, {fit.max_px:.4f} px max over {fit.n_inliers} of {fit.n_pairs} pairs; "
        f"the other handedness fits {fit.other_inliers} pairs",
        "[camera]",
        f"scale_px_per_m = {fit.h_px_per_m!r}",
        f"rotation_deg = {fit.theta_deg!r}",
    ]
    if fit.handedness != -1:
        lines.insert(3, "# handedness +1 (a mirror or a camera looking up): only `vservo replay` has the key "
                        "camera.handedness; the synthetic camera of `run`/`check` looks down (handedness -1)")
        lines.append(f"handedness = {fit.handedness}")
    return "\n".join(lines) + "\n"


def report(fit: PlanarFit) -> str:
    """The fit for the console."""
    return "\n".join([
        f"  h (scale)          {fit.h_px_per_m:.6g} px/m",
        f"  theta (rotation)   {fit.theta_deg:.5f} deg",
        f"  handedness         {fit.handedness:+d}  (the other fits only {fit.other_inliers} of the pairs)",
        f"  O at C_i           ({fit.O_W_m[0]:.6g}, {fit.O_W_m[1]:.6g}) m at ({fit.c_px[0]:g}, {fit.c_px[1]:g}) px",
        f"  residual           {fit.rms_px:.4f} px RMS, {fit.max_px:.4f} px max",
        f"  pairs              {fit.n_inliers} of {fit.n_pairs} fit ({100 * fit.inlier_share:.1f} %)",
        f"  image coverage     {fit.extent_px[0]:.1f} × {fit.extent_px[1]:.1f} px (5–95 %)",
    ])


def main(args) -> int:
    """``vservo calibrate`` (the parsed arguments of :mod:`vservo.cli`); returns the exit code."""
    out = check_output_file(args.out, "--out")   # before the video is tracked
    for what, path in (("the recording", args.recording), ("the joint log", args.joint_log)):
        if same_file(out, path):
            raise ParameterError(f"--out {str(out)!r} is not allowed: it is {what} ({path}), which it would "
                                 "overwrite; give another file name")
    fit, problems = calibrate(args.recording, args.joint_log, robot=args.robot, time_offset_s=args.time_offset_s,
                              tracker_sets=args.sets, fps=args.fps, threshold_px=args.threshold_px)
    print(f"planar camera from {args.recording} and {args.joint_log}:")
    print(report(fit))
    if problems:
        raise ParameterError("calibration refused: " + "; ".join(problems))
    write_text_atomic(out, calibration_toml(fit, str(args.recording)))
    print(f"written {out} (use it with --config)")
    return 0
