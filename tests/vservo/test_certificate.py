"""The IBVS-PID stability certificate: Lyapunov forms vs the closed loop, DESIGN.md §5's numbers, and the
sampled-data check against a discrete simulation of the loop with the real controller."""

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from vsbase.measurement import Measurement
from vsbase.planar import PlanarCamera, rot2
from vservo.certificate import (
    certify,
    closed_loop_matrix,
    lyapunov_h_threshold,
    lyapunov_matrices,
    lyapunov_rate,
    lyapunov_value,
    region_of_attraction,
)
from vservo.certificate_sampled import loop_monodromy, spectral_radius
from vservo.filters import lead_filter_ss
from vservo.ibvs import IBVSPID, IBVSPIDGains
from vservo.references import ConstantReference

PAPER = IBVSPIDGains()
F = np.diag([1.0, -1.0])


class ConstMass:
    n_active = 3

    def __init__(self, M):
        self.M = np.asarray(M, float)
        self.S = np.array([[7.0, 1.0], [-3.0, 6.0], [-4.0, -6.5]])

    def task_mass_matrix(self, p):
        return self.M

    def task_coriolis_matrix(self, p, v):
        return np.zeros((2, 2))

    def actuation_jacobian(self, q):
        return self.S


class VaryingMass:
    """M(X) = diag(m0 + αx, m0 + βy) with its Christoffel C(X, Ẋ) (so Ṁ − 2C is skew)."""

    n_active = 3

    def __init__(self, m0=0.23, alpha=2.0, beta=-1.5):
        self.m0, self.al, self.be = m0, alpha, beta

    def task_mass_matrix(self, p):
        return np.diag([self.m0 + self.al * p[0], self.m0 + self.be * p[1]])

    def task_coriolis_matrix(self, p, v):
        dM = [np.diag([self.al, 0.0]), np.diag([0.0, self.be])]   # ∂M/∂x_k
        C = np.zeros((2, 2))
        for i in range(2):
            for j in range(2):
                C[i, j] = sum(0.5 * (dM[k][i, j] + dM[j][i, k] - dM[i][j, k]) * v[k] for k in range(2))
        return C


def grid(half=0.01, n=3):
    return np.array([[x, y] for x in np.linspace(-half, half, n) for y in np.linspace(-half, half, n)])


# ----------------------------------------------------------------------------- Lyapunov algebra


@pytest.mark.parametrize("seed", range(5))
def test_Q_is_minus_the_lyapunov_derivative_of_P(seed):
    rng = np.random.default_rng(seed)
    g = IBVSPIDGains(a=rng.uniform(50, 400), k1=rng.uniform(1e-6, 1e-5), k2=rng.uniform(1e-9, 1e-8),
                     k3=rng.choice([0.0, rng.uniform(1e-8, 1e-7)]))
    h, lam = rng.uniform(300, 3000), rng.uniform(0.1, 0.5)
    P, Q = lyapunov_matrices(g.a, g.k1, g.k2, g.k3, h, lam)
    A = closed_loop_matrix(g.a, g.k1, g.k2, g.k3, h, lam)
    assert np.allclose(A.T @ P + P @ A, -Q, rtol=1e-10, atol=1e-12 * np.abs(Q).max())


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
    for _ in range(200):
        R = rot2(rng.uniform(0, np.pi))
        M = R @ np.diag(rng.uniform(lm, lM, 2)) @ R.T
        for which in (0, 1):
            # build the 8×8 form from lyapunov_value / lyapunov_rate by polarisation
            B = np.eye(8)

            def form(x, M=M, which=which):
                Y, Xd, vt, Z = x[0:2], x[2:4], x[4:6], x[6:8]
                return (lyapunov_value(g, h, M, Y, Xd, vt, Z) if which == 0
                        else -lyapunov_rate(g, h, M, Y, Xd, vt, Z))
            K = np.array([[0.5 * (form(B[i] + B[j]) - form(B[i]) - form(B[j])) for j in range(8)]
                          for i in range(8)])
            d = np.sqrt(np.diag(K))
            assert np.linalg.eigvalsh(K / np.outer(d, d))[0] > 0


# ----------------------------------------------------------------------------- DESIGN.md §5 numbers


def test_lambda_over_h_threshold_and_the_3rrr_camera_scale():
    # binding condition depends on λM/h only: ≈ 2.13e-4 kg·m/px with the paper's gains ("~2e-4")
    for lm, lM in ((0.22, 0.22), (0.21, 0.25), (0.17, 0.30)):
        assert lM / lyapunov_h_threshold(PAPER, lm, lM) == pytest.approx(2.13e-4, rel=0.01)
    # 3-RRR over ±16 px, λ(M) ≈ 0.21–0.25 kg: rigorous endpoint check passes from h ≈ 1171 px/m;
    # the paper's worst-case form (λm on the diagonal, λM off it) from ≈ 1394 (DESIGN.md: "≈ 1500")
    h_r = lyapunov_h_threshold(PAPER, 0.21, 0.25)
    h_p = lyapunov_h_threshold(PAPER, 0.21, 0.25, paper_style=True)
    assert 1100 < h_r < 1250 and 1300 < h_p < 1550
    model = ConstMass(np.diag([0.21, 0.25]))
    for h, ok in ((1000.0, False), (1500.0, True), (1800.0, True), (2000.0, True)):
        c = certify(PAPER, model, grid(16 / h), PlanarCamera(h), frame_period_s=1e-3, search_a=False)
        assert c.conditions["Vdot_negative_definite"]["pass"] is ok
        assert c.certified is ok


def _rho(h, Tf, lat_frames, lam=0.22, dtheta=0.0, g=PAPER, filter_ss=None):
    return spectral_radius(loop_monodromy(a=g.a, k1=g.k1, k2=g.k2, k3=g.k3, M=lam * np.eye(2),
                                          A_cam=h * rot2(0.3) @ F, R_hat=rot2(0.3 + dtheta) @ F,
                                          control_dt_s=1e-3, frame_period_s=Tf, latency_s=lat_frames * Tf,
                                          filter_ss=filter_ss))


def _min_rate_hz(h, lat_frames, **kw):
    longest = 0
    for n in range(1, 80):            # frame periods in whole ms
        if _rho(h, n * 1e-3, lat_frames, **kw) < 1.0:
            longest = n
        else:
            break
    return 1000.0 / longest


@pytest.mark.parametrize("lat,design_hz", [(0, 20.0), (1, 40.0), (2, 67.0), (3, 100.0)])
def test_frame_rate_limits_at_h400(lat, design_hz):
    # measured: 19.6 / 43.5 / 66.7 / 90.9 Hz (frame periods on a 1 ms grid); DESIGN.md: 20/40/67/100
    assert _min_rate_hz(400.0, lat) == pytest.approx(design_hz, rel=0.12)


@pytest.mark.parametrize("lat,hz", [(0, 1000 / 13), (1, 200.0), (2, 1000 / 3), (3, 500.0)])
def test_frame_rate_limits_at_the_default_h1800(lat, hz):
    # the README's figures for the default camera: the limit grows with h (frame periods on a 1 ms grid)
    assert _min_rate_hz(1800.0, lat) == pytest.approx(hz, rel=1e-9)


def test_rotation_error_tolerance_at_1khz():
    tol = max(d for d in range(0, 90) if all(_rho(400.0, 1e-3, 0, dtheta=math.radians(e)) < 1
                                             for e in range(0, d + 1)))
    assert tol == pytest.approx(74, abs=2)          # measured 73°
    assert _rho(400.0, 1e-3, 0, dtheta=math.radians(-70)) < 1  # symmetric


def test_flipped_filter_sign_is_unstable_in_the_sampled_check():
    phi, gam, c, d = lead_filter_ss(PAPER.a, 1e-3, "zoh_mean")
    assert _rho(1800.0, 1e-3, 0, filter_ss=(phi, gam, c, d)) < 1
    assert _rho(1800.0, 1e-3, 0, filter_ss=(phi, -gam, c, d)) > 1


# ----------------------------------------------------------------------------- sampled check vs simulation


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
def test_sampled_check_agrees_with_a_discrete_simulation(Tf, latency_frames, k3):
    g = IBVSPIDGains(k3=k3)
    M = np.array([[0.22, 0.02], [0.02, 0.24]])
    cam = PlanarCamera(400.0, theta_rad=0.3, c_px=(64.0, 64.0))
    model = ConstMass(M)
    latency = latency_frames * Tf
    cert = certify(g, model, np.zeros((1, 2)), cam, frame_period_s=Tf, latency_s=latency, search_a=False)
    rho = cert.conditions["sampled_data_stable"]["value"]
    ctrl = IBVSPID(g, model, cam, ConstantReference(cam.to_image(np.zeros(2))), frame_period_s=Tf)
    err = _simulate(ctrl, M, cam, Tf, latency, T=6.0)
    if rho < 1:
        assert err[-1] < 1e-2 * err[0]
    else:
        assert err[-1] > 1e2 * err[0]
        # the growth rate is the monodromy's: the log of the envelope (maxima over windows of one
        # oscillation period of the dominant eigenvalue) grows by log ρ per frame period, within 5 %
        Phi = loop_monodromy(a=g.a, k1=g.k1, k2=g.k2, k3=g.k3, M=M, A_cam=cam.h_px_per_m * cam.R_hat,
                             R_hat=cam.R_hat, control_dt_s=1e-3, frame_period_s=Tf, latency_s=latency)
        lam = np.linalg.eigvals(Phi)
        lam = lam[np.argmax(np.abs(lam))]
        assert abs(lam) == pytest.approx(rho, rel=1e-12)
        nf = round(Tf / 1e-3)
        W = nf * max(1, math.ceil(2 * math.pi / max(abs(np.angle(lam)), 1e-9)))
        env = [err[i:i + W].max() for i in range(0, len(err) - W + 1, W)]
        env = np.log(env[len(env) // 2:])
        slope = np.polyfit(np.arange(len(env)) * W / nf, env, 1)[0]
        assert slope == pytest.approx(math.log(rho), rel=0.05)


# ----------------------------------------------------------------------------- report, search, RoA


def test_certificate_dict_report_and_search():
    model = ConstMass(np.diag([0.21, 0.25]))
    cam = PlanarCamera(1000.0)
    c = certify(PAPER, model, grid(0.016), cam, frame_period_s=1e-3)
    assert not c.certified
    d = json.loads(c.to_json())
    assert d["certified"] is False
    for cond in d["conditions"].values():
        assert {"value", "threshold", "pass"} <= set(cond)
    bad = d["conditions"]["Vdot_negative_definite"]
    assert bad["pass"] is False and bad["shortfall"] > 0
    a_min = bad["smallest_a"]
    assert 150 < a_min < 250
    again = certify(IBVSPIDGains(a=1.01 * a_min), model, grid(0.016), cam, frame_period_s=1e-3, search_a=False)
    assert again.conditions["Vdot_negative_definite"]["pass"]
    assert not certify(IBVSPIDGains(a=0.99 * a_min), model, grid(0.016), cam, frame_period_s=1e-3,
                       search_a=False).conditions["Vdot_negative_definite"]["pass"]
    text = str(c)
    assert "NOT CERTIFIED" in text and "Vdot_negative_definite" in text and "smallest passing a" in text


def test_handedness_mismatch_fails_the_certificate():
    cam = PlanarCamera(1800.0, handedness=-1)
    est = PlanarCamera(1800.0, handedness=1)
    c = certify(PAPER, ConstMass(0.22 * np.eye(2)), grid(0.005), cam, est, frame_period_s=1e-3)
    assert not c.certified
    assert not c.conditions["handedness"]["pass"]
    assert not c.conditions["sampled_data_stable"]["pass"]   # the mirrored loop is unstable too


def test_region_of_attraction_is_certified_and_respected():
    g, h = IBVSPIDGains(k3=0.0), 1800.0
    model = VaryingMass(m0=0.23, alpha=2.0, beta=-1.5)
    pts = grid(0.01, 5)
    c = certify(g, model, pts, PlanarCamera(h), frame_period_s=1e-3, search_a=False)
    roa = c.conditions["region_of_attraction"]
    e0 = roa["value"]
    assert c.certified and 0 < e0 < math.inf
    assert roa["excursion_bound_px"] <= c.info["region_halfwidth_px"] + 1e-9
    # no Coriolis → the unbounded level is infinite
    assert region_of_attraction(g, h, 0.21, 0.25, 0.0)["max_initial_error_unbounded_px"] == math.inf
    # V decreases along the nonlinear closed loop from an initial error at rest just inside the certificate
    Y0 = 0.95 * e0 * np.array([0.6, 0.8])
    s0 = np.concatenate([-Y0 / h, [0, 0], Y0, [0, 0], [0, 0]])
    sol = solve_ivp(_closed_loop(g, h, model), (0, 1.0), s0, rtol=1e-10, atol=1e-13, dense_output=True)
    ts = np.linspace(0, 1.0, 400)
    V = [lyapunov_value(g, h, model.task_mass_matrix(sol.sol(t)[0:2]), sol.sol(t)[4:6], sol.sol(t)[2:4],
                        sol.sol(t)[6:8], sol.sol(t)[8:10]) for t in ts]
    assert np.all(np.diff(V) < 1e-12 * V[0])
    assert V[-1] < 1e-3 * V[0]


# ----------------------------------------------------------------------------- the real 3-RRR (if present)


def test_default_3rrr_certificate_over_the_square_region():
    three_rrr = pytest.importorskip("robots.three_rrr")
    robot = three_rrr.three_rrr()
    c0 = robot.workspace_center()
    out = {}
    for h in (1000.0, 1500.0, 1800.0):
        pts = c0 + grid(16.0 / h, 3)
        cert = certify(PAPER, robot, pts, PlanarCamera(h, theta_rad=0.2), frame_period_s=1e-3, search_a=False)
        out[h] = cert
    lam = (out[1500.0].info["lambda_min_M_kg"], out[1500.0].info["lambda_max_M_kg"])
    assert 0.20 < lam[0] < 0.22 and 0.23 < lam[1] < 0.26          # DESIGN.md: ≈ 0.21–0.25 kg
    assert not out[1000.0].certified
    assert out[1500.0].certified and out[1800.0].certified
    assert out[1800.0].conditions["region_of_attraction"]["value"] > 0
    json.dumps(out[1800.0].to_dict(), allow_nan=False)
