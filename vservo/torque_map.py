"""The pseudo-inverse torque map of seed 001, eq. (18): ``τ_a = (Sᵀ)† u = S (SᵀS)⁻¹ u``.

``S = ∂q_a/∂X`` (m×2, m ≥ 2 actuated joints; five-bar: ``J⁻¹``, 3-RRR: eq. 33)
maps end-effector velocity to actuated joint rates, so by virtual work a joint
torque ``τ`` produces the Cartesian force ``Sᵀ τ``.  ``(Sᵀ)†`` is the m×2
Moore–Penrose inverse of ``Sᵀ`` (not ``pinv(S)``): ``Sᵀ (Sᵀ)† u = u`` to
round-off, and ``τ`` is the minimum-norm solution of ``Sᵀ τ = u``.

Near a singularity
------------------
``σ_min(S)`` (the smaller singular value of S, [rad/m]) is computed in closed
form from the 2×2 ``SᵀS``.  When it falls below ``damping_threshold`` ε
(default :data:`DEFAULT_DAMPING_THRESHOLD` = 1.0 rad/m — a unit Cartesian force
would then need ≥ 1 N·m per N, far outside any workspace used here) the map is
damped (Maciejewski & Klein's variable damping):

.. math::  τ = S (SᵀS + λ² I)⁻¹ u,\\qquad λ² = ε² (1 - (σ_{min}/ε)^2)

which is continuous at ``σ_min = ε`` and bounded (``‖τ‖ ≤ ‖u‖/(2λ)``)
as ``σ_min → 0``; then ``Sᵀτ ≠ u`` and the result is flagged ``damped``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from vsbase.errors import ParameterError
from vsbase.params import check_nonnegative

DEFAULT_DAMPING_THRESHOLD = 1.0  #: ε [rad/m] below which the inverse is damped


class TorqueMapInfo(NamedTuple):
    """Result of :func:`torque_map_info`."""

    tau: np.ndarray       #: (m,) actuator torques [N·m]
    sigma_min: float      #: smallest singular value of S [rad/m]
    damped: bool          #: True when the damped inverse was used


def _check_S_u(S, u) -> tuple[np.ndarray, np.ndarray]:
    S = np.asarray(S, dtype=float)
    u = np.asarray(u, dtype=float)
    if S.ndim != 2 or S.shape[1] != 2 or S.shape[0] < 2:
        raise ParameterError(f"S of shape {S.shape} is not allowed: expected (m, 2) with m >= 2")
    if u.shape != (2,):
        raise ParameterError(f"u of shape {u.shape} is not allowed: expected (2,)")
    if not (np.all(np.isfinite(S)) and np.all(np.isfinite(u))):
        raise ParameterError("S and u must be finite")
    return S, u


def torque_map_rows(rows, u1: float, u2: float, eps: float = DEFAULT_DAMPING_THRESHOLD):
    """Plain-float core: ``rows`` is a sequence of ``(s_i1, s_i2)``; returns ``(τ list, σ_min, damped)``.

    ``SᵀS = [[p, r], [r, c]]``; its determinant by Cauchy–Binet,
    ``det = Σ_{i<j} (s_i1 s_j2 − s_j1 s_i2)²`` (no cancellation near a
    singularity), ``σ_max² = (p+c)/2 + √(((p−c)/2)² + r²)``, ``σ_min² = det/σ_max²``;
    ``w = (SᵀS + λ²I)⁻¹ u`` by the 2×2 adjugate, ``τ_i = s_i1 w_1 + s_i2 w_2``.
    """
    p = r = c = 0.0
    det = 0.0
    n = len(rows)
    for i in range(n):
        s1, s2 = rows[i]
        p += s1 * s1
        r += s1 * s2
        c += s2 * s2
        for j in range(i + 1, n):
            t1, t2 = rows[j]
            mnr = s1 * t2 - t1 * s2
            det += mnr * mnr
    half = 0.5 * (p - c)
    smax2 = 0.5 * (p + c) + math.sqrt(half * half + r * r)
    smin = math.sqrt(det / smax2) if smax2 > 0.0 else 0.0
    damped = smin < eps
    if damped:
        lam2 = eps * eps - smin * smin
        det += lam2 * (p + c) + lam2 * lam2
        p += lam2
        c += lam2
    w1 = (c * u1 - r * u2) / det
    w2 = (p * u2 - r * u1) / det
    return [s1 * w1 + s2 * w2 for s1, s2 in rows], smin, damped


def torque_map_info(S, u, *, damping_threshold: float = DEFAULT_DAMPING_THRESHOLD) -> TorqueMapInfo:
    """Minimum-norm actuator torques for the Cartesian force ``u``, with diagnostics.

    Parameters
    ----------
    S : array_like, shape (m, 2)
        ``∂q_a/∂X`` [rad/m], m ≥ 2.
    u : array_like, shape (2,)
        Cartesian force [N].
    damping_threshold : float
        ε [rad/m] (≥ 0; 0 disables damping, a singular S then gives non-finite τ).

    Returns
    -------
    TorqueMapInfo
        ``tau`` (m,) [N·m], ``sigma_min`` [rad/m], ``damped``.
    """
    S, u = _check_S_u(S, u)
    eps = check_nonnegative("damping_threshold", damping_threshold)
    if eps == 0.0:
        A = S.T @ S
        with np.errstate(all="ignore"):
            sv = np.linalg.svd(S, compute_uv=False)
            if sv[-1] == 0.0:
                return TorqueMapInfo(np.full(S.shape[0], np.nan), 0.0, False)
            return TorqueMapInfo(S @ np.linalg.solve(A, u), float(sv[-1]), False)
    tau, smin, damped = torque_map_rows(S.tolist(), float(u[0]), float(u[1]), eps)
    return TorqueMapInfo(np.array(tau), smin, damped)


def torque_map(S, u, *, damping_threshold: float = DEFAULT_DAMPING_THRESHOLD) -> np.ndarray:
    """``τ = (Sᵀ)† u = S (SᵀS)⁻¹ u`` [N·m] (damped near a singularity); see :func:`torque_map_info`."""
    return torque_map_info(S, u, damping_threshold=damping_threshold).tau


def sigma_min(S) -> float:
    """Smallest singular value of ``S`` (m×2) [rad/m]."""
    S = np.asarray(S, dtype=float)
    return float(np.linalg.svd(S, compute_uv=False)[-1])
