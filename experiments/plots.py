"""Figures of a run, like the seed papers' (PNG, readable without the code).

Every function takes the run's :class:`vservo.runlog.RunLog` and writes one
PNG, returning its path.  matplotlib runs on the non-interactive Agg backend.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from vservo.runlog import RunLog  # noqa: E402


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _n_joints(log: RunLog) -> int:
    n = 0
    while f"tau{n + 1}" in log:
        n += 1
    return n


def torques(log: RunLog, out: Path, tau_max_Nm=None, title: str = "Actuator torques") -> Path:
    """τ_i(t) [N·m] with the actuator limit."""
    fig, ax = plt.subplots(figsize=(7, 3.2))
    t = log["t_s"]
    for i in range(_n_joints(log)):
        ax.plot(t, log[f"tau{i + 1}"], lw=0.8, label=f"τ{i + 1}")
    if tau_max_Nm is not None:
        lim = float(np.max(tau_max_Nm))
        ax.axhline(lim, color="k", ls=":", lw=0.8)
        ax.axhline(-lim, color="k", ls=":", lw=0.8, label="limit")
    ax.set(xlabel="t [s]", ylabel="torque [N·m]", title=title)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8, ncol=4)
    return _save(fig, out / "torques.png")


def image_trajectory(log: RunLog, out: Path, size_px=(128, 128)) -> Path:
    """The measured feature in the image plane against the reference (u right, v down)."""
    fig, ax = plt.subplots(figsize=(4.6, 4.6))
    ok = log["valid"] > 0.5
    ax.plot(log["u_ref_px"], log["v_ref_px"], "k--", lw=1.0, label="reference X_i*")
    ax.plot(log["u_px"][ok], log["v_px"][ok], lw=0.8, label="measured X_i")
    ax.plot(log["u_px"][ok][:1], log["v_px"][ok][:1], "go", ms=4, label="start")
    ax.set(xlabel="u [px]", ylabel="v [px]", title="Image trajectory", aspect="equal")
    ax.invert_yaxis()  # v points down, as in the image
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, out / "image_trajectory.png")


def features(log: RunLog, out: Path) -> Path:
    """u(t), v(t) against u*(t), v*(t) [px] (the papers' Fig. 6/7 panels)."""
    fig, axes = plt.subplots(2, 1, figsize=(7, 4.6), sharex=True)
    t = log["t_s"]
    for ax, c in zip(axes, ("u", "v")):
        ax.plot(t, log[f"{c}_ref_px"], "k--", lw=1.0, label=f"{c}* (reference)")
        ax.plot(t, log[f"{c}_px"], lw=0.8, label=f"{c} (measured)")
        ax.set_ylabel(f"{c} [px]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[0].set_title("Image features against the reference")
    axes[-1].set_xlabel("t [s]")
    return _save(fig, out / "features.png")


def image_error(log: RunLog, out: Path) -> Path:
    """Image error per axis X_i* − X_i [px]."""
    fig, ax = plt.subplots(figsize=(7, 3.2))
    t = log["t_s"]
    ax.plot(t, log["u_ref_px"] - log["u_px"], lw=0.8, label="u* − u")
    ax.plot(t, log["v_ref_px"] - log["v_px"], lw=0.8, label="v* − v")
    ax.set(xlabel="t [s]", ylabel="image error [px]", title="Image error per axis")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    return _save(fig, out / "image_error.png")


def plane_path(log: RunLog, out: Path, p_ref_m: np.ndarray) -> Path:
    """End-effector path in the plane [mm] against the desired one."""
    fig, ax = plt.subplots(figsize=(4.6, 4.6))
    ax.plot(p_ref_m[:, 0] * 1e3, p_ref_m[:, 1] * 1e3, "k--", lw=1.0, label="desired")
    ax.plot(log["x_m"] * 1e3, log["y_m"] * 1e3, lw=0.8, label="end-effector")
    ax.set(xlabel="x [mm]", ylabel="y [mm]", title="End-effector path", aspect="equal")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, out / "path.png")


def joint_errors(log: RunLog, out: Path, kind: str = "position") -> Path:
    """Joint position errors θ_d − θ [rad] (or velocity errors ω_d − ω [rad/s])."""
    fig, ax = plt.subplots(figsize=(7, 3.2))
    t = log["t_s"]
    n = _n_joints(log)
    for i in range(n):
        if kind == "position":
            e = log[f"q{i + 1}_ref"] - log[f"q{i + 1}"]
        else:
            e = log[f"qd{i + 1}_ref"] - log[f"qd{i + 1}"]
        ax.plot(t, e, lw=0.8, label=f"joint {i + 1}")
    unit = "rad" if kind == "position" else "rad/s"
    name = "joint_errors.png" if kind == "position" else "velocity_errors.png"
    ax.set(xlabel="t [s]", ylabel=f"error [{unit}]",
           title="Joint position errors" if kind == "position" else "Joint velocity errors")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    return _save(fig, out / name)
