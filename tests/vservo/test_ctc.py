"""Computed torque on an analytic stand-in 2-DOF model (a planar 2R arm in a vertical plane)."""

import math

import numpy as np
import pytest

from vsbase.errors import ParameterError
from vservo.ctc import (
    EXPERIMENTAL_GAINS,
    SIMULATION_GAINS,
    ComputedTorque,
    CTCGains,
    DesiredJointMotion,
    JointPID,
    JointPIDGains,
    joint_motion,
)
from vservo.references import CartesianCircle, CartesianCircleParams

L1, L2 = 0.25, 0.22
M1, M2, LC1, LC2, I1, I2, G = 0.3, 0.25, 0.12, 0.10, 2e-3, 1.5e-3, 9.8


class Arm2R:
    """Analytic 2R arm: the stand-in for the five-bar's ``ik``, ``J⁻¹``, ``M``, ``C ω + g``."""

    n_active = 2

    def fk(self, q):
        return np.array([L1 * math.cos(q[0]) + L2 * math.cos(q[0] + q[1]),
                         L1 * math.sin(q[0]) + L2 * math.sin(q[0] + q[1])])

    def ik(self, p):
        x, y = p
        c2 = (x * x + y * y - L1 * L1 - L2 * L2) / (2 * L1 * L2)
        q2 = math.acos(max(-1.0, min(1.0, c2)))        # elbow branch q2 > 0
        q1 = math.atan2(y, x) - math.atan2(L2 * math.sin(q2), L1 + L2 * math.cos(q2))
        return np.array([q1, q2])

    def jacobian(self, q):
        s1, c1 = math.sin(q[0]), math.cos(q[0])
        s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
        return np.array([[-L1 * s1 - L2 * s12, -L2 * s12], [L1 * c1 + L2 * c12, L2 * c12]])

    def actuation_jacobian(self, q):
        return np.linalg.inv(self.jacobian(q))

    def mass_matrix(self, q):
        c2 = math.cos(q[1])
        m11 = M1 * LC1 ** 2 + M2 * (L1 ** 2 + LC2 ** 2 + 2 * L1 * LC2 * c2) + I1 + I2
        m12 = M2 * (LC2 ** 2 + L1 * LC2 * c2) + I2
        return np.array([[m11, m12], [m12, M2 * LC2 ** 2 + I2]])

    def gravity(self, q):
        c1, c12 = math.cos(q[0]), math.cos(q[0] + q[1])
        return np.array([(M1 * LC1 + M2 * L1) * G * c1 + M2 * LC2 * G * c12, M2 * LC2 * G * c12])

    def bias(self, q, qd):
        hh = -M2 * L1 * LC2 * math.sin(q[1])
        cw = np.array([hh * qd[1] * (2 * qd[0] + qd[1]), -hh * qd[0] ** 2])
        return cw + self.gravity(q)


class Arm2RClosedForms(Arm2R):
    """The same arm exposing the closed forms (J⁻¹ and the inverse acceleration kinematics, eq. 44 style:
    ``q, qd, qdd = inverse_acceleration(p, v, a)`` as robots.five_bar has it)."""

    def inverse_jacobian(self, q):
        return self.actuation_jacobian(q)

    def inverse_acceleration(self, p, pd, pdd):
        q = self.ik(p)
        return q, self.inverse_jacobian(q) @ pd, self._qdd(q, pd, pdd)

    def _qdd(self, q, pd, pdd):
        qd = self.inverse_jacobian(q) @ pd
        s1, c1 = math.sin(q[0]), math.cos(q[0])
        s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
        w1, w12 = qd[0], qd[0] + qd[1]
        Jd_qd = np.array([-L1 * c1 * w1 ** 2 - L2 * c12 * w12 ** 2, -L1 * s1 * w1 ** 2 - L2 * s12 * w12 ** 2])
        return self.inverse_jacobian(q) @ (pdd - Jd_qd)


CIRCLE = CartesianCircleParams(center_m=(0.15, 0.25), diameter_m=0.10, period_s=2.0)


def rk4_run(ctrl, model, q0, qd0, T=2.0, dt=1e-3, sub=4):
    """Exact model, torque held over each control period, RK4 with `sub` substeps."""
    q, qd = np.array(q0, float), np.array(qd0, float)
    ctrl.reset()
    err = []

    def f(q, qd, tau):
        return qd, np.linalg.solve(model.mass_matrix(q), tau - model.bias(q, qd))

    for j in range(int(round(T / dt))):
        t = j * dt
        tau = ctrl.step(t, q, qd)
        qr, qdr, _ = ctrl.desired.at(t)
        err.append((np.abs(qr - q).max(), np.abs(qdr - qd).max()))
        h = dt / sub
        for _ in range(sub):
            k1 = f(q, qd, tau)
            k2 = f(q + h / 2 * k1[0], qd + h / 2 * k1[1], tau)
            k3 = f(q + h / 2 * k2[0], qd + h / 2 * k2[1], tau)
            k4 = f(q + h * k3[0], qd + h * k3[1], tau)
            q = q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            qd = qd + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    return np.array(err)


def test_desired_motion_fallback_matches_closed_forms_and_differentiates():
    circ = CartesianCircle(CIRCLE)
    a, b = Arm2R(), Arm2RClosedForms()
    for t in np.linspace(0, 2, 7):
        p, pd, pdd = circ.sample(t)
        qa, qda, qdda = joint_motion(a, p, pd, pdd)      # ik + J⁻¹ + central differences of J⁻¹
        qb, qdb, qddb = joint_motion(b, p, pd, pdd)      # closed forms (five-bar API)
        assert np.allclose(qa, qb) and np.allclose(qda, qdb, rtol=1e-12)
        assert np.allclose(qdda, qddb, rtol=1e-7, atol=1e-8)   # FD truncation O(δ²), δ = 1e-5 s
        # θ_d, ω_d, α_d are consistent time derivatives of each other along the path
        d = 1e-5
        qp, qdp, _ = joint_motion(b, *circ.sample(t + d))
        qm, qdm, _ = joint_motion(b, *circ.sample(t - d))
        assert np.allclose((qp - qm) / (2 * d), qdb, rtol=1e-6, atol=1e-8)
        assert np.allclose((qdp - qdm) / (2 * d), qddb, rtol=1e-5, atol=1e-6)
        assert np.allclose(a.fk(qa), p, atol=1e-12)


@pytest.mark.parametrize("gains", [SIMULATION_GAINS, EXPERIMENTAL_GAINS])
def test_ctc_tracks_from_a_matching_start(gains):
    """With the exact model the continuous law gives e ≡ 0; the only residual is the torque's ZOH over the
    control period, so the error is O(dt): it halves with dt (→ 0) and is < 1e-3 rad at 1 ms."""
    errs = []
    for dt in (1e-3, 5e-4):
        model = Arm2R()
        ctrl = ComputedTorque(gains, model, CartesianCircle(CIRCLE), control_dt_s=dt)
        q0, qd0, _ = ctrl.desired.at(0.0)
        errs.append(rk4_run(ctrl, model, q0, qd0, T=1.0, dt=dt, sub=2).max(axis=0))
    assert errs[0][0] < 1e-3 and errs[0][1] < 3e-3
    assert errs[0][0] / errs[1][0] == pytest.approx(2.0, rel=0.05)
    assert errs[0][1] / errs[1][1] == pytest.approx(2.0, rel=0.05)


def test_ctc_error_decays_from_an_offset():
    model = Arm2RClosedForms()
    gains = CTCGains(kp=100.0, kv=20.0)        # ë + 20ė + 100e = 0: a double pole at −10 1/s
    circ = CartesianCircle(CIRCLE)
    ctrl = ComputedTorque(gains, model, circ)
    q0, qd0, _ = ctrl.desired.at(0.0)
    err = rk4_run(ctrl, model, q0 + np.array([0.05, -0.04]), qd0, T=2.0, sub=2)
    ref = rk4_run(ComputedTorque(gains, model, circ), model, q0, qd0, T=2.0, sub=2)
    assert err[0, 0] == pytest.approx(0.05)
    # the offset decays (≈ (1 + 10t) e^{−10t}: 4e-8 at 2 s) to the O(dt) floor of the matching start
    assert abs(err[-1, 0] - ref[-1, 0]) < 2e-3 * err[0, 0]


def test_joint_pid_tracks_worse_than_ctc():
    model = Arm2R()
    circ = CartesianCircle(CIRCLE)
    ctc = ComputedTorque(SIMULATION_GAINS, model, circ)
    pid = JointPID(JointPIDGains(kp=5.0, kv=0.2), model, circ)
    q0, qd0, _ = ctc.desired.at(0.0)
    e_ctc = rk4_run(ctc, model, q0, qd0, T=1.0)[:, 0].max()
    e_pid = rk4_run(pid, model, q0, qd0, T=1.0)[:, 0].max()
    assert np.isfinite(e_pid) and e_pid > 10 * e_ctc
    assert ctc.log_columns[:4] == ("q1_ref", "q2_ref", "qd1_ref", "qd2_ref")
    assert len(ctc.log_values()) == len(ctc.log_columns)


@pytest.mark.parametrize("kw,name", [({"kp": 0.0}, "kp"), ({"kv": -1.0}, "kv"), ({"ki": math.nan}, "ki"),
                                     ({"kp": math.inf}, "kp")])
def test_bad_gains(kw, name):
    with pytest.raises(ParameterError, match=name):
        CTCGains(**kw)


def test_cache_is_periodic():
    d = DesiredJointMotion(Arm2R(), CartesianCircle(CIRCLE), 1e-3)
    a = d.at(0.25)
    b = d.at(0.25 + 2.0)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))


def test_ctc_on_the_five_bar_tracks_the_circle():
    five_bar = pytest.importorskip("robots.five_bar")
    fb = five_bar.five_bar()
    if fb.params.viscous_Nms or fb.params.coulomb_Nm:
        pytest.skip("default five-bar has friction")
    circ = CartesianCircle(CartesianCircleParams(period_s=4.0))
    ctrl = ComputedTorque(SIMULATION_GAINS, fb, circ)
    q, qd, _ = ctrl.desired.at(0.0)
    dt, sub = 1e-3, 2
    emax = 0.0
    for j in range(1000):
        t = j * dt
        tau = ctrl.step(t, q, qd)
        qr, _, _ = ctrl.desired.at(t)
        emax = max(emax, float(np.abs(qr - q).max()))
        h = dt / sub
        for _ in range(sub):   # RK4 on the analytic five-bar
            f = lambda q_, w_, tau=tau: (w_, fb.forward_dynamics(q_, w_, tau))
            k1 = f(q, qd)
            k2 = f(q + h / 2 * k1[0], qd + h / 2 * k1[1])
            k3 = f(q + h / 2 * k2[0], qd + h / 2 * k2[1])
            k4 = f(q + h * k3[0], qd + h * k3[1])
            q = q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            qd = qd + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    assert emax < 2e-3      # paper's simulation: 0.014 rad; ours is the O(dt) ZOH residual only
    assert np.allclose(fb.fk(q), circ(1.0), atol=1e-3)


class _NoFastTerms:
    """The five-bar seen only through its public numpy API (no ``ctc_terms``): the generic path."""

    def __init__(self, fb):
        self._fb = fb
        self.n_active = 2
        self.params = fb.params

    def __getattr__(self, name):
        if name == "ctc_terms":
            raise AttributeError(name)
        return getattr(self._fb, name)


def test_ctc_step_equals_the_law_with_numpy_on_both_model_paths():
    """τ = M (α_d + Kp e + Kv ė + Ki ∫e) + (C ω + g), against numpy with the model's mass_matrix and bias,
    with and without the model's plain-float ``ctc_terms`` (the two paths of the one implementation)."""
    five_bar = pytest.importorskip("robots.five_bar")
    fb = five_bar.five_bar()
    circ = CartesianCircle(CartesianCircleParams(period_s=4.0))
    gains = CTCGains(100.0, 20.0, 10.0)
    rng = np.random.default_rng(5)
    for model in (fb, _NoFastTerms(fb)):
        ctrl = ComputedTorque(gains, model, circ)
        assert (ctrl._terms is None) == isinstance(model, _NoFastTerms)
        I = np.zeros(2)
        for k in range(20):
            t = k * 1e-3
            qr, qdr, qddr = ctrl.desired.at(t)
            q, qd = qr + rng.normal(scale=1e-2, size=2), qdr + rng.normal(scale=1e-1, size=2)
            tau = ctrl.step(t, q, qd)
            e, ed = qr - q, qdr - qd
            I = I + 1e-3 * e
            ref = fb.mass_matrix(q) @ (qddr + gains.kp * e + gains.kv * ed + gains.ki * I) + fb.bias(q, qd)
            np.testing.assert_allclose(tau, ref, rtol=1e-12, atol=1e-14)


def test_at_is_at_lists_as_arrays():
    d = DesiredJointMotion(Arm2R(), CartesianCircle(CIRCLE), 1e-3)
    for t in (0.0, 0.123, 1.999):
        for a, b in zip(d.at(t), d.at_lists(t)):
            assert isinstance(a, np.ndarray) and a.tolist() == b
