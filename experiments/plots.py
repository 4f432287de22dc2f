"""Figures of a run, like the seed papers' (PNG, readable without the code).

Every function takes the run's :class:`vservo.runlog.RunLog` and writes one
PNG, returning its path.  matplotlib runs on the non-interactive Agg backend.

Conventions, the same in every figure:

* legends sit outside the axes (never over the data);
* values are shown in a unit scaled to the data (rad → mrad → µrad, m → mm → µm,
  with the unit in the axis label), see :func:`scaled`;
* joints carry the robot's own names (the five-bar's θ2, θ5 as in the paper);
* a limit line (the actuator torque limit) lies inside the axes;
* the labels' ``mark`` (for instance ``"UNCERTIFIED"``) is written across the figure, so a
  figure of a run the certificate refused cannot be mistaken for a certified one;
* the start (and, where there is one, the target) is marked.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from vservo.runlog import RunLog  # noqa: E402

__all__ = ["FigureLabels", "labels_for", "scaled", "torques", "image_trajectory", "features", "image_error",
           "plane_path", "joint_errors"]

#: SI prefixes tried by :func:`scaled`, largest first: (factor, prefix)
_PREFIXES = ((1.0, ""), (1e-3, "m"), (1e-6, "µ"), (1e-9, "n"))


def scaled(values, unit: str) -> tuple[float, str]:
    """The factor and unit label that show ``values`` (in ``unit``) with a peak between 0.1 and 100.

    ``scaled([0.0004, -0.00075], "rad")`` is ``(1e3, "mrad")`` (a peak of 0.75 mrad);
    ``scaled([6e-5], "m")`` is ``(1e6, "µm")``.  Multiply the data by the factor and
    label the axis with the unit.  Values of 0.1 or more, an empty or all-zero
    array, and non-finite values keep the SI unit.
    """
    a = np.asarray(values, dtype=float)
    a = a[np.isfinite(a)]
    peak = float(np.max(np.abs(a))) if a.size else 0.0
    if peak == 0.0:
        return 1.0, unit
    for factor, prefix in _PREFIXES:
        if peak >= 0.1 * factor:
            return 1.0 / factor, prefix + unit
    factor, prefix = _PREFIXES[-1]
    return 1.0 / factor, prefix + unit


@dataclass(frozen=True)
class FigureLabels:
    """What every figure of one run shares.

    Parameters
    ----------
    joint_names : sequence of str or None
        The actuated joints' names (the five-bar's ``("θ2", "θ5")``); None: ``q1, q2, ...``.
    mark : str or None
        Written across every figure (``"UNCERTIFIED"`` for a run the certificate refused).
    """

    joint_names: tuple[str, ...] | None = None
    mark: str | None = None


def labels_for(setup: Any) -> FigureLabels:
    """The labels of a run's figures from its :class:`vservo.experiment.Setup`."""
    model = getattr(setup.plant, "model", None)
    names = getattr(model, "joint_names", None)
    cert = setup.certificate
    refused = cert is not None and not cert.certified
    return FigureLabels(tuple(names) if names else None, "UNCERTIFIED" if refused else None)


_PLAIN = FigureLabels()


def _save(fig, path: Path, labels: FigureLabels) -> Path:
    mark = labels.mark
    if mark:
        fig.text(0.5, 0.5, mark, ha="center", va="center", fontsize=28, color="red", alpha=0.25,
                 rotation=20, weight="bold", zorder=10)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def _legend(ax, ncol: int = 1) -> None:
    """A legend to the right of the axes, outside the data."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8, ncol=ncol,
              frameon=False)


def _n_joints(log: RunLog) -> int:
    n = 0
    while f"tau{n + 1}" in log:
        n += 1
    return n


def _names(log: RunLog, labels: FigureLabels) -> list[str]:
    n = _n_joints(log)
    joint_names = labels.joint_names
    if joint_names is None or len(joint_names) != n:
        return [f"q{i + 1}" for i in range(n)]
    return list(joint_names)


def torques(log: RunLog, out: Path, tau_max_Nm=None, title: str = "Actuator torques", *,
            labels: FigureLabels = _PLAIN) -> Path:
    """τ_i(t) [N·m] (scaled) with the actuator limit inside the axes."""
    fig, ax = plt.subplots(figsize=(7.5, 3.2))
    t = log["t_s"]
    names = _names(log, labels)
    tau = [log[f"tau{i + 1}"] for i in range(len(names))]
    lim = float(np.max(tau_max_Nm)) if tau_max_Nm is not None else None
    k, unit = scaled([*(np.abs(x).max(initial=0.0) for x in tau), lim or 0.0], "N·m")
    for name, x in zip(names, tau):
        ax.plot(t, k * x, lw=0.8, label=f"τ {name}")
    if lim is not None:
        ax.axhline(k * lim, color="k", ls=":", lw=0.8)
        ax.axhline(-k * lim, color="k", ls=":", lw=0.8, label="limit")
        peak = max(lim, *(float(np.nanmax(np.abs(x), initial=0.0)) for x in tau))
        ax.set_ylim(-1.12 * k * peak, 1.12 * k * peak)  # the limit lines inside the frame
    ax.set(xlabel="t [s]", ylabel=f"torque [{unit}]", title=title)
    ax.grid(alpha=0.3)
    _legend(ax)
    return _save(fig, out / "torques.png", labels)


def image_trajectory(log: RunLog, out: Path, size_px=(128, 128), *, labels: FigureLabels = _PLAIN) -> Path:
    """The measured feature in the image plane against the reference (u right, v down)."""
    fig, ax = plt.subplots(figsize=(5.8, 4.6))
    ok = log["valid"] > 0.5
    u, v = log["u_px"][ok], log["v_px"][ok]
    ax.plot(log["u_ref_px"], log["v_ref_px"], "k--", lw=1.0, label="reference X_i*")
    ax.plot(u, v, lw=0.8, label="measured X_i")
    if u.size:
        ax.plot(u[:1], v[:1], "go", ms=6, label="start", zorder=5)
    ax.plot(log["u_ref_px"][-1:], log["v_ref_px"][-1:], "rx", ms=8, mew=2, label="final target", zorder=5)
    ax.set(xlabel="u [px]", ylabel="v [px]", title="Image trajectory", aspect="equal")
    ax.invert_yaxis()  # v points down, as in the image
    ax.grid(alpha=0.3)
    _legend(ax)
    return _save(fig, out / "image_trajectory.png", labels)


def features(log: RunLog, out: Path, *, labels: FigureLabels = _PLAIN) -> Path:
    """u(t), v(t) against u*(t), v*(t) [px] (the papers' Fig. 6/7 panels)."""
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 4.6), sharex=True)
    t = log["t_s"]
    for ax, c in zip(axes, ("u", "v")):
        ax.plot(t, log[f"{c}_ref_px"], "k--", lw=1.0, label=f"{c}* (reference)")
        ax.plot(t, log[f"{c}_px"], lw=0.8, label=f"{c} (measured)")
        ax.set_ylabel(f"{c} [px]")
        ax.grid(alpha=0.3)
        _legend(ax)
    axes[0].set_title("Image features against the reference")
    axes[-1].set_xlabel("t [s]")
    return _save(fig, out / "features.png", labels)


def image_error(log: RunLog, out: Path, *, labels: FigureLabels = _PLAIN) -> Path:
    """Image error per axis X_i* − X_i [px]."""
    fig, ax = plt.subplots(figsize=(7.5, 3.2))
    t = log["t_s"]
    ax.plot(t, log["u_ref_px"] - log["u_px"], lw=0.8, label="u* − u")
    ax.plot(t, log["v_ref_px"] - log["v_px"], lw=0.8, label="v* − v")
    ax.set(xlabel="t [s]", ylabel="image error [px]", title="Image error per axis")
    ax.grid(alpha=0.3)
    _legend(ax)
    return _save(fig, out / "image_error.png", labels)


def plane_path(log: RunLog, out: Path, p_ref_m: np.ndarray, center_m=None, radius_m: float | None = None, *,
               labels: FigureLabels = _PLAIN) -> Path:
    """End-effector path in the plane [mm] against the desired one.

    With ``center_m`` and ``radius_m`` (a circle), a second panel shows the
    radial error ``|p − c| − r`` against time in a unit scaled to it (µm for
    the computed-torque circle), which the path itself cannot show.
    """
    circle = center_m is not None and radius_m is not None
    if circle:
        fig, (ax, ax_r) = plt.subplots(1, 2, figsize=(10.5, 4.4), gridspec_kw={"width_ratios": [1, 1.3]})
    else:
        fig, ax = plt.subplots(figsize=(5.8, 4.6))
    x, y = log["x_m"] * 1e3, log["y_m"] * 1e3
    ax.plot(p_ref_m[:, 0] * 1e3, p_ref_m[:, 1] * 1e3, "k--", lw=1.0, label="desired")
    ax.plot(x, y, lw=0.8, label="end-effector")
    ax.plot(x[:1], y[:1], "go", ms=6, label="start", zorder=5)
    ax.plot(p_ref_m[:1, 0] * 1e3, p_ref_m[:1, 1] * 1e3, "rx", ms=8, mew=2, label="desired start", zorder=5)
    ax.set(xlabel="x [mm]", ylabel="y [mm]", title="End-effector path", aspect="equal")
    ax.grid(alpha=0.3)
    if circle:
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=2, fontsize=8, frameon=False)
        radial = np.hypot(log["x_m"] - center_m[0], log["y_m"] - center_m[1]) - radius_m
        k, unit = scaled(radial, "m")
        ax_r.plot(log["t_s"], k * radial, lw=0.8)
        ax_r.axhline(0.0, color="k", lw=0.6)
        ax_r.set(xlabel="t [s]", ylabel=f"radial error |p − c| − r [{unit}]", title="Distance from the circle")
        ax_r.grid(alpha=0.3)
        fig.tight_layout()
    else:
        _legend(ax)
    return _save(fig, out / "path.png", labels)


def joint_errors(log: RunLog, out: Path, kind: str = "position", *,
                 labels: FigureLabels = _PLAIN) -> Path:
    """Joint position errors θ_d − θ (or velocity errors ω_d − ω), in a unit scaled to the data."""
    fig, ax = plt.subplots(figsize=(7.5, 3.2))
    t = log["t_s"]
    names = _names(log, labels)
    prefix = "q" if kind == "position" else "qd"
    errs = [log[f"{prefix}{i + 1}_ref"] - log[f"{prefix}{i + 1}"] for i in range(len(names))]
    k, unit = scaled(np.concatenate(errs) if errs else [], "rad" if kind == "position" else "rad/s")
    for name, e in zip(names, errs):
        ax.plot(t, k * e, lw=0.8, label=name)
    name = "joint_errors.png" if kind == "position" else "velocity_errors.png"
    ax.set(xlabel="t [s]", ylabel=f"error [{unit}]",
           title="Joint position errors" if kind == "position" else "Joint velocity errors")
    ax.grid(alpha=0.3)
    _legend(ax)
    return _save(fig, out / name, labels)
