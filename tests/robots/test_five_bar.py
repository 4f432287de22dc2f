"""Five-bar model: kinematics against finite differences, dynamics structure and energy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import robots
from robots.params import FiveBarParams
from robots.reference import simulate_five_bar
from tests.robots.conftest import fd_along, fd_jacobian
from vsbase.errors import ParameterError, SingularConfiguration, UnreachablePoint

# the circle experiment's neighbourhood, well inside the working-mode workspace
xs = st.floats(-0.05, 0.25)
ys = st.floats(0.22, 0.42)
# finite-difference checks: central differences with eps = 1e-6 have truncation
# error ~eps²·|f'''| and round-off ~1e-16/eps: 1e-7 relative is comfortably above both
FD_RTOL = 1e-7


def _well_conditioned(fb, q, tol=0.1):
    m = fb.singularity_measures(q)
    return min(abs(m["serial_2"]), abs(m["serial_5"]), abs(m["parallel"])) > tol


@settings(max_examples=60, deadline=None)
@given(xs, ys)
def test_ik_fk_round_trip(fb, x, y):
    try:
        q = fb.ik((x, y))
    except UnreachablePoint:
        assume(False)
    assume(_well_conditioned(fb, q, 0.05))
    # closed forms: only round-off (1e-12 m = 1 pm) separates fk(ik(p)) from p
    np.testing.assert_allclose(fb.fk(q), (x, y), atol=1e-12)
    m = fb.singularity_measures(q)
    assert m["serial_2"] > 0 and m["serial_5"] < 0 and m["parallel"] > 0   # the working mode


@settings(max_examples=40, deadline=None)
@given(st.floats(-0.6, 0.9), st.floats(1.6, 3.0))
def test_fk_ik_round_trip_in_working_mode(fb, t2, t5):
    try:
        p = fb.fk((t2, t5))
    except UnreachablePoint:
        assume(False)
    m = fb.singularity_measures((t2, t5))
    assume(m["serial_2"] > 0.05 and m["serial_5"] < -0.05 and m["parallel"] > 0.05)
    np.testing.assert_allclose(fb.ik(p, q_near=(t2, t5)), (t2, t5), atol=1e-10)


def test_home_is_circle_centre_and_start_pose(fb):
    np.testing.assert_allclose(fb.fk(fb.home()), (0.0775, 0.35), atol=1e-14)
    np.testing.assert_allclose(fb.workspace_center(), (0.0775, 0.35))
    # the paper's start pose theta2 = 0, theta5 = 180 deg lies in the working mode
    p0 = fb.fk((0.0, math.pi))
    np.testing.assert_allclose(p0, (0.1, math.sqrt(0.3 ** 2 - 0.25 ** 2)), atol=1e-14)
    np.testing.assert_allclose(fb.ik(p0), (0.0, math.pi), atol=1e-12)


@pytest.mark.parametrize("p", [(0.0775, 0.35), (0.03, 0.3), (0.16, 0.41), (0.1, 0.25)])
def test_jacobians_against_finite_differences(fb, p):
    q = fb.ik(p)
    J = fb.jacobian(q)
    np.testing.assert_allclose(J, fd_jacobian(fb.fk, q), rtol=FD_RTOL, atol=1e-10)
    np.testing.assert_allclose(fb.inverse_jacobian(q) @ J, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(fb.actuation_jacobian(q), fd_jacobian(fb.ik, p), rtol=FD_RTOL, atol=1e-8)
    qd = np.array([0.8, -1.3])
    np.testing.assert_allclose(fb.passive_rates(q, qd), fd_along(fb.passive_angles, q, qd), rtol=FD_RTOL, atol=1e-9)
    # link CG Jacobians: CG positions and link angles differentiated numerically
    def cg(qq):
        P = fb.joint_points(qq)
        th3, th4 = fb.passive_angles(qq)
        k = fb.params
        e = lambda t: np.array([math.cos(t), math.sin(t)])   # noqa: E731
        return np.array([np.r_[P[1] + k.r2_cg_m * e(qq[0]), qq[0]], np.r_[P[2] + k.r3_cg_m * e(th3), th3],
                         np.r_[P[3] + k.r4_cg_m * e(th4), th4], np.r_[P[0] + k.r5_cg_m * e(qq[1]), qq[1]]])
    np.testing.assert_allclose(fb.link_jacobians(q), fd_jacobian(cg, q), rtol=FD_RTOL, atol=1e-9)
    np.testing.assert_allclose(fb.Sdot(q, qd), fd_along(fb.inverse_jacobian, q, qd), rtol=1e-6, atol=1e-7)


def test_inverse_acceleration_eq44_matches_a_differentiated_trajectory(fb):
    # p(t) on the paper's circle (diameter 100 mm, period 2 s); q(t) = ik(p(t)) differentiated numerically
    w = math.pi
    p = lambda t: np.array([0.0775 + 0.05 * math.cos(w * t), 0.35 + 0.05 * math.sin(w * t)])   # noqa: E731
    for t in (0.1, 0.7, 1.3):
        v = 0.05 * w * np.array([-math.sin(w * t), math.cos(w * t)])
        a = -0.05 * w * w * np.array([math.cos(w * t), math.sin(w * t)])
        q, qd, qdd = fb.inverse_acceleration(p(t), v, a)
        h = 1e-4   # second difference: truncation h²·|q''''| ~ 1e-8, round-off 1e-16/h² ~ 1e-8
        qdd_fd = (fb.ik(p(t + h)) - 2 * q + fb.ik(p(t - h))) / h ** 2
        np.testing.assert_allclose(qdd, qdd_fd, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(qd, (fb.ik(p(t + h)) - fb.ik(p(t - h))) / (2 * h), rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("p", [(0.0775, 0.35), (0.0, 0.28), (0.18, 0.4)])
def test_mass_matrix_spd_and_bias_consistent_with_lagrange(fb, p):
    q = fb.ik(p)
    M = fb.mass_matrix(q)
    assert np.allclose(M, M.T, atol=0) and np.all(np.linalg.eigvalsh(M) > 0)
    qd = np.array([1.1, -0.7])
    # Lagrange with the same M: c = Ṁ qd − ½ ∂(qdᵀ M qd)/∂q, computed by finite differences
    Mdot = fd_along(fb.mass_matrix, q, qd)
    dT = fd_jacobian(lambda qq: qd @ fb.mass_matrix(qq) @ qd, q)
    np.testing.assert_allclose(fb.coriolis(q, qd), Mdot @ qd - 0.5 * dT, rtol=1e-6, atol=1e-9)
    # skew symmetry of Ṁ − 2C (Christoffel C), which implies qdᵀ(Ṁ − 2C)qd = 0
    C = fb.coriolis_matrix(q, qd)
    np.testing.assert_allclose(C @ qd, fb.coriolis(q, qd), atol=1e-15)
    N = Mdot - 2 * C
    np.testing.assert_allclose(N, -N.T, atol=1e-9)
    assert abs(qd @ N @ qd) < 1e-9
    # g is the gradient of the potential energy
    np.testing.assert_allclose(fb.gravity(q), fd_jacobian(lambda qq: fb.energy(qq, (0, 0)), q), rtol=1e-7)
    np.testing.assert_allclose(fb.bias(q, qd), fb.coriolis(q, qd) + fb.gravity(q), atol=1e-15)


def test_terms_equal_the_separate_calls(fb):
    q, qd = fb.home(), np.array([0.3, -0.2])
    M, b, S = fb.terms(q, qd)
    np.testing.assert_array_equal(M, fb.mass_matrix(q))
    np.testing.assert_array_equal(b, fb.bias(q, qd))
    np.testing.assert_array_equal(S, fb.actuation_jacobian(q))


def test_task_space_terms(fb):
    p, v = np.array([0.05, 0.33]), np.array([0.2, -0.1])
    Mx = fb.task_mass_matrix(p)
    assert np.all(np.linalg.eigvalsh(Mx) > 0) and np.allclose(Mx, Mx.T, atol=1e-15)
    Cx = fb.task_coriolis_matrix(p, v)
    N = fd_along(fb.task_mass_matrix, p, v) - 2 * Cx
    np.testing.assert_allclose(N, -N.T, atol=1e-8)
    # F = M_x a + C_x v + g_x reproduces Sᵀτ for τ = M qdd + C qd + g along a motion
    a = np.array([0.5, 0.3])
    q, qd, qdd = fb.inverse_acceleration(p, v, a)
    tau = fb.mass_matrix(q) @ qdd + fb.bias(q, qd)
    S = fb.actuation_jacobian(q)
    np.testing.assert_allclose(Mx @ a + Cx @ v + fb.task_gravity(p), S.T @ tau, rtol=1e-10)


def test_energy_conserved_in_a_hanging_free_swing(fb_hanging):
    q0 = np.array([-1.2, -1.9])
    t, q, qd = simulate_five_bar(fb_hanging, q0, (0.0, 0.0), np.zeros((100, 2)), 0.01)
    assert np.ptp(q[:, 0]) > 0.5      # it really swings
    E = np.array([fb_hanging.energy(a, b) for a, b in zip(q, qd)])
    # DOP853 at rtol 1e-10: the energy drift is a few 1e-12 J; 1e-9 J leaves margin
    # and is 1e-9 of the swing's ~1 J energy scale: a wrong bias term would show ~1e-2 J
    assert np.ptp(E) < 1e-9


def test_unreachable_and_singular_inputs(fb):
    with pytest.raises(UnreachablePoint, match=r"p = \(0\.1, 0\.6\)"):
        fb.ik((0.1, 0.6))
    # with 0.2 m couplers the loop cannot close when the crank tips are 0.5 m apart
    short = robots.five_bar(FiveBarParams(L3_m=0.2, L4_m=0.2))
    with pytest.raises(UnreachablePoint, match=r"q = \(0, 3\.14159\) rad cannot close"):
        short.fk((0.0, math.pi))
    # P 1 nm inside leg 2's reach circle: crank 2 and coupler 3 aligned to |sin| ~ 1e-4,
    # a serial singularity for singular_tol = 1e-3
    tight = robots.five_bar(FiveBarParams(singular_tol=1e-3))
    rho = 0.45 - 1e-9
    q = tight.ik((0.2 + rho * math.cos(2.0), rho * math.sin(2.0)))
    with pytest.raises(SingularConfiguration, match="serially singular"):
        tight.actuation_jacobian(q)
    # crank tips (almost) coincident, B = D: the couplers fold onto each other, sin(θ3−θ4) ~ 1e-9,
    # a parallel singularity (θ5 = π − θ2 and cos θ2 = −L1/(2 L2) = −2/3)
    t2 = math.acos(-2.0 / 3.0) + 1e-9
    with pytest.raises(SingularConfiguration, match="parallel singularity"):
        fb.mass_matrix((t2, math.pi - t2))
    with pytest.raises(ParameterError):
        fb.ik((0.1, float("nan")))
    with pytest.raises(ParameterError):
        fb.mass_matrix([0.1, 0.2, 0.3])


def test_workspace_map_marks_reach_and_conditioning(fb):
    wm = fb.workspace_map(np.linspace(-0.3, 0.5, 17), np.linspace(-0.1, 0.6, 15))
    assert wm.reachable.any() and not wm.reachable.all()
    assert np.all(wm.cond[wm.reachable] >= 1.0)
    assert np.all(np.isnan(wm.cond[~wm.reachable]))



@pytest.mark.parametrize("assembly", [1, -1])
def test_home_is_the_ik_of_its_own_point_in_both_assembly_modes(assembly):
    # the task-space terms go through ik(p): they must describe the configuration the plant is in
    fb = robots.five_bar(FiveBarParams(assembly_mode=assembly))
    q = fb.home()
    np.testing.assert_allclose(fb.ik(fb.fk(q)), q, atol=1e-12)
    M_q = fb.mass_matrix(q)
    Jinv = fb.actuation_jacobian(q)
    np.testing.assert_allclose(fb.task_mass_matrix(fb.fk(q)), Jinv.T @ M_q @ Jinv, rtol=1e-9)


def test_float_terms_are_what_the_array_methods_wrap(fb):
    # ctc_terms / gravity_floats / actuation_rows are the implementation; terms, mass_matrix, bias,
    # gravity and actuation_jacobian wrap them (bit-identical); gravity is checked independently as
    # the gradient of the potential energy (central differences, 1e-7 relative)
    for p, qd in (((0.0775, 0.35), (0.3, -0.2)), ((0.02, 0.3), (-1.0, 0.4))):
        q = fb.ik(p)
        M00, M01, M11, b0, b1 = fb.ctc_terms(q, qd)
        np.testing.assert_array_equal(fb.mass_matrix(q), [[M00, M01], [M01, M11]])
        np.testing.assert_array_equal(fb.bias(q, qd), [b0, b1])
        np.testing.assert_array_equal(fb.gravity(q), fb.gravity_floats(q))
        np.testing.assert_array_equal(fb.actuation_jacobian(q), fb.actuation_rows(q))
        g_fd = fd_jacobian(lambda qq: fb.energy(qq, (0.0, 0.0)), q)
        np.testing.assert_allclose(fb.gravity_floats(q), g_fd, rtol=1e-7)
        assert all(type(v) is float for v in fb.gravity_floats(q))


def test_hanging_mode_workspace_center_is_below_the_crank_tips(fb_hanging):
    # cranks straight down, θ2 = θ5 = −π/2: tips B = (L1, −L2), D = (0, −L5) at one height; equal
    # couplers meet half-way between them, sqrt(L3² − (L1/2)²) below: (0.1, −0.15 − √0.08) m
    p = fb_hanging.workspace_center()
    np.testing.assert_allclose(p, (0.1, -0.15 - math.sqrt(0.3 ** 2 - 0.1 ** 2)), atol=1e-14)
    np.testing.assert_allclose(fb_hanging.home(), (-0.5 * math.pi, -0.5 * math.pi))


def test_bad_joint_input_names_the_argument(fb):
    """``fk`` and ``S`` name the argument they refuse (``q``), as a user calling the model by hand reads it."""
    for call in (lambda: fb.fk((0.1, math.nan)), lambda: fb.fk((0.1,))):
        with pytest.raises(ParameterError) as ei:
            call()
        assert str(ei.value).startswith("q ="), str(ei.value)


def test_inverse_acceleration_keeps_the_turns_of_q_near(fb):
    """``inverse_acceleration(p, v, a, q_near)`` returns the angles nearest to ``q_near`` (as ``ik`` does), with
    the same rates and accelerations: a trajectory generator that counts turns gets continuous angles."""
    p, v, a = (0.02, 0.2), (0.05, -0.02), (0.3, 0.1)
    q0, qd0, qdd0 = fb.inverse_acceleration(p, v, a)
    turns = 2 * math.pi * np.array([2.0, -1.0])
    q1, qd1, qdd1 = fb.inverse_acceleration(p, v, a, q0 + turns + 0.2)
    np.testing.assert_allclose(q1, q0 + turns, atol=1e-12)
    np.testing.assert_allclose(qd1, qd0, rtol=1e-12)
    np.testing.assert_allclose(qdd1, qdd0, rtol=1e-9, atol=1e-12)
