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


def _inputs(dt, n=300):
    """Step, ramp and random input sequences [px] for the comparisons with scipy."""
    rng = np.random.default_rng(1)
    k = np.arange(n)
    return {"step": np.full(n, 2.5), "ramp": 40.0 * k * dt, "random": rng.normal(scale=3.0, size=n)}


def _reference(method, dt, u, x0):
    """ϑ from scipy alone: cont2discrete + dlsim; zoh_mean as the interval mean of the continuous output.

    For zoh_mean the continuous model is augmented with ``ż = ϑ = ξ + a²Y`` and discretised
    exactly (ZOH); the mean of ϑ over period k is ``(z_{k+1} − z_k)/dt``.
    """
    if method in ("zoh", "tustin"):
        sysd = sg.cont2discrete(_cont(), dt, method={"zoh": "zoh", "tustin": "bilinear"}[method])
        return sg.dlsim(sysd, u, x0=[x0])[1][:, 0]
    A_, B_, C_, D_ = _cont()
    Aa = np.block([[A_, np.zeros((1, 1))], [C_, np.zeros((1, 1))]])
    Ba = np.vstack([B_, D_])
    sysd = sg.cont2discrete((Aa, Ba, np.eye(2), np.zeros((2, 1))), dt, method="zoh")
    _, _, x = sg.dlsim(sysd, np.append(u, u[-1]), x0=[x0, 0.0])
    return np.diff(x[:, 1]) / dt


def _rest_x0(method, dt, y0):
    """The state at rest for the constant input y0, from scipy's Φ, Γ (the fixed point ξ = Φξ + Γy0)."""
    m = "bilinear" if method == "tustin" else "zoh"
    Phi, Gam = sg.cont2discrete(_cont(), dt, method=m)[:2]
    return float(Gam[0, 0]) * y0 / (1.0 - float(Phi[0, 0]))


@pytest.mark.parametrize("method", ["zoh", "tustin", "zoh_mean"])
@pytest.mark.parametrize("dt", [1e-3, 1e-2])
@pytest.mark.parametrize("start", ["zero", "rest"])
def test_filter_matches_scipy_from_zero_state_and_at_rest(method, dt, start):
    """LeadFilter vs scipy.signal (step, ramp, random input): relative error 1e-12 of the peak output.

    From the zero state a fresh filter (and one after ``reset()``) is ``dlsim(x0=0)``;
    ``reset(Y0)`` is ``dlsim`` from the fixed point of Y0 (where ϑ = 0).
    """
    for name, u in _inputs(dt).items():
        y0 = 1.7
        x0 = 0.0 if start == "zero" else _rest_x0(method, dt, y0)
        ref = _reference(method, dt, u, x0)
        f = LeadFilter(A, dt, method)
        if start == "rest":
            f.reset(y0)
        y = np.array([f.step([ui])[0] for ui in u])
        scale = max(1.0, np.max(np.abs(ref)))
        assert np.max(np.abs(y - ref)) <= 1e-12 * scale * 10, (name, np.max(np.abs(y - ref)))
        # the numpy wrapper is the same code, on a second independent channel too
        g = LeadFilter(A, dt, method)
        g.reset([y0, y0] if start == "rest" else None)
        y2 = np.array([g.update([ui, ui]) for ui in u])
        assert np.array_equal(y2[:, 0], y) and np.array_equal(y2[:, 1], y)


def test_zero_state_step_is_not_zero_and_at_rest_is():
    """Issue 13: a step from the zero state reads a² Y on the first sample (ZOH), not 0."""
    f = LeadFilter(A, 1e-3, "zoh")
    assert f.update([2.0])[0] == pytest.approx(A * A * 2.0, rel=1e-15)
    f.reset()
    assert f.state is None and f.update([2.0])[0] == pytest.approx(A * A * 2.0, rel=1e-15)
    f.reset(2.0)
    assert f.state[0] == pytest.approx(-A * A * 2.0, rel=1e-15)
    assert abs(f.update([2.0])[0]) < 1e-9


def test_state_space_and_ss_matrices_match_cont2discrete():
    f = LeadFilter(A, 1e-3, "zoh")
    ref = sg.cont2discrete(_cont(), 1e-3, method="zoh")[:4]
    for m, r in zip(f.ss_matrices(), ref):
        assert m.shape == (1, 1) and m[0, 0] == pytest.approx(r[0, 0], rel=1e-12)
    assert f.state_space == (f.Phi, f.Gamma, f.C, f.D)
    assert f.state_space == lead_filter_ss(A, 1e-3, "zoh")


def test_channel_count_change_is_an_error_not_a_silent_restart():
    f = LeadFilter(A, 1e-3)
    f.update([1.0, 2.0])
    with pytest.raises(ParameterError, match="channels"):
        f.step([1.0])
    f.reset()
    assert f.step([1.0]) == [A * A * f.C]


@pytest.mark.parametrize("method", ["zoh", "zoh_mean", "tustin"])
def test_continuous_limit_against_lsim(method):
    # a·dt = 1.5e-3: every discretisation must agree with the continuous filter to O(a·dt)
    dt = 1e-5
    t = np.arange(0.0, 0.04, dt)
    Y = 3.0 * np.sin(2 * np.pi * 40 * t) + 50.0 * t ** 2
    _, yc, _ = sg.lsim(sg.lti(*_cont()), Y, t, X0=[-A * A * Y[0]], interp=True)
    f = LeadFilter(A, dt, method)
    f.reset(Y[0])
    y = np.array([f.update(np.array([v]))[0] for v in Y])
    peak = np.max(np.abs(yc))
    assert np.max(np.abs(y - yc)) < 2e-2 * peak


@pytest.mark.parametrize("method", ["zoh", "zoh_mean", "tustin"])
def test_constant_input_gives_zero_and_ramp_gives_half_a_r(method):
    dt = 1e-4
    f = LeadFilter(A, dt, method)
    f.reset([5.0, -2.0])
    # at rest: a constant Y reads as zero velocity at once
    assert np.all(np.abs(f.update(np.array([5.0, -2.0]))) < 1e-9)
    # from a disturbed state it decays to zero
    f.update(np.array([0.0, 0.0]))
    for _ in range(2000):   # 2a·t = 60 time constants
        out = f.update(np.array([5.0, -2.0]))
    assert np.all(np.abs(out) < 1e-6)
    # ramp of slope r: ϑ → a r / 2 (ϑ ≈ (a/2)·dY/dt); tolerance O(a·dt) = 1.5 %
    f.reset(0.0)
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
        for _ in range(2000):   # from the zero state
            out = f.update([1.0])
        f.out = out[0]
    assert abs(good.out) < 1e-6
    assert bad.out == pytest.approx(2 * A * A, rel=1e-6)  # DC gain 2a²: a lag, not a differentiator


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


def test_first_order_lag_against_dlsim_fresh_start_and_output():
    """FirstOrderLag vs scipy's exact ZOH discretisation of ω/(s+ω) + dlsim (rel. 1e-13); a fresh lag
    starts at rest at its first input (dlsim from x0 = u0), ``output`` is the next output."""
    dt, w = 1e-3, 20.0
    rng = np.random.default_rng(2)
    u = np.concatenate([np.full(50, 3.0), rng.normal(size=150)])
    sysd = sg.cont2discrete(tuple(np.array([[v]]) for v in (-w, w, 1.0, 0.0)), dt, method="zoh")
    ref = sg.dlsim(sysd, u, x0=[u[0]])[1][:, 0]
    f = FirstOrderLag(w, dt)
    assert f.output is None
    y = []
    for ui in u:
        y.append(f.step([ui])[0])
        assert f.output.shape == (1,)
    np.testing.assert_allclose(y, ref, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(f.output, sg.dlsim(sysd, np.append(u, 0.0), x0=[u[0]])[1][-1], rtol=1e-13)
    assert y[:50] == [3.0] * 50          # at rest at the first input: a constant stays exactly constant
    f.reset()
    assert f.output is None and f.update(np.array([[1.0, 2.0]])).shape == (1, 2)


@pytest.mark.parametrize("n", [2, 3])
def test_multichannel_steps_equal_single_channel_steps(n):
    """The unrolled two-channel arithmetic and the general one give the same bits as one channel each."""
    rng = np.random.default_rng(n)
    u = rng.normal(size=(100, n))
    for make in (lambda: LeadFilter(A, 1e-3), lambda: FirstOrderLag(20.0, 1e-3)):
        multi, singles = make(), [make() for _ in range(n)]
        for row in u:
            out = multi.step(row.tolist())
            assert out == [f.step([v])[0] for f, v in zip(singles, row)]
