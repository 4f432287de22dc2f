"""Closed forms of the 3-RRR on plain floats: per-arm IK, FK, ``S``, ``W``, ``Ẇ`` and the
equivalent open-chain dynamics (seed 001 eqs. 1–10).

Arm i (base ``B_i``, active absolute angle ``q_i``, passive relative angle ``α_i``,
both links ``L``): ``X = B_i + L e(q_i) + L e(q_i + α_i)``.  Differentiating and
projecting on ``e(q_i + α_i)`` and ``e(q_i)`` gives the rows of ``W = ∂q/∂X``

.. math::  \\frac{∂q_i}{∂X} = \\frac{e(q_i+α_i)^T}{L \\sin α_i}, \\qquad
           \\frac{∂α_i}{∂X} = -\\frac{(e(q_i) + e(q_i+α_i))^T}{L \\sin α_i}

(the first is eq. 33's row of ``S``, sign confirmed by finite differences in the
tests).  Each arm is a 2R open chain with (eq. 1)

.. math::  \\bar M_i = \\begin{bmatrix} l + 2b\\cos α & g + b\\cos α \\\\ g + b\\cos α & g \\end{bmatrix},\\quad
           \\bar C_i = \\begin{bmatrix} -b\\dotα\\sin α & -b(\\dot q + \\dotα)\\sin α \\\\
                                        b\\dot q\\sin α & 0 \\end{bmatrix}

(the standard Christoffel form; the seed's C̄ is garbled) and the task-space model
is ``M = Σ W_iᵀ M̄_i W_i``, ``C = Σ W_iᵀ M̄_i Ẇ_i + W_iᵀ C̄_i W_i`` (eq. 10).
"""

from __future__ import annotations

import math

from numba import njit

from vsbase.errors import SingularConfiguration, UnreachablePoint

__all__ = ["constants", "arm_ik", "arm_rows", "task_terms", "fk_point", "fk_S"]


def constants(p) -> tuple:
    """``(L, (B_ix, B_iy)×3, branches, (l, b, g), singular_tol, fk_tol)`` from :class:`ThreeRRRParams`."""
    return (p.L_m, p.bases_W_m, p.branches, p.arm_constants, p.singular_tol, p.fk_consistency_tol_m)


def arm_ik(k: tuple, i: int, x: float, y: float) -> tuple[float, float, float, float]:
    """IK of arm i: ``(q_i, α_i, cos α_i, sin α_i)``.

    ``ρ = |X − B_i|``, ``cos α = (ρ² − 2L²)/(2L²)``, ``sin α = s_i √(1 − cos²α)``,
    ``q_i = atan2(X − B_i) − α/2`` (equal links).
    """
    L = k[0]
    bx, by = k[1][i]
    rx, ry = x - bx, y - by
    rho2 = rx * rx + ry * ry
    ca = (rho2 - 2.0 * L * L) / (2.0 * L * L)
    if not (-1.0 <= ca <= 1.0):
        raise UnreachablePoint(
            f"point X = ({x:.6g}, {y:.6g}) m is unreachable: it is {math.sqrt(rho2):.6g} m from the base of "
            f"arm {i + 1}, beyond its reach 2L = {2 * L:.6g} m")
    sa = k[2][i] * math.sqrt(1.0 - ca * ca)
    if abs(sa) < k[4]:
        raise SingularConfiguration(
            f"3-RRR at X = ({x:.6g}, {y:.6g}) m: arm {i + 1} is singular (sin α = {sa:.3g}, its links are aligned)")
    a = math.atan2(sa, ca)
    return math.atan2(ry, rx) - 0.5 * a, a, ca, sa


def arm_rows(k: tuple, i: int, x: float, y: float, vx: float = 0.0, vy: float = 0.0) -> tuple:
    """Arm i's rows of ``W`` and ``Ẇ`` at ``X`` moving at ``v``.

    Returns ``(ca, sa, qd, ad, wq, wa, dq, da)``: ``cos α_i, sin α_i``, the arm's
    rates ``q̇_i, α̇_i`` [rad/s], the rows ``wq = ∂q_i/∂X``, ``wa = ∂α_i/∂X``
    [1/m] (module docstring) and their time derivatives ``dq, da`` [1/(m·s)]:

    .. math::  \\dot w_q = \\frac{(q̇+α̇)\\, e^\\perp(q+α)}{L \\sin α} - w_q \\frac{α̇ \\cos α}{\\sin α},\\qquad
               \\dot w_α = -\\frac{q̇\\, e^\\perp(q) + (q̇+α̇)\\, e^\\perp(q+α)}{L \\sin α}
                 - w_α \\frac{α̇ \\cos α}{\\sin α}

    with ``e^⊥(φ) = (−sin φ, cos φ)``.
    """
    L = k[0]
    q, a, ca, sa = arm_ik(k, i, x, y)
    cq, sq = math.cos(q), math.sin(q)
    cqa, sqa = math.cos(q + a), math.sin(q + a)
    inv = 1.0 / (L * sa)
    wq0, wq1 = cqa * inv, sqa * inv
    wa0, wa1 = -(cq + cqa) * inv, -(sq + sqa) * inv
    qd = wq0 * vx + wq1 * vy
    ad = wa0 * vx + wa1 * vy
    qad = qd + ad
    f = ca * ad * inv / sa
    dq = (-qad * sqa * inv - cqa * f, qad * cqa * inv - sqa * f)
    da = ((qd * sq + qad * sqa) * inv + (cq + cqa) * f, -(qd * cq + qad * cqa) * inv + (sq + sqa) * f)
    return ca, sa, qd, ad, (wq0, wq1), (wa0, wa1), dq, da


def task_terms(k: tuple, x: float, y: float, vx: float, vy: float, with_c: bool = True) -> tuple:
    """``M`` (3 entries), ``C`` (4 entries, row-major) and ``S`` (6 entries) at ``X`` moving at ``v``.

    Returns
    -------
    tuple
        ``(M00, M01, M11, C00, C01, C10, C11, S)`` with ``S`` a flat tuple of the
        three rows ``(S_i0, S_i1)``; ``C = 0`` when ``with_c`` is False.
    """
    l, b, g = k[3]
    M00 = M01 = M11 = 0.0
    C00 = C01 = C10 = C11 = 0.0
    S = []
    for i in range(3):
        ca, sa, qd, ad, (wq0, wq1), (wa0, wa1), (dq0, dq1), (da0, da1) = arm_rows(k, i, x, y, vx, vy)
        S.append(wq0)
        S.append(wq1)
        m00, m01, m11 = l + 2.0 * b * ca, g + b * ca, g
        # M̄ W  (2x2: rows q, α)
        A00, A01 = m00 * wq0 + m01 * wa0, m00 * wq1 + m01 * wa1
        A10, A11 = m01 * wq0 + m11 * wa0, m01 * wq1 + m11 * wa1
        M00 += wq0 * A00 + wa0 * A10
        M01 += wq0 * A01 + wa0 * A11
        M11 += wq1 * A01 + wa1 * A11
        if not with_c:
            continue
        qad = qd + ad
        # C̄ W
        h = b * sa
        c00, c01, c10 = -h * ad, -h * qad, h * qd
        # total per arm: Wᵀ (M̄ Ẇ + C̄ W)
        T00 = m00 * dq0 + m01 * da0 + c00 * wq0 + c01 * wa0
        T01 = m00 * dq1 + m01 * da1 + c00 * wq1 + c01 * wa1
        T10 = m01 * dq0 + m11 * da0 + c10 * wq0
        T11 = m01 * dq1 + m11 * da1 + c10 * wq1
        C00 += wq0 * T00 + wa0 * T10
        C01 += wq0 * T01 + wa0 * T11
        C10 += wq1 * T00 + wa1 * T10
        C11 += wq1 * T01 + wa1 * T11
    return M00, M01, M11, C00, C01, C10, C11, S


@njit(cache=True)
def _fk(L, b1x, b1y, b2x, b2y, b3x, b3y, singular_tol, fk_tol, q1, q2, q3):  # pragma: no cover - compiled
    """FK and the rows of ``S`` (compiled): ``(status, x, y, S (6), detail, arm)``.

    ``status``: 0 ok; 1 the elbows of arms 1, 2 are more than 2L apart (``detail``
    = their distance); 2 arm 3 disagrees (``detail`` = its residual); 3 arm
    ``arm`` is singular (``detail`` = its sin α; ``x, y`` are valid).
    """
    e1x, e1y = b1x + L * math.cos(q1), b1y + L * math.sin(q1)
    e2x, e2y = b2x + L * math.cos(q2), b2y + L * math.sin(q2)
    e3x, e3y = b3x + L * math.cos(q3), b3y + L * math.sin(q3)
    dx, dy = e2x - e1x, e2y - e1y
    d2 = dx * dx + dy * dy
    h2 = L * L - 0.25 * d2
    z = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    if not h2 >= 0.0 or d2 == 0.0:
        return 1, math.nan, math.nan, z, math.sqrt(d2), 0
    t = math.sqrt(h2 / d2)
    mx, my = 0.5 * (e1x + e2x), 0.5 * (e1y + e2y)
    # of the two intersections, the one whose distance to E_3 is closest to L
    xa, ya = mx - t * dy, my + t * dx
    xb, yb = mx + t * dy, my - t * dx
    ra = abs(math.sqrt((xa - e3x) ** 2 + (ya - e3y) ** 2) - L)
    rb = abs(math.sqrt((xb - e3x) ** 2 + (yb - e3y) ** 2) - L)
    res, x, y = (ra, xa, ya) if ra <= rb else (rb, xb, yb)
    if res > fk_tol:
        return 2, math.nan, math.nan, z, res, 0
    out = [0.0] * 6
    for i in range(3):
        q = q1 if i == 0 else (q2 if i == 1 else q3)
        bx = b1x if i == 0 else (b2x if i == 1 else b3x)
        by = b1y if i == 0 else (b2y if i == 1 else b3y)
        c, s = math.cos(q), math.sin(q)
        rx, ry = x - bx - L * c, y - by - L * s
        n = math.sqrt(rx * rx + ry * ry)
        ux, uy = rx / n, ry / n
        sa = c * uy - s * ux
        if abs(sa) < singular_tol:
            return 3, x, y, z, sa, i
        inv = 1.0 / (L * sa)
        out[2 * i] = ux * inv
        out[2 * i + 1] = uy * inv
    return 0, x, y, (out[0], out[1], out[2], out[3], out[4], out[5]), 0.0, 0


def _fk_checked(k: tuple, q1: float, q2: float, q3: float, rows: bool) -> tuple:
    L = k[0]
    (b1x, b1y), (b2x, b2y), (b3x, b3y) = k[1]
    status, x, y, S, detail, arm = _fk(L, b1x, b1y, b2x, b2y, b3x, b3y, k[4], k[5], q1, q2, q3)
    if status == 1:
        raise UnreachablePoint(
            f"active angles q = ({q1:.6g}, {q2:.6g}, {q3:.6g}) rad cannot close: the elbows of arms 1 and 2 are "
            f"{detail:.6g} m apart (> 2L = {2 * L:.6g} m)")
    if status == 2:
        raise UnreachablePoint(
            f"active angles q = ({q1:.6g}, {q2:.6g}, {q3:.6g}) rad are inconsistent: arm 3's elbow is "
            f"{detail:.3g} m off the distance L from the point arms 1-2 give (tolerance {k[5]:g} m)")
    if status == 3 and rows:
        raise SingularConfiguration(
            f"3-RRR at X = ({x:.6g}, {y:.6g}) m: arm {arm + 1} is singular (sin α = {detail:.3g})")
    return x, y, S


def fk_point(k: tuple, q1: float, q2: float, q3: float) -> tuple[float, float]:
    """FK from arms 1 and 2, checked against arm 3.

    The elbows ``E_i = B_i + L e(q_i)`` are known; ``X`` is on the circles of
    radius L about ``E_1`` and ``E_2``; of the two intersections the one whose
    distance to ``E_3`` is closest to L is kept, and that residual must be below
    ``fk_consistency_tol_m``.

    Raises
    ------
    UnreachablePoint
        The elbows of arms 1, 2 are more than 2L apart, or arm 3 disagrees.
    """
    x, y, _ = _fk_checked(k, q1, q2, q3, False)
    return x, y


def fk_S(k: tuple, q1: float, q2: float, q3: float) -> tuple[float, float, tuple]:
    """``X`` by :func:`fk_point` and the flat rows of ``S(q, α)`` with each α from ``X`` and ``q_i``.

    ``sin α_i = e(q_i) × (X − E_i)/L`` and ``e(q_i + α_i) = (X − E_i)/L`` (for arm 3,
    normalised by its actual length, which FK checked to be L within tolerance).
    Both run compiled (one call: ≈ 0.5 µs, against ≈ 3 µs in Python).

    Raises
    ------
    UnreachablePoint
        As :func:`fk_point`.
    SingularConfiguration
        An arm's links are aligned (``|sin α_i| < singular_tol``).
    """
    return _fk_checked(k, q1, q2, q3, True)
