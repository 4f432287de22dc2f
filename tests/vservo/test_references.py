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
    with pytest.raises(ParameterError, match="^" + name):
        SquareWaveParams(**kw)


# ----------------------------------------------------------------------------- gaps found by mutation testing
def test_pairs_are_checked_element_by_element_with_their_index():
    # _check_pair: a pair must be a tuple or list of 2, each element checked under "name[i]"
    with pytest.raises(ParameterError, match=r"center_px = \(1\.0, 2\.0, 3\.0\) is not allowed: expected 2 numbers"):
        SquareWaveParams(center_px=(1.0, 2.0, 3.0))
    with pytest.raises(ParameterError, match="^center_px = array.* is not allowed: expected 2 numbers"):
        SquareWaveParams(center_px=np.array([1.0, 2.0]))
    with pytest.raises(ParameterError, match=r"^center_px\[1\] = nan is not allowed"):
        SquareWaveParams(center_px=(1.0, math.nan))
    nonneg = r"^amplitude_px\[1\] = -1\.0 is not allowed: expected a finite number >= 0"
    with pytest.raises(ParameterError, match=nonneg):
        SquareWaveParams(amplitude_px=(1.0, -1.0))
    with pytest.raises(ParameterError, match=r"^frequency_hz\[1\] = 0\.0 is not allowed: expected a finite number > 0"):
        SquareWaveParams(frequency_hz=(1.0, 0.0))
    with pytest.raises(ParameterError, match=r"^phase_rad\[0\] = inf is not allowed"):
        SquareWaveParams(phase_rad=(math.inf, 0.0))
    with pytest.raises(ParameterError, match="^prefilter_rad_s = -1.0 is not allowed"):
        SquareWaveParams(prefilter_rad_s=-1.0)
    SquareWaveParams(amplitude_px=(0.0, 0.0), prefilter_rad_s=0.0)   # the limits that are allowed


@pytest.mark.parametrize("kw,name", [({"initial_px": (0.0, math.nan)}, r"initial_px\[1\]"),
                                     ({"final_px": (1.0,)}, "final_px"),
                                     ({"t_step_s": -1e-3}, "t_step_s"),
                                     ({"prefilter_rad_s": -1.0}, "prefilter_rad_s")])
def test_bad_step_params(kw, name):
    with pytest.raises(ParameterError, match="^" + name + " = "):   # the key itself, not a longer name
        StepParams(**kw)


@pytest.mark.parametrize("kw,name", [({"center_px": (0.0, math.nan)}, r"center_px\[1\]"),
                                     ({"radius_px": -1.0}, "radius_px"),
                                     ({"period_s": 0.0}, "period_s"),
                                     ({"phase_rad": math.nan}, "phase_rad"),
                                     ({"direction": 0}, "direction")])
def test_bad_image_circle_params(kw, name):
    with pytest.raises(ParameterError, match="^" + name + " = "):   # the key itself, not a longer name
        ImageCircleParams(**kw)


@pytest.mark.parametrize("kw,name", [({"center_m": (0.0,)}, "center_m"),
                                     ({"diameter_m": 0.0}, "diameter_m"),
                                     ({"period_s": -1.0}, "period_s"),
                                     ({"phase_rad": math.inf}, "phase_rad"),
                                     ({"direction": 2}, "direction")])
def test_bad_cartesian_circle_params(kw, name):
    with pytest.raises(ParameterError, match="^" + name + " = "):   # the key itself, not a longer name
        CartesianCircleParams(**kw)


def test_square_wave_prefilter_against_scipy_zoh_discretisation():
    # an independent reference: D(s) = ω/(s+ω) discretised by scipy (ZOH) and simulated by dlsim on the raw
    # signal sampled at the ticks, from the centre (start_at_center) or from the first raw value
    from scipy import signal

    w = 20.0
    num, den, _ = signal.cont2discrete(([w], [1.0, w]), DT, method="zoh")
    for start_at_center in (True, False):
        p = SquareWaveParams(center_px=(60.0, 70.0), amplitude_px=(12.0, 5.0), frequency_hz=(0.7, 1.3),
                             phase_rad=(0.4, -2.0), prefilter_rad_s=w, start_at_center=start_at_center)
        ref = SquareWaveReference(p, DT)
        ts = np.arange(3000) * DT
        got = np.array([ref.xy(t) for t in ts])
        raw = p.raw_px(ts)
        for j in range(2):
            y0 = p.center_px[j] if start_at_center else raw[0, j]
            # y = y0 + D(z)(raw − y0): dlsim from zero state on the deviation from the start
            _, y = signal.dlsim((np.trim_zeros(num.ravel(), "f"), den, DT), raw[:, j] - y0)
            np.testing.assert_allclose(got[:, j], y0 + y.ravel(), rtol=0, atol=1e-10)
    # without the centre start the first value is the raw one, held until the first switch
    ref = SquareWaveReference(SquareWaveParams(start_at_center=False), DT)
    assert ref.xy(0.0) == (80.0, 80.0) and ref.xy(1.0) == (80.0, 80.0)


def test_square_wave_phase_and_the_raw_signal_agree_with_the_stepped_reference():
    # phase π: the wave starts in its low half; raw_px is the same arithmetic as the per-tick reference
    p = SquareWaveParams(phase_rad=(math.pi, 0.0), prefilter_rad_s=0.0)
    ref = SquareWaveReference(p, DT)
    assert ref.xy(0.0) == (48.0, 80.0)
    ts = np.arange(0, 12000, 7) * DT                     # switch instants (k·2.5 s) included
    np.testing.assert_array_equal(np.array([ref.xy(t) for t in ts]), p.raw_px(ts))
    assert p.raw_px(2.5).shape == (1, 2) and tuple(p.raw_px(2.5)[0]) == (80.0, 48.0)


def test_stepped_references_round_to_the_nearest_tick_and_refuse_going_back():
    ref = SquareWaveReference(SquareWaveParams(), DT)
    a = ref.xy(0.0104)                                   # tick 10
    assert ref.xy(0.0096) == a                           # also tick 10 (nearest), not "going back"
    assert ref.xy(0.0106) != a                           # tick 11
    with pytest.raises(ParameterError, match=r"t_s = 0\.005 is before the last call: reset\(\) the reference first"):
        ref.xy(0.005)
    out = ref(0.0106)
    assert isinstance(out, np.ndarray) and out.shape == (2,) and tuple(out) == ref.xy(0.0106)
    ref.reset()
    fresh = SquareWaveReference(SquareWaveParams(), DT)
    assert ref.xy(0.02) == fresh.xy(0.02)                # reset() is a fresh start


def test_step_reference_switches_on_the_first_tick_at_or_after_the_step_and_its_prefilter_is_exact():
    s = StepReference(StepParams(initial_px=(1, 2), final_px=(3, 4), t_step_s=0.0005), DT)
    assert s.xy(0.0) == (1.0, 2.0) and s.xy(0.001) == (3.0, 4.0)
    assert all(type(v) is float for v in s.xy(0.001))
    w, ks = 20.0, 100                                     # step at tick 100 (t = 0.1 s)
    s = StepReference(StepParams(initial_px=(64.0, 64.0), final_px=(80.0, 56.0), t_step_s=0.1,
                                 prefilter_rad_s=w), DT)
    ys = np.array([s.xy(k * DT) for k in range(400)])
    assert np.all(ys[:ks + 1] == 64.0)                    # the lag sees the step one tick later (ZOH)
    k = np.arange(ks, 400)
    decay = np.exp(-w * (k - ks) * DT)
    np.testing.assert_allclose(ys[ks:, 0], 80.0 - 16.0 * decay, atol=1e-10)
    np.testing.assert_allclose(ys[ks:, 1], 56.0 + 8.0 * decay, atol=1e-10)


def test_constant_reference_is_floats_and_validated():
    c = ConstantReference((3, 4))
    c.reset()
    assert c.xy(5.0) == (3.0, 4.0) and all(type(v) is float for v in c.xy(0.0))
    with pytest.raises(ParameterError, match=r"^target_px = \(1\.0,\) is not allowed: expected 2 numbers"):
        ConstantReference((1.0,))
    with pytest.raises(ParameterError, match=r"^target_px\[0\] = nan is not allowed"):
        ConstantReference((math.nan, 1.0))


def test_image_circle_start_direction_and_phase():
    p = ImageCircleParams(center_px=(60.0, 50.0), radius_px=10.0, period_s=4.0)
    c = ImageCircleReference(p)
    c.reset()
    assert c.xy(0.0) == pytest.approx((70.0, 50.0))
    assert c.xy(1.0) == pytest.approx((60.0, 60.0))       # a quarter period: +v with direction +1
    cw = ImageCircleReference(ImageCircleParams(center_px=(60.0, 50.0), radius_px=10.0, period_s=4.0,
                                                direction=-1, phase_rad=math.pi / 2))
    assert cw.xy(0.0) == pytest.approx((60.0, 40.0))      # phase π/2, mirrored in v
    assert cw.xy(1.0) == pytest.approx((50.0, 50.0))
    assert np.array_equal(cw(1.0), np.array(cw.xy(1.0)))


def test_cartesian_circle_direction_phase_and_attributes():
    p = CartesianCircleParams(center_m=(0.1, 0.3), diameter_m=0.04, period_s=2.0, phase_rad=math.pi / 2,
                              direction=-1)
    c = CartesianCircle(p)
    c.reset()
    assert c.omega == pytest.approx(math.pi) and c.radius_m == pytest.approx(0.02)
    pos, vel, acc = c.sample(0.0)
    np.testing.assert_allclose(pos, [0.1, 0.28], atol=1e-15)            # c + r (cos φ0, −sin φ0)
    np.testing.assert_allclose(vel, [-0.02 * math.pi, 0.0], atol=1e-15)
    np.testing.assert_allclose(acc, [0.0, 0.02 * math.pi ** 2], atol=1e-15)
    for t in (0.13, 0.9):                                  # derivatives with the mirrored direction
        d = 1e-6
        pp, vp, _ = c.sample(t + d)
        pm, vm, _ = c.sample(t - d)
        p0, v0, a0 = c.sample(t)
        np.testing.assert_allclose((pp - pm) / (2 * d), v0, rtol=1e-6, atol=1e-10)
        np.testing.assert_allclose((vp - vm) / (2 * d), a0, rtol=1e-6, atol=1e-9)
    np.testing.assert_array_equal(c(0.4), c.sample(0.4)[0])


def test_stepped_references_check_their_period_and_keep_their_params():
    p = SquareWaveParams()
    with pytest.raises(ParameterError, match=r"^dt_s = 0\.0 is not allowed"):
        SquareWaveReference(p, 0.0)
    assert SquareWaveReference(p, DT).params is p
    s = StepParams()
    assert StepReference(s, DT).params is s


def test_a_slow_prefilter_still_filters():
    # any ω > 0 is a prefilter (ω = 0.5 rad/s here: after 1 s the reference has covered 1 − e^{−0.5} of the step)
    ref = SquareWaveReference(SquareWaveParams(prefilter_rad_s=0.5), DT)
    u, v = [ref.xy(k * DT) for k in range(1001)][-1]
    assert u == pytest.approx(64.0 + 16.0 * (1.0 - math.exp(-0.5 * 1.0)), abs=1e-9) and u == v


def test_half_period_boundary_is_the_low_half():
    # "+1 if frac(f t + φ/2π) < ½ else −1": a phase whose computed frac (with the 1e-9 allowance) is ½ exactly
    phase = 3.1415926473066076
    assert (phase / (2 * math.pi) + 1e-9) % 1.0 == 0.5
    for phases, low in (((phase, 0.0), (48.0, 80.0)), ((0.0, phase), (80.0, 48.0))):   # each axis
        p = SquareWaveParams(phase_rad=phases, prefilter_rad_s=0.0)
        assert SquareWaveReference(p, DT).xy(0.0) == low
        assert tuple(p.raw_px(0.0)[0]) == low


def test_step_at_t_zero_is_smoothed_from_the_initial_value_and_a_rounded_step_time_falls_on_its_tick():
    s = StepReference(StepParams(initial_px=(0.0, 0.0), final_px=(10.0, 10.0), t_step_s=0.0,
                                 prefilter_rad_s=20.0), DT)
    assert s.xy(0.0) == (0.0, 0.0)                        # the lag starts at initial_px, not at the step's end
    assert s.xy(0.05)[0] == pytest.approx(10.0 * (1.0 - math.exp(-20.0 * 0.05)), abs=1e-9)
    t_step = 0.1 + 1e-12                                  # 1e-12 s after tick 100: the step is taken at that tick
    assert 100 * DT >= t_step - 1e-12
    s = StepReference(StepParams(initial_px=(0.0, 0.0), final_px=(10.0, 10.0), t_step_s=t_step), DT)
    assert s.xy(0.099) == (0.0, 0.0) and s.xy(0.1) == (10.0, 10.0)
