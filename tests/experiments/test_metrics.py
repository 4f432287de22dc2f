"""Step metrics against responses whose rise time, overshoot and settling are known in closed form."""

import math

import numpy as np
import pytest

from experiments.metrics import square_metrics, step_segment
from vservo.references import SquareWaveParams, SquareWaveReference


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
    ref = SquareWaveParams(center_px=tuple(c), amplitude_px=(A, A), frequency_hz=(f, f),
                           phase_rad=(0.0, math.pi / 2), prefilter_rad_s=0.0)
    for axis in range(2):
        raw = ref.raw_px(t)[:, axis]
        state = c[axis]
        for k in range(len(t)):  # exact first-order response to the raw square
            state = raw[k] + (state - raw[k]) * math.exp(-dt / tau)
            y[k, axis] = state
    m = square_metrics(t, y, np.ones(len(t), bool), ref)
    assert m["rise_time_s"] == pytest.approx(tau * math.log(9), abs=2e-3)
    assert m["overshoot_pct"] == pytest.approx(0.0, abs=1e-9)
    assert m["steady_state_error_px"] < 1e-6
    assert m["max_error_before_switch_px"] < 1e-6
    # u switches at 2.5, 5, 7.5 s; v at 1.25, 3.75, 6.25, 8.75 s — the last v segment is cut
    # to 1.25 s by the end of the run and is left out
    assert sorted(s["t_switch_s"] for s in m["segments"]) == pytest.approx(
        [1.25, 2.5, 3.75, 5.0, 6.25, 7.5], abs=1.5e-3)


def test_raw_levels_are_the_reference_s_own():
    # the metrics cut segments where the runner's reference switches: the same levels on the grid
    p = SquareWaveParams(center_px=(60.0, 70.0), amplitude_px=(16.0, 8.0), frequency_hz=(0.2, 0.5),
                         phase_rad=(0.3, math.pi / 2), prefilter_rad_s=0.0)
    ref = SquareWaveReference(p, 1e-3)
    t = np.arange(0, 10001) * 1e-3
    want = np.array([ref.xy(tk) for tk in t])
    np.testing.assert_array_equal(p.raw_px(t), want)
    assert len(np.unique(want[:, 0])) == 2 and len(np.unique(want[:, 1])) == 2


def test_square_metrics_count_the_measured_segments():
    # a run that ends before its first complete segment after a switch measured nothing; a full run did
    dt, f = 1e-3, 0.2
    ref = SquareWaveParams(center_px=(64.0, 64.0), amplitude_px=(16.0, 16.0), frequency_hz=(f, f),
                           phase_rad=(0.0, math.pi / 2), prefilter_rad_s=0.0)
    for duration, expected in ((2.0, 0), (10.0, 6)):
        t = np.arange(0, duration + dt / 2, dt)
        y = ref.raw_px(t).astype(float)
        m = square_metrics(t, y, np.ones(len(t), bool), ref)
        assert m["measured_segments"] == expected == len(m["segments"])
        if expected == 0:
            assert math.isnan(m["rise_time_s"]) and math.isnan(m["settling_time_s"])
