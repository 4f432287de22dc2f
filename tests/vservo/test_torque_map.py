"""τ = (Sᵀ)† u: exact pseudo-inverse away from singularities, damped and reported near them."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from vsbase.errors import ParameterError
from vservo.torque_map import DEFAULT_DAMPING_THRESHOLD, sigma_min, torque_map, torque_map_info


def _full_rank(S):
    return np.linalg.svd(S, compute_uv=False)[-1] > 1.5 * DEFAULT_DAMPING_THRESHOLD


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


def test_damped_near_singularity_is_bounded_and_continuous():
    eps = DEFAULT_DAMPING_THRESHOLD
    u = np.array([1.0, -2.0])
    base = np.array([[5.0, 0.0], [0.0, 1.0], [3.0, 0.0]])
    for s in (0.5 * eps, 1e-3 * eps, 0.0):
        S = base.copy()
        S[1, 1] = s
        info = torque_map_info(S, u)
        assert info.damped
        assert info.sigma_min == pytest.approx(s, abs=1e-12)
        lam = math.sqrt(eps ** 2 - info.sigma_min ** 2)
        assert np.linalg.norm(info.tau) <= np.linalg.norm(u) / (2 * lam) + 1e-12
        assert np.all(np.isfinite(info.tau))
    # continuity across the threshold
    S1, S2 = base.copy(), base.copy()
    S1[1, 1], S2[1, 1] = eps * (1 + 1e-9), eps * (1 - 1e-9)
    assert np.allclose(torque_map(S1, u), torque_map(S2, u), rtol=1e-6)
    assert not torque_map_info(S1, u).damped and torque_map_info(S2, u).damped


@pytest.mark.parametrize("S,u", [(np.ones((1, 2)), np.ones(2)), (np.ones((3, 3)), np.ones(2)),
                                 (np.ones((3, 2)), np.ones(3)), (np.full((3, 2), np.nan), np.ones(2))])
def test_bad_shapes(S, u):
    with pytest.raises(ParameterError):
        torque_map(S, u)
