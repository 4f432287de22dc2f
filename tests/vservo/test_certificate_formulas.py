"""The certificate's formulas against derivations written out here.

* ``closed_loop_matrix`` against the loop's right-hand side differentiated here, its eigenvalues against the
  roots of ``characteristic_polynomial``;
* ``lyapunov_rate`` against the exact time derivative of ``lyapunov_value`` along the closed loop (constant
  M, and a varying M with its Christoffel matrix), from a polynomial stencil that is exact for V;
* the region of attraction's level against its formula rebuilt from P, Q and a w read off ``lyapunov_rate``,
  and its constant 2/(3√3) against a brute-force maximum;
* ``gravity_stiffness`` against the Jacobian of a known gravity; the common tick of the periods against
  integer gcds and the refusals the docstring promises.
"""

import math

import numpy as np
import pytest

from tests.vservo.certificate_models import VaryingMass, _A_independent, random_gains
from vsbase.errors import ParameterError
from vservo.certificate import gravity_stiffness, lyapunov_rate, lyapunov_value, region_of_attraction
from vservo.certificate_lyapunov import characteristic_polynomial, closed_loop_matrix, lyapunov_matrices
from vservo.certificate_sampled import timing_schedule
from vservo.ibvs import IBVSPIDGains


@pytest.mark.parametrize("k3_positive", [True, False])
def test_closed_loop_matrix_is_the_loops_jacobian_and_its_eigenvalues_the_polynomials_roots(k3_positive):
    """A equals the Jacobian of the loop's equations (exactly: the entries are the same products); its
    eigenvalues are the roots of det(sI − A) as characteristic_polynomial gives it (relative 1e-7)."""
    rng = np.random.default_rng(21)
    for _ in range(5):
        g = random_gains(rng, k3_positive)
        h, lam = rng.uniform(300, 3000), rng.uniform(0.1, 0.5)
        A = closed_loop_matrix(g.a, g.k1, g.k2, g.k3, h, lam)
        ref = _A_independent(g.a, g.k1, g.k2, g.k3, h, lam)
        assert A.shape == ref.shape == ((4, 4) if k3_positive else (3, 3))
        np.testing.assert_allclose(A, ref, rtol=1e-14, atol=0)
        eig = np.sort_complex(np.linalg.eigvals(A))
        roots = np.sort_complex(np.roots(characteristic_polynomial(g.a, g.k1, g.k2, g.k3, h, lam)))
        np.testing.assert_allclose(eig, roots, rtol=1e-7, atol=1e-9 * np.abs(roots).max())


def _loop_rhs(g, h, model):
    """The closed loop in (X, Ẋ, Y, ϑ, Z), with the model's M(X) and C(X, Ẋ)."""
    a, k1, k2, k3 = g.a, g.k1, g.k2, g.k3

    def f(s):
        X, Xd, Y, vt, Z = s[0:2], s[2:4], s[4:6], s[6:8], s[8:10]
        u = a * a * (k1 * Y + k2 * vt + k3 * Z)
        Xdd = np.linalg.solve(model.task_mass_matrix(X), u - model.task_coriolis_matrix(X, Xd) @ Xd)
        return np.concatenate([Xd, Xdd, -h * Xd, -2 * a * vt - a * a * h * Xd, Y])
    return f


def _exact_rate(g, h, model, s, eps):
    """d/dε V(s + ε f(s)) at ε = 0 by the 5-point stencil, exact for polynomials of degree ≤ 4 (V(s + εf) is
    cubic in ε: quadratic in the state, M affine in X), so only rounding remains."""
    f = _loop_rhs(g, h, model)(s)

    def V(e):
        x = s + e * f
        return lyapunov_value(g, h, model.task_mass_matrix(x[0:2]), x[4:6], x[2:4], x[6:8], x[8:10])
    return (8 * (V(eps) - V(-eps)) - (V(2 * eps) - V(-2 * eps))) / (12 * eps)


class Const(VaryingMass):
    """A constant, non-diagonal M (C = 0)."""

    def task_mass_matrix(self, p):
        return np.array([[0.22, 0.03], [0.03, 0.26]])

    def task_coriolis_matrix(self, p, v):
        return np.zeros((2, 2))


@pytest.mark.parametrize("model", [Const(), VaryingMass(m0=0.23, alpha=2.0, beta=-1.5)])
def test_lyapunov_rate_is_the_exact_derivative_of_V_along_the_loop(model):
    """Random gains and states, each state component on its own scale (so that every term of V̇ counts,
    among them the integral state's): lyapunov_rate (with the model's C for the varying M) equals the exact
    derivative of lyapunov_value along the loop within 1e-9 of the sum of the terms' sizes."""
    rng = np.random.default_rng(8)
    for _ in range(20):
        g = random_gains(rng, True)
        h = rng.uniform(300, 3000)
        scale = np.repeat([1.0, 10.0 / h, 300.0, rng.choice([0.05, 50.0])], 2)
        x = rng.normal(size=8) * scale
        Y, Xd, vt, Z = x[0:2], x[2:4], x[4:6], x[6:8]
        X = rng.uniform(-0.01, 0.01, 2)
        s = np.concatenate([X, Xd, Y, vt, Z])
        M = model.task_mass_matrix(X)
        C = None if isinstance(model, Const) else model.task_coriolis_matrix(X, Xd)
        rate = lyapunov_rate(g, h, M, Y, Xd, vt, Z, C=C)
        f = _loop_rhs(g, h, model)(s)
        eps = 0.1 / float(np.max(np.abs(f) / np.concatenate([[0.01, 0.01], scale])))
        ref = _exact_rate(g, h, model, s, eps)
        size = _term_sizes(g, h, M, Y, Xd, vt, Z, C)
        assert rate == pytest.approx(ref, abs=1e-9 * size)


def _term_sizes(g, h, M, Y, Xd, vt, Z, C):
    """Sum of |each term of V̇| (written out from the docstring's list of terms), the scale of the comparison."""
    a, k1, k2, k3 = g.a, g.k1, g.k2, g.k3
    MX = M @ Xd
    terms = [(a / h) * (k1 * k1 / k2 - a * k3) * Y @ Y, k3 / (a * h * k2) * Y @ MX, (a - k1 / (a * k2)) * Xd @ MX,
             (2 / h) * vt @ MX, (a * k2 / h) * vt @ vt, a * k3 * k3 / (h * k2) * Z @ Z]
    if C is not None:
        CX = C.T @ Xd
        terms += [k1 / (h * a * k2) * Y @ CX, vt @ CX / (h * a), k3 / (h * a * k2) * Z @ CX]
    return float(sum(abs(t) for t in terms))


def test_the_region_of_attraction_level_is_its_formula():
    """With the scaling D the certificate reports: p, q the smallest eigenvalues of D⁻¹P D⁻¹, D⁻¹Q D⁻¹ over
    λm, λM; w the coefficients of the cubic term, read off lyapunov_rate (rate with C minus rate without, for
    one unit component at a time); β = ‖(w_Y, w_ϑ/d_ϑ, w_Z/d_Z)‖; r = q d_Ẋ²/(k_c β · 2/(3√3)); level p r²
    (relative 1e-9), and the initial error √(2h·level/(k1a²)).  The constant is max cos²θ sinθ (brute force)."""
    th = np.linspace(0.0, math.pi / 2, 200001)
    cst = float(np.max(np.cos(th) ** 2 * np.sin(th)))
    assert cst == pytest.approx(2 / (3 * math.sqrt(3)), rel=1e-9)
    for k3 in (5.73e-8, 0.0):
        g, h, lm, lM, kc = IBVSPIDGains(k3=k3), 1800.0, 0.21, 0.25, 1.3
        roa = region_of_attraction(g, h, lm, lM, kc)
        d = np.array(roa.scales)
        n = len(d)
        assert n == (4 if k3 else 3)
        mats = [lyapunov_matrices(g.a, g.k1, g.k2, g.k3, h, lam) for lam in (lm, lM)]
        Di = np.diag(1 / d)
        p = min(np.linalg.eigvalsh(Di @ P @ Di)[0] for P, _ in mats)
        q = min(np.linalg.eigvalsh(Di @ Q @ Di)[0] for _, Q in mats)
        e, z, M = np.array([1.0, 0.0]), np.zeros(2), np.zeros((2, 2))
        C = np.array([[1e6, 0.0], [0.0, 0.0]])      # Cᵀ e = 1e6 e: the cubic term is 1e6 w·e (M = 0: few others)
        w = []
        for i in (0, 2, 3)[:n - 1]:
            v = [e if j == i else z for j in range(4)]
            v[1] = e
            w.append((lyapunov_rate(g, h, M, *v, C=C) - lyapunov_rate(g, h, M, *v)) / 1e6)
        beta = math.hypot(*(wi / di for wi, di in zip(w, d[[0, 2, 3][:n - 1]], strict=True)))
        r = q * d[1] ** 2 / (kc * beta * cst)
        assert roa.level == pytest.approx(p * r * r, rel=1e-9)
        assert roa.max_initial_error_unbounded_px == pytest.approx(math.sqrt(2 * h * roa.level / (g.k1 * g.a ** 2)),
                                                                  rel=1e-12)


def test_gravity_stiffness_is_the_jacobian_of_a_known_gravity():
    """N(X) = N0 + K X + (c1 x y, c2 x²): ∂N/∂X = K + [[c1 y, c1 x], [2 c2 x, 0]] (central differences are exact
    for a quadratic; relative 1e-6 for the rounding)."""
    K, c1, c2 = np.array([[30.0, 5.0], [-4.0, -20.0]]), 700.0, -300.0

    class Model:
        def task_gravity(self, p):
            x, y = p
            return np.array([1.0, -2.0]) + K @ p + np.array([c1 * x * y, c2 * x * x])
    for p in (np.array([0.01, -0.02]), np.array([-0.03, 0.005])):
        x, y = p
        np.testing.assert_allclose(gravity_stiffness(Model(), p), K + np.array([[c1 * y, c1 * x], [2 * c2 * x, 0.0]]),
                                   rtol=1e-6)


@pytest.mark.parametrize("base,ns", [(1e-4, (10, 40, 0, 0)), (1e-4, (30, 10, 0, 0)), (1e-4, (10, 25, 35, 5)),
                                     (1e-4, (7, 3, 0, 2)), (1e-3 / 3, (3, 100, 100, 6)), (5e-4, (2, 2469, 0, 0))])
def test_the_common_tick_is_the_gcd_of_the_periods(base, ns):
    """Periods that are whole multiples n_i of a base: the tick is base·gcd(n_i) (relative 1e-9), whichever
    period comes first and whatever the ratios' denominators (here up to 2469/2 between the first two)."""
    control, frame, latency, exposure = (n * base for n in ns)
    s = timing_schedule(control, frame, latency, exposure)
    assert s.physics_dt_s == pytest.approx(base * math.gcd(*ns), rel=1e-9)


@pytest.mark.parametrize("frame", [1e-3 * 1002 / 1001, 1e-3 * math.pi, 4e-3 * (1 + 1e-7)])
def test_periods_that_are_no_simple_ratio_of_each_other_are_refused(frame):
    """A ratio with denominator 1001, an irrational one, and one off a simple ratio by 1e-7: refused."""
    with pytest.raises(ParameterError, match=r"must be rational multiples of each other \(denominators <= 1000\)"):
        timing_schedule(1e-3, frame)


def test_decay_time_is_minus_the_period_over_ln_rho():
    """τ = −T_H / ln ρ (the envelope ρ^(t/T_H) = e^(−t/τ)), 0 for ρ = 0 (dead-beat), ∞ for ρ ≥ 1."""
    from vservo.certificate_sampled import decay_time_s

    for rho, T in ((0.5, 0.01), (0.9, 0.004), (1e-6, 0.002)):
        tau = decay_time_s(rho, T)
        assert tau == pytest.approx(-T / math.log(rho), rel=1e-15)
        assert rho ** (3 * T / T) == pytest.approx(math.exp(-3 * T / tau), rel=1e-12)
    assert decay_time_s(0.0, 0.01) == 0.0 and decay_time_s(1.0, 0.01) == math.inf


def test_timing_schedule_defaults_to_one_blur_sample():
    s = timing_schedule(1e-3, 4e-3)
    assert s.blur_samples == 1 and s.exposure_s == 0.0 and s.latency_s == 0.0 and s.sample_ticks(8) == [8]
