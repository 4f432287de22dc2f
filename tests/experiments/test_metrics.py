"""Step metrics against responses whose rise time, overshoot and settling are known in closed form."""

import math

import numpy as np
import pytest

from experiments.metrics import square_levels, square_metrics, step_segment


def test_first_order_step():
    # y = 1 - exp(-t/τ): rise 10→90 % = τ ln 9, no overshoot, 2 % settling = τ ln 50
    tau = 0.1
    t = np.arange(0, 2, 1e-4)
    m = step_segment(t, 1 - np.exp(-t / tau), 0.0, 1.0)
    assert m["rise_time_s"] == pytest.approx(tau * math.log(9), abs=2e-4)
    assert m["overshoot_pct"] == 0.0
    assert m["settling_time_s"] == pytest.approx(tau * math.log(50), abs=2e-4)


def test_second_order_overshoot():
    # underdamped ζ = 0.3: overshoot 100·exp(-πζ/√(1-ζ²)) = 37.23 %
    z, wn = 0.3, 20.0
    wd = wn * math.sqrt(1 - z * z)
    t = np.arange(0, 3, 1e-4)
    y = 1 - np.exp(-z * wn * t) * (np.cos(wd * t) + z / math.sqrt(1 - z * z) * np.sin(wd * t))
    m = step_segment(t, y, 0.0, 1.0)
    assert m["overshoot_pct"] == pytest.approx(100 * math.exp(-math.pi * z / math.sqrt(1 - z * z)), rel=1e-3)


def test_square_metrics_on_perfect_first_order_tracking():
    dt, tau, A, f = 1e-3, 0.05, 16.0, 0.2
    t = np.arange(0, 10 + dt / 2, dt)
    c = np.array([64.0, 64.0])
    y = np.zeros((len(t), 2))
    for axis, ph in enumerate((0.0, 90.0)):
        raw = c[axis] + square_levels(t, A, f, ph)
        state = c[axis]
        for k in range(len(t)):  # exact first-order response to the raw square
            state = raw[k] + (state - raw[k]) * math.exp(-dt / tau)
            y[k, axis] = state
    m = square_metrics(t, y, np.ones(len(t), bool), c, A, f, (0.0, 90.0))
    assert m["rise_time_s"] == pytest.approx(tau * math.log(9), abs=2e-3)
    assert m["overshoot_pct"] == pytest.approx(0.0, abs=1e-9)
    assert m["steady_state_error_px"] < 1e-6
    assert m["max_error_before_switch_px"] < 1e-6
    # u switches at 2.5, 5, 7.5 s; v at 1.25, 3.75, 6.25, 8.75 s — the last v segment is cut
    # to 1.25 s by the end of the run and is left out
    assert sorted(s["t_switch_s"] for s in m["segments"]) == pytest.approx(
        [1.25, 2.5, 3.75, 5.0, 6.25, 7.5], abs=1.5e-3)
