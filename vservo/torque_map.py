"""The pseudo-inverse torque map of IBVS-PID, eq. (18): ``τ_a = (Sᵀ)† u = S (SᵀS)⁻¹ u``.

``S = ∂q_a/∂X`` (m×2, m ≥ 2 actuated joints; five-bar: ``J⁻¹``, 3-RRR: eq. 33)
maps end-effector velocity to actuated joint rates [rad/m], so by virtual work a
joint torque ``τ`` [N·m] produces the Cartesian force ``Sᵀ τ`` [N].  ``(Sᵀ)†`` is
the m×2 Moore–Penrose inverse of ``Sᵀ`` (not ``pinv(S)``): ``Sᵀ (Sᵀ)† u = u`` to
round-off, and ``τ`` is the minimum-norm solution of ``Sᵀ τ = u`` — what
``numpy.linalg.lstsq(S.T, u)`` returns.

Exact by default
----------------
For every full-rank S the map is ``S (SᵀS)⁻¹ u``, with no switch to an
approximation at any condition number.  It solves the 2×2 normal equations in
closed form, so its round-off grows as cond(S)²: within 1e-8 N·m of
``numpy.linalg.lstsq`` up to cond(S) = 1e4 (the experiments refuse paths beyond
cond(S) = 1e3).  S is *singular* when ``σ_min ≤ m·ε_mach·σ_max`` (numpy's
``matrix_rank`` tolerance, ``ε_mach`` = 2.2e-16) or S = 0; then, without
damping, :class:`vsbase.errors.SingularConfiguration` is raised (never NaNs).

Damping, only when asked for
----------------------------
``damping_threshold`` ε [rad/m] (default :data:`DEFAULT_DAMPING_THRESHOLD` = 0:
no damping) is in the units of S.  When ``σ_min(S) < ε`` the map is damped
(Maciejewski & Klein's variable damping):

.. math::  τ = S (SᵀS + λ² I)⁻¹ u,\\qquad λ² = ε² - σ_{min}^2

which is continuous at ``σ_min = ε`` and bounded (``‖τ‖ ≤ ‖u‖/(2λ)``)
as ``σ_min → 0`` (also for a singular S); then ``Sᵀτ ≠ u`` and the result is
flagged ``damped``.  A sensible ε is a small fraction of the σ_min the robot
has in its workspace (the 3-RRR of the square experiment: σ_min ≥ 8 rad/m).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from vsbase.errors import ParameterError, SingularConfiguration
from vsbase.params import check_nonnegative

__all__ = ["DEFAULT_DAMPING_THRESHOLD", "TorqueMapInfo", "sigma_min", "torque_map", "torque_map_info",
           "torque_map_rows"]

DEFAULT_DAMPING_THRESHOLD = 0.0  #: ε [rad/m] below which the inverse is damped (0: never, the exact map)
_EPS = 2.220446049250313e-16     #: machine epsilon of float64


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


def torque_map_rows(rows, u1: float, u2: float, damping_threshold: float = DEFAULT_DAMPING_THRESHOLD):
    """The implementation, on plain floats: ``rows`` = sequence of ``(s_i1, s_i2)`` [rad/m], ``u`` [N].

    Returns ``(τ list [N·m], σ_min [rad/m], damped)``.  ``SᵀS = [[p, r], [r, c]]``; its
    determinant by Cauchy–Binet, ``det = Σ_{i<j} (s_i1 s_j2 − s_j1 s_i2)²`` (no
    cancellation near a singularity), ``σ_max² = (p+c)/2 + √(((p−c)/2)² + r²)``,
    ``σ_min² = det/σ_max²``; ``w = (SᵀS + λ²I)⁻¹ u`` by the 2×2 adjugate,
    ``τ_i = s_i1 w_1 + s_i2 w_2``.  ``damping_threshold`` ε [rad/m] is not validated
    here (the callers do); a singular S with ``σ_min ≥ ε`` raises
    :class:`~vsbase.errors.SingularConfiguration`.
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
    damped = smin < damping_threshold
    if damped:
        lam2 = damping_threshold * damping_threshold - smin * smin
        det += lam2 * (p + c) + lam2 * lam2
        p += lam2
        c += lam2
    elif smin <= (n if n > 2 else 2) * _EPS * math.sqrt(smax2):
        raise SingularConfiguration(
            f"S is singular (σ_min = {smin:.3g} rad/m, σ_max = {math.sqrt(smax2):.3g} rad/m): the torque map "
            f"(Sᵀ)†u does not exist; damping_threshold = {damping_threshold!r} rad/m (a value > 0 allows the "
            "damped inverse)")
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
        ε [rad/m], ≥ 0: damp when ``σ_min(S) < ε`` (0, the default: the exact map).

    Returns
    -------
    TorqueMapInfo
        ``tau`` (m,) [N·m], ``sigma_min`` [rad/m], ``damped``.

    Raises
    ------
    SingularConfiguration
        S is singular (see the module docstring) and not damped.
    """
    S, u = _check_S_u(S, u)
    eps = check_nonnegative("damping_threshold", damping_threshold)
    tau, smin, damped = torque_map_rows(S.tolist(), float(u[0]), float(u[1]), eps)
    return TorqueMapInfo(np.array(tau), smin, damped)


def torque_map(S, u, *, damping_threshold: float = DEFAULT_DAMPING_THRESHOLD) -> np.ndarray:
    """``τ = (Sᵀ)† u = S (SᵀS)⁻¹ u`` [N·m] (damped only when asked for); see :func:`torque_map_info`."""
    return torque_map_info(S, u, damping_threshold=damping_threshold).tau


def sigma_min(S) -> float:
    """Smallest singular value of ``S`` (m×2) [rad/m]."""
    S = np.asarray(S, dtype=float)
    return float(np.linalg.svd(S, compute_uv=False)[-1])
