"""The lead filter ϑ = a² s/(s+2a)·Y and the exact first-order prefilter."""

import math

import numpy as np
import pytest
import scipy.signal as sg
from scipy.integrate import quad

from vsbase.errors import ParameterError
from vservo.filters import FirstOrderLag, LeadFilter, discretize, lead_filter_ss

A = 150.0


def _cont(a=A):
    return (np.array([[-2.0 * a]]), np.array([[-2.0 * a ** 3]]), np.array([[1.0]]), np.array([[a * a]]))


@pytest.mark.parametrize("method,scipy_method", [("zoh", "zoh"), ("tustin", "bilinear")])
@pytest.mark.parametrize("dt", [1e-3, 1e-2, 0.05])
def test_discretisation_matches_cont2discrete(method, scipy_method, dt):
    ref = sg.cont2discrete(_cont(), dt, method=scipy_method)[:4]
    mine = lead_filter_ss(A, dt, method)
    gen = discretize(*_cont(), dt, method=method)
    for r, m, g in zip(ref, mine, gen):
        # closed forms vs scipy: identical formulas, round-off only
        assert m == pytest.approx(float(np.squeeze(r)), rel=1e-12, abs=1e-9)
        assert float(np.squeeze(g)) == pytest.approx(float(np.squeeze(r)), rel=1e-10, abs=1e-9)


@pytest.mark.parametrize("dt", [1e-3, 0.02])
def test_zoh_mean_is_the_interval_mean_of_the_continuous_output(dt):
    phi, gam, c, d = lead_filter_ss(A, dt, "zoh_mean")
    phi0, gam0, _, _ = lead_filter_ss(A, dt, "zoh")
    assert (phi, gam) == (phi0, gam0)
    # with the input held at Y over [0, dt) and state ξ0: ϑ(τ) = (ξ0 + a²Y) e^{-2aτ}
    xi0, Y = 0.7, -1.3
    mean = quad(lambda t: (xi0 + A * A * Y) * math.exp(-2 * A * t), 0.0, dt, epsabs=1e-12)[0] / dt
    assert c * xi0 + d * Y == pytest.approx(mean, rel=1e-9)


@pytest.mark.parametrize("method,scipy_method", [("zoh", "zoh"), ("tustin", "bilinear")])
def test_update_order_matches_dlsim(method, scipy_method):
    dt = 1e-3
    rng = np.random.default_rng(1)
    u = rng.normal(size=200)
    sysd = sg.cont2discrete(_cont(), dt, method=scipy_method)
    _, yref, _ = sg.dlsim(sysd, u, x0=[0.0])
    f = LeadFilter(A, dt, method)
    f._xi = np.zeros(1)  # start from the zero state like dlsim (reset() starts at rest instead)
    y = np.array([f.update([ui])[0] for ui in u])
    assert np.allclose(y, yref[:, 0], rtol=1e-9, atol=1e-6)


@pytest.mark.parametrize("method", ["zoh", "zoh_mean", "tustin"])
def test_continuous_limit_against_lsim(method):
    # a·dt = 1.5e-3: every discretisation must agree with the continuous filter to O(a·dt)
    dt = 1e-5
    t = np.arange(0.0, 0.04, dt)
    Y = 3.0 * np.sin(2 * np.pi * 40 * t) + 50.0 * t ** 2
    _, yc, _ = sg.lsim(sg.lti(*_cont()), Y, t, X0=[-A * A * Y[0]], interp=True)
    f = LeadFilter(A, dt, method)
    y = np.array([f.update(np.array([v]))[0] for v in Y])
    peak = np.max(np.abs(yc))
    assert np.max(np.abs(y - yc)) < 2e-2 * peak


@pytest.mark.parametrize("method", ["zoh", "zoh_mean", "tustin"])
def test_constant_input_gives_zero_and_ramp_gives_half_a_r(method):
    dt = 1e-4
    f = LeadFilter(A, dt, method)
    # starts at rest: a constant Y reads as zero velocity at once
    assert np.all(np.abs(f.update(np.array([5.0, -2.0]))) < 1e-9)
    # from a disturbed state it decays to zero
    f.update(np.array([0.0, 0.0]))
    for _ in range(2000):   # 2a·t = 60 time constants
        out = f.update(np.array([5.0, -2.0]))
    assert np.all(np.abs(out) < 1e-6)
    # ramp of slope r: ϑ → a r / 2 (ϑ ≈ (a/2)·dY/dt); tolerance O(a·dt) = 1.5 %
    f.reset()
    r = 40.0
    for k in range(3000):
        out = f.update(np.array([r * k * dt]))
    assert out[0] == pytest.approx(A * r / 2.0, rel=2e-2)


def test_ramp_is_exact_for_zoh_mean():
    # the staircase of a sampled ramp, averaged over the interval, gives exactly a·r/2 in steady state
    dt = 1e-3
    f = LeadFilter(A, dt, "zoh_mean")
    r = 10.0
    for k in range(200):
        out = f.update([r * k * dt])
    assert out[0] == pytest.approx(A * r / 2.0, rel=1e-9)


def test_flipped_sign_is_a_lag_and_fails_these_checks():
    """+2a³Y (a lag) must fail what the correct realisation passes."""
    dt = 1e-4
    good = LeadFilter(A, dt, "zoh")
    bad = LeadFilter(A, dt, "zoh")
    bad.Gamma = -bad.Gamma     # the realisation with the sign flipped
    assert good.Gamma < 0.0    # ξ̇ = −2aξ − 2a³Y
    for f in (good, bad):
        f._xi = np.zeros(1)
        for _ in range(2000):
            out = f.update([1.0])
        f.out = out[0]
    assert abs(good.out) < 1e-6
    assert bad.out == pytest.approx(2 * A * A, rel=1e-6)  # DC gain 2a²: a lag, not a differentiator


def test_update2_matches_update():
    f1 = LeadFilter(A, 1e-3, "zoh_mean")
    f2 = LeadFilter(A, 1e-3, "zoh_mean")
    rng = np.random.default_rng(0)
    for y in rng.normal(size=(50, 2)):
        assert np.allclose(f1.update(y), f2.update2(*y), rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("kw,name", [({"a": 0.0}, "a"), ({"a": -1.0}, "a"), ({"a": math.nan}, "a"),
                                     ({"a": math.inf}, "a"), ({"dt": 0.0}, "dt"), ({"dt": math.inf}, "dt"),
                                     ({"method": "euler"}, "method")])
def test_bad_parameters(kw, name):
    args = {"a": A, "dt": 1e-3, **kw}
    with pytest.raises(ParameterError, match=name):
        LeadFilter(**args)


def test_first_order_lag_is_exact_for_held_input():
    dt = 1e-3
    f = FirstOrderLag(20.0, dt)
    f.reset([0.0])
    ys = np.array([f.update([1.0])[0] for _ in range(100)])
    t = np.arange(100) * dt
    assert np.allclose(ys, 1.0 - np.exp(-20.0 * t), rtol=0, atol=1e-13)
    with pytest.raises(ParameterError, match="omega"):
        FirstOrderLag(0.0, dt)
