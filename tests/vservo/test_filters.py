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


# --- gaps found by mutation testing (docs/development.md, "Mutation testing") ---

def _mimo():
    """A 2-state, 2-input, 3-output system with C² ≠ 1, so no entry of C hides a C/α-for-αC swap."""
    A = np.array([[-3.0, 1.0], [0.5, -2.0]])
    B = np.array([[1.0, 0.0], [2.0, -1.0]])
    C = np.array([[3.0, 0.0], [1.0, 2.0], [0.0, -4.0]])
    D = np.array([[0.5, 0.0], [0.0, 0.0], [1.0, 2.0]])
    return A, B, C, D


@pytest.mark.parametrize("method,scipy_method", [("zoh", "zoh"), ("tustin", "bilinear")])
def test_discretize_mimo_against_cont2discrete(method, scipy_method):
    # several states, inputs and outputs: the reshapes of B (n, m), C (p, n), D (p, m) and Tustin's D + αCΓ
    sys = _mimo()
    ref = sg.cont2discrete(sys, 0.05, method=scipy_method)[:4]
    got = discretize(*sys, 0.05, method=method)
    for r, g in zip(ref, got):
        assert g.shape == r.shape
        np.testing.assert_allclose(g, r, rtol=1e-12, atol=1e-14)


def test_discretize_default_is_zoh_and_results_are_two_dimensional():
    ref = sg.cont2discrete(_cont(), 1e-3, method="zoh")[:4]
    got = discretize(-2.0 * A, -2.0 * A ** 3, 1.0, A * A, 1e-3)   # scalars: 1×1 matrices, as scipy's
    for r, g in zip(ref, got):
        assert g.shape == (1, 1)
        assert g[0, 0] == pytest.approx(r[0, 0], rel=1e-10)
    # one state, two outputs: C is (2, 1), D (2, 1)
    Phi, Gam, C, D = discretize([[-1.0]], [[1.0]], [1.0, 2.0], [0.0, 3.0], 0.1)
    assert C.shape == (2, 1) and D.shape == (2, 1) and D[1, 0] == 3.0


@pytest.mark.parametrize("method", ["zoh", "tustin"])
def test_discretize_takes_exact_numbers_as_floats(method):
    """Integers and Fractions are converted to float arrays: the results are those of the float model, as
    float64 (an object array of Fractions would reach numpy.linalg, which refuses it)."""
    from fractions import Fraction as F
    A = [[F(-3), F(1)], [F(1, 2), F(-2)]]
    B = [[F(1), F(0)], [F(2), F(-1)]]
    C = [[F(3), F(0)], [F(1), F(2)], [F(0), F(-4)]]
    D = [[F(1, 2), F(0)], [F(0), F(0)], [F(1), F(2)]]
    ref = discretize(*_mimo(), 0.05, method=method)
    got = discretize(A, B, C, D, 0.05, method=method)
    for r, g in zip(ref, got):
        assert g.dtype == np.float64
        np.testing.assert_array_equal(g, r)


@pytest.mark.parametrize("method", ["zoh", "tustin"])
@pytest.mark.parametrize("shape", [(1, 2), (2, 1), (2, 3), (2, 2, 2)])
def test_discretize_refuses_a_non_square_A(method, shape):
    # a column A (n×1) used to be broadcast over the n×n block of the zoh exponential and over I − αdtA
    with pytest.raises(ParameterError, match=rf"^A of shape \({shape[0]}, .* is not allowed: expected a square"):
        discretize(np.ones(shape), np.ones((shape[0], 1)), np.ones((1, shape[0])), [[0.0]], 0.01, method=method)


@pytest.mark.parametrize("make,key", [
    (lambda: discretize(*_cont(), 0.0), "dt"),
    (lambda: discretize(*_cont(), 1e-3, method="zoh_mean"), "method"),   # the generic one has zoh and tustin
    (lambda: lead_filter_ss(-1.0, 1e-3), "a"),
    (lambda: lead_filter_ss(A, 0.0), "dt"),
    (lambda: lead_filter_ss(A, 1e-3, "euler"), "method"),
    (lambda: LeadFilter(0.0, 1e-3), "a"),
    (lambda: LeadFilter(A, 0.0), "dt"),
    (lambda: LeadFilter(A, 1e-3, "euler"), "method"),
    (lambda: FirstOrderLag(0.0, 1e-3), "omega"),
    (lambda: FirstOrderLag(20.0, -1e-3), "dt"),
])
def test_bad_parameters_name_the_parameter(make, key):
    with pytest.raises(ParameterError) as info:
        make()
    assert info.value.key == key and str(info.value).startswith(f"{key} = ")


def test_channel_count_change_message_in_full():
    f = LeadFilter(A, 1e-3)
    f.step([1.0, 2.0])
    with pytest.raises(ParameterError) as info:
        f.step([1.0, 2.0, 3.0])
    assert str(info.value) == ("Y has 3 channels: expected 2 (the filter's state); "
                               "reset() the filter to change the number of channels")


def test_check_method_names_the_setting():
    from vservo.filters import check_method
    assert check_method("tustin") == "tustin"
    with pytest.raises(ParameterError) as info:
        check_method("euler")
    assert info.value.key == "discretization" and str(info.value).startswith("discretization = 'euler'")


def test_update_takes_any_real_numbers_and_keeps_the_shape():
    """update() converts its input to a float array: Decimals (which a float cannot be multiplied with) give
    the numbers of their float values, and the output has the input's shape."""
    from decimal import Decimal
    Y = [[Decimal("1.5"), Decimal("-2")], [Decimal("0.25"), Decimal("4")]]
    Yf = np.array(Y, dtype=float)
    for make in (lambda: LeadFilter(A, 1e-3), lambda: FirstOrderLag(20.0, 1e-3)):
        f, g = make(), make()
        for _ in range(3):
            out, ref = f.update(Y), g.update(Yf)
            assert out.shape == (2, 2) and out.dtype == np.float64
            np.testing.assert_array_equal(out, ref)


def test_rest_state_is_the_fixed_point_of_a_constant_input():
    """rest_state(Y0) = Γ Y0/(1 − Φ): one step from it with Y = Y0 returns there with ϑ = 0 (for every method)."""
    for method in ("zoh", "zoh_mean", "tustin"):
        f = LeadFilter(A, 1e-3, method)
        phi, gam, c, d = f.state_space
        Y0 = np.array([3.0, -1.5])
        xs = f.rest_state(Y0)
        np.testing.assert_allclose(xs, gam * Y0 / (1.0 - phi), rtol=1e-15)
        np.testing.assert_allclose(phi * xs + gam * Y0, xs, rtol=1e-12)     # a fixed point of ξ ← Φξ + ΓY0
        np.testing.assert_allclose(c * xs + d * Y0, 0.0, atol=1e-9 * A * A)  # where ϑ = Cξ + DY0 = 0
        f.reset(Y0)
        np.testing.assert_allclose(f.state, xs, rtol=1e-15)
        assert f.rest_state(2.0).shape == ()
        # any real numbers, as floats (a float times an object array of Decimals would raise)
        from decimal import Decimal
        np.testing.assert_array_equal(f.rest_state([Decimal("3"), Decimal("-1.5")]), xs)
