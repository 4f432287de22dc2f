"""3-RRR model: per-arm IK/FK, S, W, Ẇ against finite differences, task-space dynamics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import robots
from robots.params import ThreeRRRParams
from tests.robots.conftest import fd_along, fd_jacobian
from vsbase.errors import ParameterError, SingularConfiguration, UnreachablePoint

# ±5 cm around the centre: the region the square experiment uses, and more
coord = st.floats(-0.05, 0.05)
FD_RTOL = 1e-7   # central differences, eps = 1e-6 (see tests/robots/test_five_bar.py)


@settings(max_examples=60, deadline=None)
@given(coord, coord)
def test_ik_fk_round_trip(rrr, x, y):
    q, a = rrr.ik_arms((x, y))
    assert np.all(np.sin(a) > 0)                   # the default branches (+1, +1, +1)
    L = rrr.params.L_m
    for i, (bx, by) in enumerate(rrr.params.bases_W_m):   # X = B_i + L e(q_i) + L e(q_i + α_i)
        X = np.array([bx + L * math.cos(q[i]) + L * math.cos(q[i] + a[i]),
                      by + L * math.sin(q[i]) + L * math.sin(q[i] + a[i])])
        np.testing.assert_allclose(X, (x, y), atol=1e-15)
    # FK from arms 1-2 checked against arm 3: round-off only (1e-12 m)
    np.testing.assert_allclose(rrr.fk(q), (x, y), atol=1e-12)
    np.testing.assert_allclose(rrr.passive_angles(q), a, atol=1e-10)


@pytest.mark.parametrize("x", [(0.0, 0.0), (0.03, -0.02), (-0.04, 0.035)])
def test_S_W_Wdot_against_finite_differences(rrr, x):
    x = np.array(x)
    q, a = rrr.ik_arms(x)
    qa = lambda xx: np.r_[rrr.ik_arms(xx)]   # noqa: E731
    W_fd = fd_jacobian(qa, x)
    np.testing.assert_allclose(rrr.W(x), W_fd, rtol=FD_RTOL, atol=1e-7)
    # eq. (33) with a + sign: S = ∂q_a/∂X row i = e(q_i+α_i)ᵀ/(L sin α_i)
    np.testing.assert_allclose(rrr.S(q, a), W_fd[:3], rtol=FD_RTOL, atol=1e-7)
    np.testing.assert_allclose(rrr.actuation_jacobian(q), rrr.S(q, a), atol=1e-9)
    v = np.array([0.12, -0.07])
    np.testing.assert_allclose(rrr.Wdot(x, v), fd_along(rrr.W, x, v), rtol=1e-6, atol=1e-7)


def test_mass_matrix_at_centre_and_eigenvalue_span(rrr):
    M0 = rrr.task_mass_matrix(rrr.workspace_center())
    # symmetric arms: M is isotropic at the centre; the design estimate was ≈ 0.22 kg, we get 0.2270 kg
    np.testing.assert_allclose(M0, 0.22703125 * np.eye(2), atol=1e-12)
    g = np.linspace(-0.04, 0.04, 9)
    ev = np.array([np.linalg.eigvalsh(rrr.task_mass_matrix((x, y))) for x in g for y in g])
    assert np.all(ev > 0)
    # design estimate: ≈ 0.17–0.30 kg over the ±4 cm square; measured 0.1712–0.3138 kg
    assert 0.165 < ev.min() < 0.175 and 0.30 < ev.max() < 0.32


@pytest.mark.parametrize("x", [(0.0, 0.0), (0.035, 0.01), (-0.02, -0.04)])
def test_task_dynamics_structure(rrr, x):
    v = np.array([0.2, 0.15])
    M = rrr.task_mass_matrix(x)
    assert np.allclose(M, M.T, atol=1e-16) and np.all(np.linalg.eigvalsh(M) > 0)
    C = rrr.task_coriolis_matrix(x, v)
    N = fd_along(rrr.task_mass_matrix, x, v) - 2 * C    # Property 2 of seed 001
    np.testing.assert_allclose(N, -N.T, atol=1e-8)
    assert abs(v @ N @ v) < 1e-9
    np.testing.assert_array_equal(rrr.task_gravity(x), 0.0)
    # kinetic energy from the links themselves (uniform bars, rotors on the proximal joints), with the
    # joint velocities by central differences of the joint positions: an independent route to ½ẊᵀMẊ
    assert 0.5 * v @ M @ v == pytest.approx(_link_kinetic_energy(rrr, x, v), rel=1e-7)
    assert rrr.kinetic_energy(x, v) == pytest.approx(_link_kinetic_energy(rrr, x, v), rel=1e-7)
    # the horizontal plane: no gravity torque, as floats and as the array
    q = rrr.ik(x)
    assert rrr.gravity_floats(q) == (0.0, 0.0, 0.0)
    np.testing.assert_array_equal(rrr.gravity(q), np.zeros(3))
    with pytest.raises(ParameterError):
        rrr.gravity_floats((0.0, 1.0))


def test_joint_space_maps_are_consistent(rrr):
    q = rrr.ik((0.02, 0.01))
    qd = rrr.actuation_jacobian(q) @ np.array([0.1, -0.05])
    S = rrr.actuation_jacobian(q)
    St_pinv = S @ np.linalg.inv(S.T @ S)
    np.testing.assert_allclose(S.T @ St_pinv, np.eye(2), atol=1e-12)
    Mq = rrr.mass_matrix(q)
    assert np.linalg.matrix_rank(Mq, tol=1e-12) == 2 and np.allclose(Mq, Mq.T)
    # minimum-norm torques map back to the task-space force: Sᵀ τ = M_x ẍ + C_x ẋ
    x, v = rrr.fk(q), np.array([0.1, -0.05])
    a = np.array([0.3, 0.2])
    qdd = S @ a + rrr.Wdot(x, v)[:3] @ v
    tau = Mq @ qdd + rrr.bias(q, qd)
    np.testing.assert_allclose(S.T @ tau, rrr.task_mass_matrix(x) @ a + rrr.task_coriolis_matrix(x, v) @ v,
                               rtol=1e-10, atol=1e-14)
    np.testing.assert_array_equal(rrr.gravity(q), np.zeros(3))
    M, b, S2 = rrr.task_terms(q, qd)
    np.testing.assert_allclose(M, rrr.task_mass_matrix(x), rtol=1e-12)
    np.testing.assert_allclose(b, rrr.task_coriolis_matrix(x, v) @ v, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(S2, S, rtol=1e-9)


def test_default_branches_give_an_isotropic_centre(rrr):
    q, a = rrr.ik_arms(rrr.workspace_center())
    np.testing.assert_allclose(rrr.home(), q)
    S = rrr.S(q, a)
    sv = np.linalg.svd(S, compute_uv=False)
    assert sv[0] / sv[1] == pytest.approx(1.0, abs=1e-12)


def test_bad_input(rrr):
    with pytest.raises(UnreachablePoint, match=r"X = \(0\.3, 0\) m is unreachable.*arm 1"):
        rrr.ik((0.3, 0.0))
    q = rrr.home()
    with pytest.raises(UnreachablePoint, match="inconsistent"):
        rrr.fk(q + np.array([0.0, 0.0, 0.2]))     # arm 3 disagrees with arms 1-2
    with pytest.raises(SingularConfiguration, match="arm 1"):
        rrr.S(q, (0.0, 1.0, 1.0))
    # a point on arm 1's boundary circle (|X − B1| = 2L − 1 nm): that arm is stretched
    B1 = np.array(rrr.params.bases_W_m[0])
    tight = robots.three_rrr(ThreeRRRParams(singular_tol=1e-3))
    with pytest.raises(SingularConfiguration, match="arm 1 is singular"):
        tight.ik(B1 + (0.3 - 1e-9) * np.array([math.cos(0.6), math.sin(0.6)]))
    with pytest.raises(ParameterError):
        rrr.task_mass_matrix((0.0, float("inf")))


def test_workspace_map(rrr):
    wm = rrr.workspace_map(np.linspace(-0.2, 0.2, 21), np.linspace(-0.2, 0.2, 21))
    assert wm.reachable[10, 10] and not wm.reachable[0, 0]
    assert wm.cond[10, 10] == pytest.approx(1.0, abs=1e-9)


def _cross(a, b):
    return a[0] * b[1] - a[1] * b[0]


def _link_kinetic_energy(rrr, x, v, eps=1e-7):
    p = rrr.params
    P0, P1 = rrr.joint_points(x - eps * v), rrr.joint_points(x + eps * v)
    P, Pd = rrr.joint_points(x), (P1 - P0) / (2 * eps)     # rows: B1..B3, E1..E3, X  [m], [m/s]
    L, mp, md, Jr = p.L_m, p.m_proximal_kg, p.m_distal_kg, p.rotor_inertia_joint_kgm2
    T = 0.0
    for i in range(3):
        e, ed, xd = P[3 + i], Pd[3 + i], Pd[6]
        w_prox = _cross(e - P[i], ed) / L ** 2               # proximal bar turning about its base
        T += 0.5 * (mp * L ** 2 / 3 + Jr) * w_prox ** 2
        w_dist = _cross(P[6] - e, xd - ed) / L ** 2
        T += 0.5 * md * np.sum((0.5 * (ed + xd)) ** 2) + 0.5 * (md * L ** 2 / 12) * w_dist ** 2
    return T



def test_bad_input_names_the_argument(rrr):
    """Every public entry names its argument in a refusal (``x``, ``q_active``, ``qd_active``), as a user
    calling the model by hand reads it."""
    q = rrr.home()
    for call, name in ((lambda: rrr.ik_arms((0.0, math.nan)), "x"),
                       (lambda: rrr.fk((0.0, 1.0)), "q_active"),
                       (lambda: rrr.task_terms(q, (0.0, math.inf, 0.0)), "qd_active")):
        with pytest.raises(ParameterError) as ei:
            call()
        assert str(ei.value).startswith(f"{name} ="), str(ei.value)


def test_ik_arms_unwraps_each_angle_next_to_q_near(rrr):
    """With ``q_near`` the active angles are the 2π-equivalents nearest to it (the encoders count turns);
    without it they are wrapped into [−π, π)."""
    x = (0.01, -0.02)
    q0, _ = rrr.ik_arms(x)
    assert np.all((q0 >= -math.pi) & (q0 < math.pi))
    near = q0 + 2 * math.pi * np.array([1.0, -2.0, 3.0]) + 0.3
    q1, _ = rrr.ik_arms(x, near)
    np.testing.assert_allclose(q1, q0 + 2 * math.pi * np.array([1.0, -2.0, 3.0]), atol=1e-12)
