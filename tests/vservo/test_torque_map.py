"""τ = (Sᵀ)† u: the exact pseudo-inverse for every full-rank S; damped (and flagged) only when asked for."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from vsbase.errors import ParameterError, SingularConfiguration
from vservo.torque_map import DEFAULT_DAMPING_THRESHOLD, sigma_min, torque_map, torque_map_info


def _full_rank(S):
    return np.linalg.cond(S) < 1e6


@settings(max_examples=200, deadline=None)
@given(m=st.integers(2, 6), data=st.data())
def test_pseudo_inverse_identity_and_minimum_norm(m, data):
    # magnitudes below 1e-6 are drawn as 0 (subnormal products underflow in any formula)
    el = st.floats(-20, 20, allow_nan=False).map(lambda x: 0.0 if abs(x) < 1e-6 else x)
    S = data.draw(arrays(float, (m, 2), elements=el))
    u = data.draw(arrays(float, (2,), elements=el))
    if not _full_rank(S):
        return
    info = torque_map_info(S, u)
    assert not info.damped
    scale = np.linalg.norm(u) + 1e-300
    # Sᵀ (Sᵀ)† u = u to round-off (relative to the condition number of SᵀS)
    cond = np.linalg.cond(S) ** 2
    assert np.allclose(S.T @ info.tau, u, rtol=0, atol=1e-13 * cond * scale + 1e-300)
    # the minimum-norm solution of Sᵀτ = u, as numpy's least squares gives it
    ref = np.linalg.lstsq(S.T, u, rcond=None)[0]
    assert np.allclose(info.tau, ref, rtol=1e-9, atol=1e-12 * cond * scale / max(sigma_min(S), 1e-300))
    assert info.sigma_min == pytest.approx(sigma_min(S), rel=1e-9)


def test_matrix_identity_on_basis():
    rng = np.random.default_rng(3)
    S = rng.normal(size=(3, 2)) * 8
    T = np.column_stack([torque_map(S, e) for e in np.eye(2)])   # (Sᵀ)†, 3×2
    assert np.allclose(S.T @ T, np.eye(2), atol=1e-14)
    assert np.allclose(T, np.linalg.pinv(S.T), atol=1e-14)
    assert not np.allclose(T, np.linalg.pinv(S).T[:, ::-1])  # sanity: not a permutation of pinv(S)


def test_default_is_exact_no_damping():
    """The default threshold is fixed at 0 rad/m: the exact map, never damped by default (issue 13)."""
    assert DEFAULT_DAMPING_THRESHOLD == 0.0


def test_issue_example_is_exact():
    # cond(S) = 2: the old absolute threshold (1 rad/m) damped it to (0.571, 0.5, 0)
    info = torque_map_info([[1.0, 0.0], [0.0, 0.5], [0.0, 0.0]], [1.0, 1.0])
    assert not info.damped and info.sigma_min == pytest.approx(0.5, rel=1e-15)
    assert np.allclose(info.tau, [1.0, 2.0, 0.0], rtol=1e-15, atol=1e-15)


@pytest.mark.parametrize("m", [2, 3, 4])
def test_random_order_one_S_against_lstsq_and_pinv(m):
    """500 draws of S (m×2) and u with N(0, 1) entries: τ equals numpy's least squares within
    1e-13·cond(S)²·‖τ‖ (the 2×2 normal equations lose cond² digits; lstsq/pinv use the SVD)."""
    rng = np.random.default_rng(10 + m)
    worst = 0.0
    for _ in range(500):
        S, u = rng.normal(size=(m, 2)), rng.normal(size=2)
        info = torque_map_info(S, u)
        ref = np.linalg.lstsq(S.T, u, rcond=None)[0]
        assert not info.damped
        err = np.max(np.abs(info.tau - ref)) / (np.linalg.norm(ref) * np.linalg.cond(S) ** 2)
        worst = max(worst, err)
        assert np.allclose(info.tau, np.linalg.pinv(S.T) @ u, rtol=0,
                           atol=1e-13 * np.linalg.cond(S) ** 2 * np.linalg.norm(ref))
    assert worst < 1e-13


@pytest.mark.parametrize("eps", [0.5, 2.0, 6.0])
def test_damped_formula_against_numpy(eps):
    """Damped: τ = S (SᵀS + λ²I)⁻¹ u with λ² = ε² − σ_min², against numpy.linalg.solve and the SVD."""
    rng = np.random.default_rng(4)
    for _ in range(200):
        S, u = rng.normal(size=(3, 2)), rng.normal(size=2)
        sv = np.linalg.svd(S, compute_uv=False)
        info = torque_map_info(S, u, damping_threshold=eps)
        assert info.damped == (sv[-1] < eps)
        lam2 = max(eps ** 2 - sv[-1] ** 2, 0.0)
        ref = S @ np.linalg.solve(S.T @ S + lam2 * np.eye(2), u)
        assert np.allclose(info.tau, ref, rtol=1e-10, atol=1e-12)


def test_damped_near_singularity_is_bounded_and_continuous():
    eps = 1.0
    u = np.array([1.0, -2.0])
    base = np.array([[5.0, 0.0], [0.0, 1.0], [3.0, 0.0]])
    for s in (0.5 * eps, 1e-3 * eps, 0.0):
        S = base.copy()
        S[1, 1] = s
        info = torque_map_info(S, u, damping_threshold=eps)
        assert info.damped
        assert info.sigma_min == pytest.approx(s, abs=1e-12)
        lam = math.sqrt(eps ** 2 - info.sigma_min ** 2)
        assert np.linalg.norm(info.tau) <= np.linalg.norm(u) / (2 * lam) + 1e-12
        assert np.all(np.isfinite(info.tau))
        if s > 0.0:  # undamped it is the exact, large solution
            assert np.allclose(torque_map(S, u), np.linalg.lstsq(S.T, u, rcond=None)[0], rtol=1e-12)
    # continuity across the threshold
    S1, S2 = base.copy(), base.copy()
    S1[1, 1], S2[1, 1] = eps * (1 + 1e-9), eps * (1 - 1e-9)
    kw = {"damping_threshold": eps}
    assert np.allclose(torque_map(S1, u, **kw), torque_map(S2, u, **kw), rtol=1e-6)
    assert not torque_map_info(S1, u, **kw).damped and torque_map_info(S2, u, **kw).damped


@pytest.mark.parametrize("S", [np.zeros((3, 2)), [[1.0, 2.0], [2.0, 4.0], [-1.0, -2.0]], [[1.0, 0.0], [0.0, 0.0]]])
def test_singular_without_damping_is_a_clear_error(S):
    with pytest.raises(SingularConfiguration, match="singular.*damping_threshold = 0.0"):
        torque_map(S, [1.0, 0.5])
    tau = torque_map(S, [1.0, 0.5], damping_threshold=1.0)   # damped: finite
    assert np.all(np.isfinite(tau))


def test_negative_threshold_is_refused():
    with pytest.raises(ParameterError, match="damping_threshold"):
        torque_map(np.eye(2), [1.0, 0.0], damping_threshold=-1.0)


@pytest.mark.parametrize("S,u", [(np.ones((1, 2)), np.ones(2)), (np.ones((3, 3)), np.ones(2)),
                                 (np.ones((3, 2)), np.ones(3)), (np.full((3, 2), np.nan), np.ones(2))])
def test_bad_shapes(S, u):
    with pytest.raises(ParameterError):
        torque_map(S, u)


# --- gaps found by mutation testing (docs/development.md, "Mutation testing") ---

@pytest.mark.parametrize("m,factor", [(2, 1.5), (2, 2.5), (3, 2.5), (3, 3.5), (4, 3.5), (4, 4.5)])
def test_singular_exactly_when_numpy_matrix_rank_says_so(m, factor):
    """The singularity test is numpy's matrix_rank tolerance σ_min ≤ max(m, 2)·ε·σ_max: S = diag(1, f·ε)
    padded with zero rows is singular for f just below m and regular just above it (the factor m, not 2
    or 3 for every m)."""
    S = np.zeros((m, 2))
    S[0, 0], S[1, 1] = 1.0, factor * np.finfo(float).eps
    if np.linalg.matrix_rank(S) < 2:
        with pytest.raises(SingularConfiguration):
            torque_map(S, [1.0, 1.0])
    else:
        tau = torque_map(S, [1.0, 1.0])
        assert np.allclose(tau, np.linalg.lstsq(S.T, [1.0, 1.0], rcond=None)[0], rtol=1e-12)


def test_exact_rationals_are_converted_to_float():
    """S and u are taken as float arrays: Fractions (an object array without the conversion, which the
    finiteness check and the SVD refuse) give the numbers of their float values."""
    from fractions import Fraction as F
    S = [[F(1, 3), F(2)], [F(-1), F(1, 7)], [F(0), F(5, 2)]]
    u = [F(1, 2), F(-3)]
    Sf, uf = np.array(S, dtype=float), np.array(u, dtype=float)
    assert np.array_equal(torque_map(S, u), torque_map(Sf, uf))
    assert np.array_equal(torque_map(Sf, u), torque_map(Sf, uf))
    assert sigma_min(S) == sigma_min(Sf) == np.linalg.svd(Sf, compute_uv=False)[-1]


def test_sigma_min_is_the_last_singular_value_for_any_row_count():
    # a 1×2 S has a single singular value, its norm (the smallest and the largest)
    assert sigma_min([[3.0, 4.0]]) == pytest.approx(5.0, rel=1e-15)
    S = np.array([[2.0, 0.0], [0.0, 0.5], [0.0, 0.0]])
    assert sigma_min(S) == pytest.approx(0.5, rel=1e-15)


@pytest.mark.parametrize("S,u,message", [
    (np.ones((1, 2)), np.ones(2), r"^S of shape \(1, 2\) is not allowed: expected \(m, 2\) with m >= 2$"),
    (np.ones((3, 2)), np.ones(3), r"^u of shape \(3,\) is not allowed: expected \(2,\)$"),
    (np.full((3, 2), np.inf), np.ones(2), r"^S and u must be finite$"),
    (np.ones((3, 2)), [np.nan, 0.0], r"^S and u must be finite$"),
])
def test_bad_input_messages(S, u, message):
    with pytest.raises(ParameterError, match=message):
        torque_map(S, u)


def test_negative_threshold_names_the_parameter():
    with pytest.raises(ParameterError) as info:
        torque_map_info(np.eye(2), [1.0, 0.0], damping_threshold=-1.0)
    assert info.value.key == "damping_threshold"
    assert str(info.value).startswith("damping_threshold = -1.0 is not allowed")


def test_singular_message_in_full():
    # the whole message (its parts are built from several literals): the numbers and the way out
    with pytest.raises(SingularConfiguration) as info:
        torque_map([[3.0, 4.0], [6.0, 8.0]], [1.0, 0.5])
    assert str(info.value) == ("S is singular (σ_min = 0 rad/m, σ_max = 11.2 rad/m): the torque map (Sᵀ)†u does "
                               "not exist; damping_threshold = 0.0 rad/m (a value > 0 allows the damped inverse)")
