"""The figures read without zooming: scaled units, legends off the data, limits inside, marks."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from experiments import plots
from vservo.runlog import RunLog


@pytest.mark.parametrize(("values", "unit", "factor", "label"), [
    ([0.0004, -0.00075], "rad", 1e3, "mrad"),
    ([4e-5, -7.5e-5], "rad", 1e6, "µrad"),
    ([0.014, 0.002], "rad", 1e3, "mrad"),
    ([6e-5], "m", 1e6, "µm"),
    ([1.7, -0.3], "N·m", 1.0, "N·m"),
    ([0.0, 0.0], "rad", 1.0, "rad"),
    ([np.nan, 2e-3], "rad", 1e3, "mrad"),
])
def test_scaled_units(values, unit, factor, label):
    k, lab = plots.scaled(values, unit)
    assert lab == label
    assert k == pytest.approx(factor)
    peak = k * np.nanmax(np.abs(values))
    assert peak == 0.0 or 0.1 <= peak < 100.0


def _log(n=2, T=200):
    cols = ["t_s", *[f"q{i + 1}" for i in range(n)], *[f"qd{i + 1}" for i in range(n)],
            *[f"tau{i + 1}" for i in range(n)], *[f"q{i + 1}_ref" for i in range(n)],
            *[f"qd{i + 1}_ref" for i in range(n)], "x_m", "y_m"]
    log = RunLog(cols, T)
    rng = np.random.default_rng(0)
    for k in range(T):
        t = k * 1e-3
        row = [t, *rng.normal(0, 1e-3, n), *rng.normal(0, 1e-3, n), *(1.5 * np.sin([t * 20, t * 30])),
               *rng.normal(0, 1e-3, n), *rng.normal(0, 1e-3, n),
               0.0775 + 0.05 * np.cos(t * 6), 0.35 + 0.05 * np.sin(t * 6)]
        log.append(row)
    return log


def _figure_of(monkeypatch):
    """Run a plot function and keep its figure (saving is real; the figure is inspected before closing)."""
    seen = {}
    real_close = plots.plt.close

    def keep(fig):
        seen["fig"] = fig
        real_close(fig)
    monkeypatch.setattr(plots.plt, "close", keep)
    return seen


def test_torque_limit_inside_axes_legend_outside_and_names(tmp_path, monkeypatch):
    seen = _figure_of(monkeypatch)
    labels = plots.FigureLabels(("θ2", "θ5"), "UNCERTIFIED")
    plots.torques(_log(), tmp_path, tau_max_Nm=np.array([1.7, 1.7]), labels=labels)
    fig = seen["fig"]
    ax = fig.axes[0]
    lo, hi = ax.get_ylim()
    assert lo < -1.7 and hi > 1.7                     # both limit lines strictly inside the frame
    leg = ax.get_legend()
    assert [t.get_text() for t in leg.get_texts()][:2] == ["τ θ2", "τ θ5"]
    fig.canvas.draw()
    lb = leg.get_window_extent()
    ab = ax.get_window_extent()
    assert lb.x0 >= ab.x1                               # the legend is right of the axes, off the data
    assert any(t.get_text() == "UNCERTIFIED" for t in fig.texts)
    assert (tmp_path / "torques.png").stat().st_size > 0


def test_joint_errors_scaled_to_the_data(tmp_path, monkeypatch):
    seen = _figure_of(monkeypatch)
    plots.joint_errors(_log(), tmp_path, "position")
    ax = seen["fig"].axes[0]
    assert ax.get_ylabel() == "error [mrad]"
    assert not seen["fig"].texts                      # no mark on a certified (or plain) run


def test_circle_path_has_a_radial_error_panel(tmp_path, monkeypatch):
    seen = _figure_of(monkeypatch)
    log = _log()
    t = log["t_s"]
    p_ref = np.stack([0.0775 + 0.05 * np.cos(t * 6), 0.35 + 0.05 * np.sin(t * 6)], axis=1)
    plots.plane_path(log, tmp_path, p_ref, (0.0775, 0.35), 0.05 - 60e-6)   # the path runs 60 µm outside
    fig = seen["fig"]
    assert len(fig.axes) == 2
    assert fig.axes[1].get_ylabel() == "radial error |p − c| − r [µm]"
    np.testing.assert_allclose(fig.axes[1].get_lines()[0].get_ydata(), 60.0, atol=1e-6)
    assert [ln.get_label() for ln in fig.axes[0].get_lines()][2:] == ["start", "desired start"]


def test_labels_for_a_refused_run():
    model = SimpleNamespace(joint_names=("θ2", "θ5"))
    setup = SimpleNamespace(plant=SimpleNamespace(model=model), certificate=SimpleNamespace(certified=False))
    assert plots.labels_for(setup) == plots.FigureLabels(("θ2", "θ5"), "UNCERTIFIED")
    setup = SimpleNamespace(plant=SimpleNamespace(), certificate=None)
    assert plots.labels_for(setup) == plots.FigureLabels(None, None)
