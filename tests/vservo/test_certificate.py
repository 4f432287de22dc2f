"""The IBVS-PID stability certificate against independent references.

* the Lyapunov forms against a closed loop written out here and integrated by scipy;
* the exact continuous boundary (Routh–Hurwitz) against python-control's poles;
* the sampled-data ρ against an independent tick-by-tick model built with python-control
  (``sampled_reference``) and against a discrete simulation with the real controller;
* the region of attraction against sampled V̇ < 0 inside its level set; the Coriolis bound against a
  known value; the reported numbers (``info``) against their definitions.
"""

import dataclasses
import json
import math

import control
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tests.vservo.certificate_models import ConstMass, VaryingMass, _A_independent, grid, random_gains
from tests.vservo.sampled_reference import reference_radius
from vsbase.errors import ConfigurationRefused
from vsbase.measurement import Measurement
from vsbase.planar import PlanarCamera, rot2
from vservo.certificate import (
    certify,
    certify_controller,
    coriolis_bound,
    lyapunov_h_threshold,
    lyapunov_matrices,
    lyapunov_rate,
    lyapunov_value,
    mass_bounds,
    region_of_attraction,
)
from vservo.certificate_lyapunov import (
    characteristic_polynomial,
    continuous_h_threshold,
    continuous_stable,
    lyapunov_certifies,
    lyapunov_share_of_stable_plane,
)
from vservo.certificate_sampled import loop_monodromy, spectral_radius, timing_schedule
from vservo.certificate_search import sampled_radii
from vservo.filters import lead_filter_ss
from vservo.ibvs import IBVSPID, IBVSPIDGains
from vservo.references import ConstantReference

PAPER = IBVSPIDGains()
F = np.diag([1.0, -1.0])


# ----------------------------------------------------------------------------- Lyapunov algebra


@pytest.mark.parametrize("k3_positive", [True, False])
@pytest.mark.parametrize("seed", range(6))
def test_Q_is_minus_the_lyapunov_derivative_of_P(seed, k3_positive):
    """Q = −(AᵀP + PA) for random gains, k3 > 0 (4×4) and k3 = 0 (3×3), A from the loop's equations;
    and P is the polarisation of V (lyapunov_value) along one eigen-direction of M; relative 1e-10."""
    rng = np.random.default_rng(seed)
    g = random_gains(rng, k3_positive)
    h, lam = rng.uniform(300, 3000), rng.uniform(0.1, 0.5)
    P, Q = lyapunov_matrices(g.a, g.k1, g.k2, g.k3, h, lam)
    A = _A_independent(g.a, g.k1, g.k2, g.k3, h, lam)
    assert P.shape == Q.shape == A.shape == ((4, 4) if k3_positive else (3, 3))
    assert np.allclose(A.T @ P + P @ A, -Q, rtol=1e-10, atol=1e-12 * np.abs(Q).max())

    def V(x):   # the 2-D V with every vector along the first axis and M = λ I
        x4 = np.concatenate([x, [0.0]])[:4]
        Y, Xd, vt, Z = (np.array([c, 0.0]) for c in x4)
        return lyapunov_value(g, h, lam * np.eye(2), Y, Xd, vt, Z)
    n = len(P)
    B = np.eye(n)
    K = np.array([[0.5 * (V(B[i] + B[j]) - V(B[i]) - V(B[j])) for j in range(n)] for i in range(n)])
    assert np.allclose(K, P, rtol=1e-10, atol=1e-12 * np.abs(P).max())


def _closed_loop(g, h, model):
    a, k1, k2, k3 = g.a, g.k1, g.k2, g.k3

    def f(t, s):
        X, Xd, Y, vt, Z = s[0:2], s[2:4], s[4:6], s[6:8], s[8:10]
        M = model.task_mass_matrix(X)
        C = model.task_coriolis_matrix(X, Xd)
        u = k1 * a * a * Y + k2 * a * a * vt + k3 * a * a * Z
        Xdd = np.linalg.solve(M, u - C @ Xd)
        return np.concatenate([Xd, Xdd, -h * Xd, -2 * a * vt - a * a * h * Xd, Y])
    return f


@pytest.mark.parametrize("model", [ConstMass([[0.22, 0.03], [0.03, 0.26]]), VaryingMass()])
def test_Vdot_formula_equals_finite_difference_of_V_along_the_closed_loop(model):
    """dV/dt (central differences of V on a tight-tolerance trajectory) = the quadratic V̇ formula, plus
    the cubic Coriolis terms for a varying M; tolerance 1e-5 relative (solver + difference error)."""
    g, h = PAPER, 1800.0
    s0 = np.concatenate([[0.004, -0.003], [0.02, 0.01], [-7.2, 5.4], [30.0, -10.0], [0.1, 0.05]])
    sol = solve_ivp(_closed_loop(g, h, model), (0, 0.2), s0, rtol=1e-12, atol=1e-14, dense_output=True,
                    method="DOP853")

    def V(t):
        s = sol.sol(t)
        return lyapunov_value(g, h, model.task_mass_matrix(s[0:2]), s[4:6], s[2:4], s[6:8], s[8:10])

    for t in (0.01, 0.05, 0.12):
        s = sol.sol(t)
        X, Xd = s[0:2], s[2:4]
        d = 1e-6
        fd = (V(t + d) - V(t - d)) / (2 * d)
        C = model.task_coriolis_matrix(X, Xd) if isinstance(model, VaryingMass) else None
        formula = lyapunov_rate(g, h, model.task_mass_matrix(X), s[4:6], Xd, s[6:8], s[8:10], C=C)
        assert fd == pytest.approx(formula, rel=1e-5)


def test_endpoint_check_covers_every_M_in_the_eigenvalue_range():
    """PD at λm and λM ⇒ the full 8×8 forms are PD for random SPD M with spectrum in [λm, λM]."""
    g, h, lm, lM = PAPER, 1500.0, 0.21, 0.25
    rng = np.random.default_rng(7)
    for _ in range(40):
        R = rot2(rng.uniform(0, np.pi))
        M = R @ np.diag(rng.uniform(lm, lM, 2)) @ R.T
        for which in (0, 1):
            B = np.eye(8)

            def form(x, M=M, which=which):
                Y, Xd, vt, Z = x[0:2], x[2:4], x[4:6], x[6:8]
                return (lyapunov_value(g, h, M, Y, Xd, vt, Z) if which == 0
                        else -lyapunov_rate(g, h, M, Y, Xd, vt, Z))
            K = np.array([[0.5 * (form(B[i] + B[j]) - form(B[i]) - form(B[j])) for j in range(8)]
                          for i in range(8)])
            d = np.sqrt(np.diag(K))
            assert np.linalg.eigvalsh(K / np.outer(d, d))[0] > 0


def test_lambda_over_h_threshold_and_the_3rrr_camera_scale():
    # binding condition depends on λM/h only: ≈ 2.13e-4 kg·m/px with the paper's gains
    for lm, lM in ((0.22, 0.22), (0.21, 0.25), (0.17, 0.30)):
        assert lM / lyapunov_h_threshold(PAPER, lm, lM) == pytest.approx(2.13e-4, rel=0.01)
    # λ(M) ≈ 0.21–0.25 kg: the rigorous endpoint check passes from h ≈ 1171 px/m, the paper's worst-case
    # form (λm on the diagonal, λM off it) from ≈ 1394 px/m
    h_r = lyapunov_h_threshold(PAPER, 0.21, 0.25)
    h_p = lyapunov_h_threshold(PAPER, 0.21, 0.25, paper_style=True)
    assert 1100 < h_r < 1250 and 1300 < h_p < 1550
    model = ConstMass(np.diag([0.21, 0.25]))
    for h, ok in ((1000.0, False), (1500.0, True), (2000.0, True)):
        c = certify(PAPER, model, grid(16 / h), PlanarCamera(h), frame_period_s=1e-3, search_a=False)
        assert c.condition("Vdot_negative_definite").passed is ok
        assert c.certified is ok


# ----------------------------------------------------------------------------- the exact continuous boundary


def _poles(g, h, lam):
    """Poles of the continuous loop from python-control: C(s) = a²(k1 + k2 a² s/(s+2a) + k3/s), P = h/(λ s²)."""
    s = control.tf("s")
    C = g.a ** 2 * (g.k1 + g.k2 * g.a ** 2 * s / (s + 2 * g.a) + (g.k3 / s if g.k3 > 0 else 0))
    return control.poles(control.feedback(C * h / (lam * s * s), 1))


@pytest.mark.parametrize("seed", range(40))
def test_routh_hurwitz_boundary_against_python_control_poles(seed):
    """The characteristic polynomial's roots (numpy) are python-control's closed-loop poles (relative 1e-6),
    and the Routh–Hurwitz verdict is theirs; gains drawn around the boundary so that both sides occur."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(20, 300)
    k2 = 10 ** rng.uniform(-10, -7)
    k3 = 0.0 if seed % 5 == 0 else 2 * a ** 3 * k2 * rng.uniform(0.0, 1.3)
    k1 = 10 ** rng.uniform(-8, -4)
    h, lam = 10 ** rng.uniform(1, 3.5), rng.uniform(0.05, 1.0)
    g = IBVSPIDGains(a=a, k1=k1, k2=k2, k3=k3)
    roots = np.sort_complex(np.roots(characteristic_polynomial(a, k1, k2, k3, h, lam)))
    poles = np.sort_complex(_poles(g, h, lam))
    poles = poles[np.abs(poles) > 1e-9 * np.abs(poles).max()] if k3 == 0 else poles  # k3 = 0: no integrator
    assert len(roots) == len(poles)
    assert np.allclose(roots, poles, rtol=1e-6, atol=1e-6 * np.abs(poles).max())
    margin = np.max(poles.real) / np.abs(poles).max()
    if abs(margin) > 1e-9:
        assert continuous_stable(a, k1, k2, k3, h, lam) is bool(margin < 0)


def test_continuous_boundary_formulas():
    """Stable for all positive gains with k3 = 0; with k3 > 0 the two conditions, each on its own side."""
    rng = np.random.default_rng(3)
    for _ in range(200):
        g = random_gains(rng, False)
        assert continuous_stable(g.a, g.k1, g.k2, 0.0, rng.uniform(1, 1e4), rng.uniform(0.01, 2))
    a, k1, k2, lam = 150.0, 3.863e-6, 9.66e-9, 0.245
    k3max = 2 * a ** 3 * k2
    assert not continuous_stable(a, k1, k2, 1.001 * k3max, 1e9, lam)          # no h helps past 2a³k2
    k3 = 0.5 * k3max
    h_min = continuous_h_threshold(IBVSPIDGains(a, k1, k2, k3), lam)
    assert h_min == pytest.approx(8 * a * k3 * lam / ((2 * a * k1 + k3) * (k3max - k3)), rel=1e-12)
    assert continuous_stable(a, k1, k2, k3, 1.001 * h_min, lam)
    assert not continuous_stable(a, k1, k2, k3, 0.999 * h_min, lam)
    for hh in (0.999 * h_min, 1.001 * h_min):   # the same from python-control's poles
        assert bool(np.max(_poles(IBVSPIDGains(a, k1, k2, k3), hh, lam).real) < 0) is (hh > h_min)


def test_the_lyapunov_conditions_certify_about_a_third_of_the_stable_plane():
    """Sufficient (every certified gain pair is stable) and stricter: at the 3-RRR defaults (h = 1800 px/m,
    λ = 0.211–0.245 kg) they certify 34 % of the stable k1 × k2 plane (÷/× 100 around the paper's gains)."""
    lm, lM, h = 0.2108, 0.2447, 1800.0
    share, n_stable = lyapunov_share_of_stable_plane(PAPER, h, lm, lM, n=21)
    assert n_stable > 0.9 * 21 * 21            # with these a, k3 nearly the whole plane is stable
    assert 0.25 < share < 0.45
    rng = np.random.default_rng(11)
    for _ in range(300):
        g = IBVSPIDGains(a=PAPER.a, k1=PAPER.k1 * 10 ** rng.uniform(-2, 2), k2=PAPER.k2 * 10 ** rng.uniform(-2, 2),
                         k3=PAPER.k3 * 10 ** rng.uniform(-2, 2))
        if lyapunov_certifies(g, h, lm, lM):
            assert all(continuous_stable(g.a, g.k1, g.k2, g.k3, h, lam) for lam in (lm, lM))


# ----------------------------------------------------------------------------- the sampled loop


def _sched(Tf, lat_frames, exposure=0.0, blur=1, tick=None):
    return timing_schedule(1e-3, Tf, lat_frames * Tf, exposure, blur, tick)


def _rho(h, Tf, lat_frames, lam=0.22, dtheta=0.0, g=PAPER, filter_ss=None):
    return spectral_radius(loop_monodromy(a=g.a, k1=g.k1, k2=g.k2, k3=g.k3, M=lam * np.eye(2),
                                          A_cam=h * rot2(0.3) @ F, R_hat=rot2(0.3 + dtheta) @ F,
                                          schedule=_sched(Tf, lat_frames), filter_ss=filter_ss))


def _min_rate_hz(h, lat_frames, **kw):
    longest = 0
    for n in range(1, 80):            # frame periods in whole ms
        if _rho(h, n * 1e-3, lat_frames, **kw) < 1.0:
            longest = n
        else:
            break
    return 1000.0 / longest


@pytest.mark.parametrize("lat,hz", [(0, 1000 / 13), (1, 200.0), (2, 1000 / 3), (3, 500.0)])
def test_frame_rate_limits_without_exposure_on_a_1ms_grid(lat, hz):
    # constant M = 0.22 kg, h = 1800 px/m, instantaneous exposure, frame periods in whole ms only
    assert _min_rate_hz(1800.0, lat) == pytest.approx(hz, rel=1e-9)


def test_flipped_filter_sign_is_unstable_in_the_sampled_check():
    phi, gam, c, d = lead_filter_ss(PAPER.a, 1e-3, "zoh_mean")
    assert _rho(1800.0, 1e-3, 0, filter_ss=(phi, gam, c, d)) < 1
    assert _rho(1800.0, 1e-3, 0, filter_ss=(phi, -gam, c, d)) > 1


def _ref(g, M, cam, est, s, K_g=None, method="zoh_mean"):
    offs = [t - s.n_exposure for t in s.sample_ticks(s.n_exposure)]
    return reference_radius(a=g.a, k1=g.k1, k2=g.k2, k3=g.k3, M=M, A_cam=cam.h_px_per_m * cam.R_hat,
                            R_hat=est.R_hat, tick_s=s.physics_dt_s, nc=s.n_control, nf=s.n_frame, nl=s.n_latency,
                            offsets=offs, method=method, K_g=K_g)


@pytest.mark.parametrize("Tf,lat,exposure,blur,k3,method,dtheta", [
    (5e-3, 1, 1e-3, 3, 5.73e-8, "zoh_mean", 0.0), (4e-3, 2, 1e-3, 3, 0.0, "zoh_mean", 0.0),
    (2e-3, 0, 2e-3, 3, 5.73e-8, "zoh", 10.0), (3e-3, 2, 1e-3, 1, 5.73e-8, "tustin", -20.0),
    (2.3e-3, 1, 0.7e-3, 4, 5.73e-8, "zoh_mean", 30.0), (1e-3, 0, 1e-3, 2, 5.73e-8, "zoh_mean", 0.0),
    (1.2e-3, 3, 0.0, 1, 0.0, "zoh_mean", 0.0)])
def test_sampled_radius_equals_an_independent_python_control_model(Tf, lat, exposure, blur, k3, method, dtheta):
    """ρ of the event-driven monodromy = ρ of the tick-by-tick python-control model, absolute 1e-9, for
    exposures, blur sample counts, latencies, discretisations, rotation errors and uncompensated gravity."""
    g = IBVSPIDGains(k3=k3)
    M = np.array([[0.22, 0.02], [0.02, 0.25]])
    cam = PlanarCamera(1800.0, theta_rad=0.5)
    est = PlanarCamera(1800.0, theta_rad=0.5 + math.radians(dtheta))
    s = _sched(Tf, lat, exposure, blur, 1e-4)
    K_g = np.array([[3.0, 0.5], [0.5, -2.0]]) if dtheta else None
    rho = spectral_radius(loop_monodromy(a=g.a, k1=g.k1, k2=g.k2, k3=g.k3, M=M, A_cam=cam.h_px_per_m * cam.R_hat,
                                         R_hat=est.R_hat, schedule=s, discretization=method, K_g=K_g))
    assert rho == pytest.approx(_ref(g, M, cam, est, s, K_g, method), abs=1e-9)


# the 3-RRR's default square region (1 ms exposure, 3 blur samples, the paper's gains, h = 1800 px/m):
# (frame period [ms], frames of latency, certified) on both sides of every boundary the certificate finds
BOUNDARIES = [(11.7, 0, True), (11.8, 0, False), (12.0, 0, True), (12.1, 0, False),
              (4.8, 1, True), (4.9, 1, False), (5.0, 1, True), (5.1, 1, False),
              (3.0, 2, True), (3.1, 2, False), (4.0, 2, False), (2.1, 3, True), (2.2, 3, False)]


@pytest.fixture(scope="module")
def square_context():
    exp = pytest.importorskip("vservo.experiment").get("square")
    cert = exp.certificate(exp.resolve_config(None, []))
    assert cert.certified
    return cert


@pytest.mark.parametrize("T_ms,lat,certified", BOUNDARIES)
def test_3rrr_boundaries_agree_with_the_independent_model(square_context, T_ms, lat, certified):
    """At the worst region point the certificate's ρ equals the python-control model's (absolute 1e-9), on
    both sides of each boundary; over all 25 points the verdict is the listed one."""
    ctx, g = square_context.context, square_context.gains
    s = timing_schedule(1e-3, T_ms * 1e-3, lat * T_ms * 1e-3, 1e-3, 3, 1e-4)
    c = dataclasses.replace(ctx, schedule=s)
    radii = sampled_radii(g, c)
    assert (max(radii) < 1.0) is certified
    i = int(np.argmax(radii))
    ref = _ref(g, ctx.Ms[i], ctx.true_camera, ctx.estimate_camera, s)
    assert radii[i] == pytest.approx(ref, abs=1e-9)


def _simulate(ctrl, M, cam, Tf, latency, T, x0=(0.003, -0.002)):
    Tc = ctrl.control_dt_s
    nf, nL = round(Tf / Tc), round(latency / Tc)
    S = ctrl.model.S
    Minv = np.linalg.inv(M)
    x, v = np.array(x0, float), np.zeros(2)
    pend, err = [], []
    ctrl.reset()
    for j in range(int(round(T / Tc))):
        t = j * Tc
        if j % nf == 0:
            pend.append((j + nL, Measurement(t, cam.to_image(x), True)))
        while pend and pend[0][0] <= j:
            ctrl.measure(t, pend.pop(0)[1])
        acc = Minv @ (S.T @ ctrl.step(t, np.zeros(3), np.zeros(3)))
        x, v = x + Tc * v + 0.5 * Tc * Tc * acc, v + Tc * acc
        err.append(np.linalg.norm(x))
        if err[-1] > 1e8:        # linear loop: the magnitude does not matter
            break
    return np.array(err)


@pytest.mark.parametrize("Tf,latency_frames,k3", [(20e-3, 1, 0.0), (30e-3, 1, 0.0), (10e-3, 3, 5.73e-8),
                                                  (5e-3, 3, 5.73e-8)])
def test_sampled_check_agrees_with_a_discrete_simulation_with_the_controller(Tf, latency_frames, k3):
    g = IBVSPIDGains(k3=k3)
    M = np.array([[0.22, 0.02], [0.02, 0.24]])
    cam = PlanarCamera(400.0, theta_rad=0.3, c_px=(64.0, 64.0))
    model = ConstMass(M)
    latency = latency_frames * Tf
    cert = certify(g, model, np.zeros((1, 2)), cam, frame_period_s=Tf, latency_s=latency, search_a=False)
    rho = cert.condition("sampled_data_stable").value
    ctrl = IBVSPID(g, model, cam, ConstantReference(cam.to_image(np.zeros(2))), frame_period_s=Tf)
    err = _simulate(ctrl, M, cam, Tf, latency, T=6.0)
    if rho < 1:
        assert err[-1] < 1e-2 * err[0]
    else:
        assert err[-1] > 1e2 * err[0]
        # the growth rate is the monodromy's: the log of the envelope grows by log ρ per frame period, 5 %
        Phi = loop_monodromy(a=g.a, k1=g.k1, k2=g.k2, k3=g.k3, M=M, A_cam=cam.h_px_per_m * cam.R_hat,
                             R_hat=cam.R_hat, schedule=_sched(Tf, latency_frames))
        lam = np.linalg.eigvals(Phi)
        lam = lam[np.argmax(np.abs(lam))]
        assert abs(lam) == pytest.approx(rho, rel=1e-12)
        nf = round(Tf / 1e-3)
        W = nf * max(1, math.ceil(2 * math.pi / max(abs(np.angle(lam)), 1e-9)))
        env = [err[i:i + W].max() for i in range(0, len(err) - W + 1, W)]
        env = np.log(env[len(env) // 2:])
        slope = np.polyfit(np.arange(len(env)) * W / nf, env, 1)[0]
        assert slope == pytest.approx(math.log(rho), rel=0.05)


# ----------------------------------------------------------------------------- region of attraction, bounds


def test_coriolis_bound_is_the_known_value():
    """C = diag(α ẋ, β ẏ)/2: max over unit velocities of ‖C‖₂ is max(|α|, |β|)/2, at every point."""
    assert coriolis_bound(VaryingMass(alpha=2.0, beta=-1.5), grid(0.01, 3)) == pytest.approx(1.0, rel=1e-12)
    assert coriolis_bound(VaryingMass(alpha=0.4, beta=-1.5), grid(0.01, 3)) == pytest.approx(0.75, rel=1e-12)
    assert coriolis_bound(ConstMass(np.eye(2)), grid()) == 0.0
    lm, lM, Ms = mass_bounds(VaryingMass(), grid(0.01, 3))
    assert (lm, lM) == pytest.approx((0.23 - 0.02, 0.23 + 0.02), rel=1e-12) and len(Ms) == 9


def test_region_of_attraction_level_and_sampled_Vdot():
    """V at the certified initial error (Y = e0 at rest) equals the level; V̇ (quadratic + the model's own
    Coriolis terms) is negative at 4000 random states inside the level set, for M anywhere in the region."""
    g, h = IBVSPIDGains(k3=5.73e-8), 1800.0
    model = VaryingMass(m0=0.23, alpha=2.0, beta=-1.5)
    pts = grid(0.01, 5)
    lm, lM, _ = mass_bounds(model, pts)
    kc = coriolis_bound(model, pts)
    roa = region_of_attraction(g, h, lm, lM, kc)
    assert 0 < roa.level < math.inf
    e0 = roa.max_initial_error_px
    z2 = np.zeros(2)
    assert lyapunov_value(g, h, np.eye(2), np.array([e0, 0.0]), z2, z2, z2) == pytest.approx(roa.level, rel=1e-12)
    rng = np.random.default_rng(5)
    worst = -math.inf
    for _ in range(4000):
        p = rng.uniform(-0.01, 0.01, 2)
        M = model.task_mass_matrix(p)
        x = rng.normal(size=8) * np.repeat([1.0, 1.0 / h, 300.0, 0.05], 2)   # Y, Ẋ, ϑ, Z scales
        Y, Xd, vt, Z = x[0:2], x[2:4], x[4:6], x[6:8]
        V = lyapunov_value(g, h, M, Y, Xd, vt, Z)
        x *= math.sqrt(rng.uniform(0.0, 1.0) * roa.level / V)        # inside the level set
        Y, Xd, vt, Z = x[0:2], x[2:4], x[4:6], x[6:8]
        rate = lyapunov_rate(g, h, M, Y, Xd, vt, Z, C=model.task_coriolis_matrix(p, Xd))
        worst = max(worst, rate / lyapunov_value(g, h, M, Y, Xd, vt, Z))
    assert worst < 0
    # the excursion bound: |Y| ≤ excursion on the level set, attained in the worst direction (within 1 %)
    P = lyapunov_matrices(g.a, g.k1, g.k2, g.k3, h, lM)[0]
    assert roa.excursion_bound_px == pytest.approx(math.sqrt(roa.level * np.linalg.inv(P)[0, 0]), rel=1e-9)
    # no Coriolis term: the level is unbounded
    assert region_of_attraction(g, h, lm, lM, 0.0).max_initial_error_unbounded_px == math.inf


def test_region_of_attraction_is_respected_by_the_nonlinear_loop():
    g, h = IBVSPIDGains(k3=0.0), 1800.0
    model = VaryingMass(m0=0.23, alpha=2.0, beta=-1.5)
    c = certify(g, model, grid(0.01, 5), PlanarCamera(h), frame_period_s=1e-3, search_a=False)
    roa = c.condition("region_of_attraction")
    e0 = roa.value
    assert c.certified and 0 < e0 < math.inf and not roa.gating
    assert roa.details.excursion_bound_px <= c.info["region_halfwidth_px"] + 1e-9
    Y0 = 0.95 * e0 * np.array([0.6, 0.8])
    s0 = np.concatenate([-Y0 / h, [0, 0], Y0, [0, 0], [0, 0]])
    sol = solve_ivp(_closed_loop(g, h, model), (0, 1.0), s0, rtol=1e-10, atol=1e-13, dense_output=True)
    ts = np.linspace(0, 1.0, 400)
    V = [lyapunov_value(g, h, model.task_mass_matrix(sol.sol(t)[0:2]), sol.sol(t)[4:6], sol.sol(t)[2:4],
                        sol.sol(t)[6:8], sol.sol(t)[8:10]) for t in ts]
    assert np.all(np.diff(V) < 1e-12 * V[0])
    assert V[-1] < 1e-3 * V[0]
    # an error the certificate must cover: required beyond e0 fails and gates
    c2 = certify(g, model, grid(0.01, 5), PlanarCamera(h), frame_period_s=1e-3, required_error_px=1.01 * e0,
                 search_a=False)
    assert not c2.certified and c2.failures() == ["region_of_attraction"]


# ----------------------------------------------------------------------------- info, report, search


def test_info_values_are_their_definitions():
    M = np.array([[0.21, 0.0], [0.0, 0.25]])
    cam = PlanarCamera(1500.0, theta_rad=0.4)
    est = PlanarCamera(1400.0, theta_rad=0.4 + math.radians(10.0))
    pts = grid(0.004, 3)
    c = certify(PAPER, ConstMass(M), pts, cam, est, frame_period_s=4e-3, latency_s=8e-3, exposure_s=1e-3,
                blur_samples=3, search_a=False)
    i = c.info
    assert (i["lambda_min_M_kg"], i["lambda_max_M_kg"]) == pytest.approx((0.21, 0.25), rel=1e-12)
    assert i["coriolis_bound_kc"] == 0.0 and i["n_points"] == 9
    assert i["h_true_px_per_m"] == 1500.0 and i["h_estimate_px_per_m"] == 1400.0
    assert i["scale_ratio_estimate_over_true"] == pytest.approx(1400 / 1500, rel=1e-12)
    assert i["rotation_error_deg"] == pytest.approx(10.0, rel=1e-9)
    assert i["frame_rate_hz"] == pytest.approx(250.0) and i["latency_frames"] == pytest.approx(2.0)
    assert i["latency_ticks"] == pytest.approx(8.0) and i["exposure_s"] == 1e-3 and i["blur_samples"] == 3
    assert i["region_halfwidth_px"] == pytest.approx(0.5 * min(np.ptp(cam.to_image(pts), axis=0)), rel=1e-12)
    assert i["lambda_max_over_h"] == pytest.approx(0.25 / 1500, rel=1e-12)
    assert i["h_min_lyapunov_px_per_m"] == pytest.approx(lyapunov_h_threshold(PAPER, 0.21, 0.25), rel=1e-12)
    assert i["h_min_continuous_px_per_m"] == pytest.approx(continuous_h_threshold(PAPER, 0.25), rel=1e-12)
    assert i["k3_max_continuous"] == pytest.approx(2 * 150.0 ** 3 * 9.66e-9, rel=1e-12)
    assert i["gains"] == {"a": 150.0, "k1": 3.863e-6, "k2": 9.66e-9, "k3": 5.73e-8}
    s = c.condition("sampled_data_stable")
    assert s.details.hyperperiod_s == pytest.approx(4e-3) and len(s.details.radii) == 9
    assert s.value == max(s.details.radii) and s.details.margin == pytest.approx(1 - s.value)


def test_certify_controller_is_certify_with_the_controllers_settings():
    M = np.array([[0.22, 0.02], [0.02, 0.24]])
    cam = PlanarCamera(1800.0, theta_rad=0.3)
    est = PlanarCamera(1800.0, theta_rad=0.5)
    ctrl = IBVSPID(PAPER, ConstMass(M), est, ConstantReference((0.0, 0.0)), frame_period_s=4e-3)
    a = certify_controller(ctrl, grid(), cam, latency_s=4e-3, exposure_s=1e-3, blur_samples=3, physics_dt_s=1e-4,
                           search_a=False)
    b = certify(PAPER, ConstMass(M), grid(), cam, est, frame_period_s=4e-3, latency_s=4e-3, exposure_s=1e-3,
                blur_samples=3, search_a=False)
    rho_a, rho_b = a.condition("sampled_data_stable").value, b.condition("sampled_data_stable").value
    assert rho_a == pytest.approx(rho_b, rel=1e-12)
    assert a.info["rotation_error_deg"] == pytest.approx(math.degrees(0.2))


def test_failures_raise_dict_report_and_search():
    model = ConstMass(np.diag([0.21, 0.25]))
    cam = PlanarCamera(1000.0)
    c = certify(PAPER, model, grid(0.016), cam, frame_period_s=1e-3)
    assert not c.certified
    assert c.failures() == ["V_positive_definite", "Vdot_negative_definite"] or c.failures() == [
        "Vdot_negative_definite"]
    with pytest.raises(ConfigurationRefused) as ei:
        c.raise_if_uncertified()
    assert ei.value.certificate is c and "Vdot_negative_definite" in str(ei.value)
    d = json.loads(c.to_json())
    assert d["certified"] is False
    for cond in d["conditions"].values():
        assert {"value", "threshold", "pass", "units", "relation"} <= set(cond)
    bad = d["conditions"]["Vdot_negative_definite"]
    assert bad["pass"] is False and bad["shortfall"] > 0
    a_min = bad["smallest_a"]
    assert 150 < a_min < 250
    again = certify(IBVSPIDGains(a=1.01 * a_min), model, grid(0.016), cam, frame_period_s=1e-3, search_a=False)
    assert again.condition("Vdot_negative_definite").passed
    assert not certify(IBVSPIDGains(a=0.99 * a_min), model, grid(0.016), cam, frame_period_s=1e-3,
                       search_a=False).condition("Vdot_negative_definite").passed
    text = str(c)
    assert "NOT CERTIFIED" in text and "Vdot_negative_definite" in text and "passing a:" in text
    assert "h ≥ 1" in text          # the hint: the camera scale the Lyapunov conditions need
    certify(PAPER, model, grid(0.016), PlanarCamera(1800.0), frame_period_s=1e-3).raise_if_uncertified()


def test_the_passing_interval_of_a_and_none():
    """At 250 frames/s with 2 frames of latency the 3-RRR passes only for a in an interval (≈ 120–140 1/s:
    the Lyapunov conditions bound it below, the sampled loop above); its edges are checked from both sides."""
    exp = pytest.importorskip("vservo.experiment").get("square")
    c = exp.certificate(exp.resolve_config(None, ["camera.fps=250", "camera.latency_frames=2"]))
    assert not c.certified and c.failures() == ["sampled_data_stable"]
    (lo, hi), = c.analysis.a_certified_intervals
    assert 110 < lo < 130 < hi < 150
    text = str(c)
    assert "worst at (" in text and ") mm" in text and ") px" in text
    assert f"a certifying everything (other gains fixed): {lo:.4g}–{hi:.4g} 1/s" in text
    ctx = c.context
    for a, ok in ((0.99 * lo, False), (1.01 * lo, True), (0.99 * hi, True), (1.01 * hi, False)):
        g = dataclasses.replace(c.gains, a=a)
        from vservo.certificate_search import evaluate
        assert all(x.passed for x in evaluate(g, ctx) if x.gating) is ok
    # handedness mismatch: no a helps, the report says none and what would
    cam, est = PlanarCamera(1800.0, handedness=-1), PlanarCamera(1800.0, handedness=1)
    h = certify(PAPER, ConstMass(0.22 * np.eye(2)), grid(0.005), cam, est, frame_period_s=1e-3)
    assert not h.condition("handedness").passed and not h.condition("sampled_data_stable").passed
    assert h.analysis.smallest_a_certified is None
    assert "none — " in str(h) and "the camera's handedness" in str(h)


def test_default_3rrr_certificate_over_the_square_region():
    three_rrr = pytest.importorskip("robots.three_rrr")
    robot = three_rrr.three_rrr()
    c0 = robot.workspace_center()
    out = {}
    for h in (1000.0, 1500.0, 1800.0):
        pts = c0 + grid(16.0 / h, 3)
        out[h] = certify(PAPER, robot, pts, PlanarCamera(h, theta_rad=0.2), frame_period_s=1e-3, search_a=False)
    lam = (out[1500.0].info["lambda_min_M_kg"], out[1500.0].info["lambda_max_M_kg"])
    assert 0.20 < lam[0] < 0.22 and 0.23 < lam[1] < 0.26
    assert not out[1000.0].certified
    assert out[1500.0].certified and out[1800.0].certified
    assert out[1800.0].condition("region_of_attraction").value > 0
    json.dumps(out[1800.0].to_dict(), allow_nan=False)


def test_the_certificate_modules_import_no_cycle():
    """The module-level imports among vservo.certificate* form a DAG (no module imports one that imports it)."""
    import ast
    import pathlib

    import vservo
    root = pathlib.Path(vservo.__file__).parent
    deps = {}
    for p in root.glob("certificate*.py"):
        tree = ast.parse(p.read_text())
        deps[p.stem] = {n.module.split(".")[-1] for n in ast.walk(tree)
                        if isinstance(n, ast.ImportFrom) and n.module and n.module.startswith("vservo.certificate")}
    assert {"certificate", "certificate_search", "certificate_sampled", "certificate_lyapunov"} <= set(deps)

    def reaches(a, b, seen=()):
        return any(d == b or (d not in seen and reaches(d, b, (*seen, d))) for d in deps.get(a, ()))
    for m in deps:
        assert not reaches(m, m), m
