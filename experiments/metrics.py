"""Step-response and tracking metrics computed from a run's log.

Square references (seed 001): each reference switch starts a segment that
lasts until the next switch of the same axis.  Within a segment with start
value ``y0`` (measured at the switch) and new level ``r``:

- rise time: 10 % → 90 % of ``r − y0``;
- overshoot: largest excursion past ``r``, in % of ``|r − y0|``;
- settling time: from the switch until ``|y − r|`` stays within 2 % of ``|r − y0|``;
- steady-state error: mean ``|r − y|`` over the last 20 % of the half-period.

A segment cut short by the end of the run is left out; the first segment
(from the initial condition, shorter than a half-period when the wave has a
phase) counts only towards the steady-state error.  ``measured_segments`` is
the number of segments the step metrics were measured on: with none (a run
shorter than its first complete segment after a switch), rise, overshoot and
settling are NaN because nothing was measured, not because the response never
rose or settled.
"""

from __future__ import annotations

import math

import numpy as np

from vservo.references import SquareWaveParams

__all__ = ["step_segment", "square_metrics", "circle_metrics"]


def _first_crossing(t: np.ndarray, x: np.ndarray, level: float) -> float:
    idx = np.nonzero(x >= level)[0]
    if idx.size == 0:
        return math.nan
    i = idx[0]
    if i == 0:
        return float(t[0])
    # linear interpolation between the samples around the crossing
    x0, x1 = x[i - 1], x[i]
    return float(t[i - 1] + (level - x0) / (x1 - x0) * (t[i] - t[i - 1]))


def step_segment(t: np.ndarray, y: np.ndarray, y0: float, r: float, settle_frac: float = 0.02) -> dict:
    """Rise time [s], overshoot [%] and settling time [s] of one segment starting at ``t[0]``."""
    delta = r - y0
    if abs(delta) < 1e-9 or len(t) < 3:
        return {"rise_time_s": math.nan, "overshoot_pct": math.nan, "settling_time_s": math.nan}
    x = (y - y0) / delta  # normalised: 0 at the start, 1 at the new level
    t10, t90 = _first_crossing(t, x, 0.1), _first_crossing(t, x, 0.9)
    overshoot = max(0.0, float(np.nanmax(x) - 1.0)) * 100.0
    outside = np.nonzero(np.abs(x - 1.0) > settle_frac)[0]
    if outside.size == 0:
        settling = 0.0
    elif outside[-1] == len(t) - 1:
        settling = math.nan  # never settled within the segment
    else:
        settling = float(t[outside[-1] + 1] - t[0])
    return {"rise_time_s": t90 - t10, "overshoot_pct": overshoot, "settling_time_s": settling}


def square_metrics(t: np.ndarray, y: np.ndarray, valid: np.ndarray, reference: SquareWaveParams) -> dict:
    """Square-reference metrics over both image axes.

    Parameters
    ----------
    t : (T,) control-tick times [s]
    y : (T, 2) measured feature [px] (NaN where invalid)
    valid : (T,) bool
    reference : SquareWaveParams
        The reference the run tracked; its unfiltered levels ``raw_px(t)``
        define the segments (one per level) and the levels to reach.
    """
    raw_uv = reference.raw_px(t)
    segs, sse, before = [], [], []
    for axis in range(2):
        raw = raw_uv[:, axis]
        half = 0.5 / reference.frequency_hz[axis]
        c = reference.center_px[axis]
        switches = [0] + list(np.nonzero(np.diff(raw) != 0)[0] + 1)
        for j, i0 in enumerate(switches):
            i1 = switches[j + 1] if j + 1 < len(switches) else len(t)
            tt, yy, ok = t[i0:i1], y[i0:i1, axis], valid[i0:i1]
            if ok.sum() < 3:
                continue
            span = tt[-1] - tt[0]
            r = raw[i0]
            y0 = c if i0 == 0 else y[i0 - 1, axis]
            if np.isnan(y0):
                y0 = yy[ok][0]
            ends = i1 < len(t)
            if not (ends or span >= half - 2 * (t[1] - t[0])):
                continue  # cut short by the end of the run
            tail = tt >= tt[-1] - 0.2 * min(span, half)
            sse.append(float(np.nanmean(np.abs(r - yy[tail & ok]))))
            if ends:
                before.append(float(abs(r - yy[ok][-1])))
            if i0 > 0:  # the first segment starts from the initial condition, not a switch
                m = step_segment(tt[ok], yy[ok], y0, r)
                m.update(axis="uv"[axis], t_switch_s=float(tt[0]), step_px=float(r - y0))
                segs.append(m)

    def mean(key):
        vals = [s[key] for s in segs if not math.isnan(s[key])]
        return float(np.mean(vals)) if vals else math.nan

    unsettled = sum(1 for s in segs if math.isnan(s["settling_time_s"]))
    return {
        "rise_time_s": mean("rise_time_s"),
        "overshoot_pct": mean("overshoot_pct"),
        "settling_time_s": mean("settling_time_s"),
        "unsettled_segments": unsettled,
        "measured_segments": len(segs),
        "steady_state_error_px": float(np.mean(sse)) if sse else math.nan,
        "max_error_before_switch_px": float(np.max(before)) if before else math.nan,
        "segments": segs,
    }


def circle_metrics(log, p_ref_m: np.ndarray, center_m, radius_m: float) -> dict:
    """CTC circle metrics: joint and velocity errors, torques, path errors."""
    n = 0
    while f"tau{n + 1}" in log:
        n += 1
    e_q = np.stack([log[f"q{i + 1}_ref"] - log[f"q{i + 1}"] for i in range(n)], axis=1)
    e_qd = np.stack([log[f"qd{i + 1}_ref"] - log[f"qd{i + 1}"] for i in range(n)], axis=1)
    tau = np.stack([log[f"tau{i + 1}"] for i in range(n)], axis=1)
    p = np.stack([log["x_m"], log["y_m"]], axis=1)
    radial = np.abs(np.hypot(p[:, 0] - center_m[0], p[:, 1] - center_m[1]) - radius_m)
    return {
        "max_joint_error_rad": np.max(np.abs(e_q), axis=0).tolist(),
        "max_joint_velocity_error_rad_s": np.max(np.abs(e_qd), axis=0).tolist(),
        "max_abs_torque_Nm": np.max(np.abs(tau), axis=0).tolist(),
        "max_path_error_m": float(np.max(radial)),
        "max_tracking_error_m": float(np.max(np.linalg.norm(p - p_ref_m, axis=1))),
    }
