"""Reference generators: square waves through D(s) = 20/(s+20) (exact), steps, circles."""

import math

import numpy as np
import pytest

from vsbase.errors import ParameterError
from vservo.references import (
    CartesianCircle,
    CartesianCircleParams,
    ConstantReference,
    ImageCircleParams,
    ImageCircleReference,
    SquareWaveParams,
    SquareWaveReference,
    StepParams,
    StepReference,
)

DT = 1e-3


def test_square_wave_through_prefilter_is_the_exact_continuous_response():
    p = SquareWaveParams(center_px=(64.0, 60.0), amplitude_px=(16.0, 8.0), frequency_hz=(0.2, 0.5))
    ref = SquareWaveReference(p, DT)
    ts = np.arange(0, 6000) * DT
    out = np.array([ref(t) for t in ts])
    # axis 0: +16 on [0, 2.5) s, -16 on [2.5, 5) s; the prefilter starts at the centre
    k1 = 2500
    y0 = 64.0 + 16.0 * (1 - np.exp(-20.0 * ts[:k1]))   # continuous D(s) response, exact at the ticks
    assert np.allclose(out[:k1, 0], y0, atol=1e-9)
    yk = y0[-1] + (64.0 + 16.0 * (1 - math.exp(-20.0 * 2.5)) - y0[-1])  # value at t = 2.5 s
    t2 = ts[k1:5000] - 2.5
    assert np.allclose(out[k1:5000, 0], 48.0 + (yk - 48.0) * np.exp(-20.0 * t2), atol=1e-9)
    # axis 1 switches at 1 s with 0.5 Hz
    assert out[999, 1] > 67.9 and out[1500, 1] < 52.1


def test_square_wave_without_prefilter_and_reset():
    p = SquareWaveParams(prefilter_rad_s=0.0)
    ref = SquareWaveReference(p, DT)
    assert ref.xy(0.0) == (80.0, 80.0)
    assert ref.xy(2.6) == (48.0, 48.0)
    with pytest.raises(ParameterError):
        ref.xy(1.0)
    ref.reset()
    assert ref.xy(1.0) == (80.0, 80.0)


def test_step_and_constant_and_image_circle():
    s = StepReference(StepParams(initial_px=(0.0, 0.0), final_px=(10.0, -5.0), t_step_s=0.5), DT)
    assert s.xy(0.499) == (0.0, 0.0) and s.xy(0.5) == (10.0, -5.0)
    c = ConstantReference((3.0, 4.0))
    assert np.array_equal(c(12.0), [3.0, 4.0])
    circ = ImageCircleReference(ImageCircleParams(center_px=(64, 64), radius_px=10, period_s=2.0))
    pts = np.array([circ(t) for t in np.linspace(0, 2, 50)])
    assert np.allclose(np.linalg.norm(pts - 64.0, axis=1), 10.0)


def test_cartesian_circle_derivatives():
    c = CartesianCircle(CartesianCircleParams(period_s=3.0))
    assert np.allclose(c(0.0), [0.0775 + 0.05, 0.35])
    for t in (0.1, 0.77, 2.9):
        p, v, a = c.sample(t)
        d = 1e-6
        pp, vp, _ = c.sample(t + d)
        pm, vm, _ = c.sample(t - d)
        assert np.allclose((pp - pm) / (2 * d), v, rtol=1e-6, atol=1e-9)
        assert np.allclose((vp - vm) / (2 * d), a, rtol=1e-6, atol=1e-8)
        assert np.linalg.norm(p - np.array([0.0775, 0.35])) == pytest.approx(0.05)


@pytest.mark.parametrize("kw,name", [({"amplitude_px": (-1.0, 1.0)}, "amplitude_px"),
                                     ({"frequency_hz": (0.0, 1.0)}, "frequency_hz"),
                                     ({"prefilter_rad_s": math.nan}, "prefilter_rad_s"),
                                     ({"center_px": (1.0,)}, "center_px")])
def test_bad_square_params(kw, name):
    with pytest.raises(ParameterError, match=name):
        SquareWaveParams(**kw)
