"""Closed-form kinematics and virtual-work dynamics of the five-bar on plain floats.

Everything here is written on Python floats with the :mod:`math` module so one
evaluation of ``M``, the bias and ``S`` costs a few microseconds; the model
class :class:`robots.five_bar.FiveBar` wraps it in numpy arrays.

Notation (seed 000, derived again because the PDF text is garbled): crank tips
``B = (L1 + L2 c2, L2 s2)`` and ``D = (L5 c5, L5 s5)``;
``P = B + L3 e3 = D + L4 e4`` with ``e_i = (cos θ_i, sin θ_i)`` and
``s_ij = sin(θ_i − θ_j)``.  Differentiating the loop and eliminating one passive
rate at a time gives

.. math::
    ω_3 = \\frac{L_5 s_{45} ω_5 - L_2 s_{42} ω_2}{L_3 s_{43}}, \\qquad
    ω_4 = \\frac{L_2 s_{32} ω_2 - L_5 s_{35} ω_5}{L_4 s_{34}}

(the seed's eqs. 24–25 lost their subscripts) and the inverse Jacobian of eq. (21)

.. math::  J^{-1} = \\begin{bmatrix} c_3/(L_2 s_{32}) & s_3/(L_2 s_{32}) \\\\
                                     c_4/(L_5 s_{45}) & s_4/(L_5 s_{45}) \\end{bmatrix}.

Dynamics by virtual work (eqs. 45–49): ``M = Σ J_iᵀ M_i J_i`` over links 2–5 with
``M_i = diag(m_i, m_i, I_i)``, ``C(θ, ω) ω = Σ J_iᵀ M_i (J̇_i ω)`` where
``J̇_i ω`` is link i's CG and angular acceleration at zero actuated
acceleration, and ``g = Σ m_i g_0 ∂y_i/∂θ`` (the torque that holds the robot).
"""

from __future__ import annotations

import math

from vsbase.errors import SingularConfiguration, UnreachablePoint

__all__ = ["constants", "fk_state", "inverse_jacobian", "passive_rows", "dynamics", "bias_vector"]


def constants(p) -> tuple:
    """The float constants used by the closed forms, from a :class:`FiveBarParams`."""
    return (p.L1_m, p.L2_m, p.L3_m, p.L4_m, p.L5_m,
            p.m2_kg, p.m3_kg, p.m4_kg, p.m5_kg,
            p.I2_kgm2, p.I3_kgm2, p.I4_kgm2, p.I5_kgm2,
            p.r2_cg_m, p.r3_cg_m, p.r4_cg_m, p.r5_cg_m,
            p.gravity_m_s2, p.rotor_inertia_joint_kgm2, float(p.assembly_mode), p.singular_tol)


def fk_state(k: tuple, t2: float, t5: float) -> tuple:
    """Forward position kinematics by circle intersection.

    ``P`` is the intersection of the circles of radius L3 about ``B`` and L4 about
    ``D`` on the side fixed by the assembly mode ``σ_a = sign sin(θ3 − θ4)``:
    with ``d = |D − B|``, ``u = (D − B)/d``, ``n = u`` turned +90°,
    ``a = (L3² − L4² + d²)/(2d)``, ``h = √(L3² − a²)``: ``P = B + a u − σ_a h n``
    (then ``sin(θ3 − θ4) = σ_a h d/(L3 L4)``).

    Returns
    -------
    tuple of floats
        ``(c2, s2, c5, s5, c3, s3, c4, s4, Px, Py)``.

    Raises
    ------
    UnreachablePoint
        The crank tips are too far apart (or too close) for the couplers to close.
    """
    L1, L2, L3, L4, L5 = k[0], k[1], k[2], k[3], k[4]
    c2, s2, c5, s5 = math.cos(t2), math.sin(t2), math.cos(t5), math.sin(t5)
    Bx, By = L1 + L2 * c2, L2 * s2
    Dx, Dy = L5 * c5, L5 * s5
    vx, vy = Dx - Bx, Dy - By
    d2 = vx * vx + vy * vy
    d = math.sqrt(d2)
    a = (L3 * L3 - L4 * L4 + d2) / (2.0 * d) if d > 0.0 else math.inf
    h2 = L3 * L3 - a * a
    if not h2 >= 0.0:
        raise UnreachablePoint(
            f"active angles q = ({t2:.6g}, {t5:.6g}) rad cannot close the loop: the crank tips are {d:.6g} m "
            f"apart, the couplers span [{abs(L3 - L4):.6g}, {L3 + L4:.6g}] m")
    h = -k[19] * math.sqrt(h2)
    ux, uy = vx / d, vy / d
    Px = Bx + a * ux - h * uy
    Py = By + a * uy + h * ux
    c3, s3 = (Px - Bx) / L3, (Py - By) / L3
    c4, s4 = (Px - Dx) / L4, (Py - Dy) / L4
    return c2, s2, c5, s5, c3, s3, c4, s4, Px, Py


def inverse_jacobian(k: tuple, st: tuple) -> tuple[float, float, float, float]:
    """``S = J⁻¹`` (eq. 21) as ``(S00, S01, S10, S11)``; raises at a serial singularity."""
    c2, s2, c5, s5, c3, s3, c4, s4 = st[:8]
    s32 = s3 * c2 - c3 * s2
    s45 = s4 * c5 - c4 * s5
    tol = k[20]
    if abs(s32) < tol or abs(s45) < tol:
        raise SingularConfiguration(
            f"five-bar at P = ({st[8]:.6g}, {st[9]:.6g}) m is serially singular: sin(θ3−θ2) = {s32:.3g}, "
            f"sin(θ4−θ5) = {s45:.3g} (a crank and its coupler are aligned, J⁻¹ is unbounded)")
    a = 1.0 / (k[1] * s32)
    b = 1.0 / (k[4] * s45)
    return c3 * a, s3 * a, c4 * b, s4 * b


def passive_rows(k: tuple, st: tuple) -> tuple[float, float, float, float]:
    """Rows of ``ω3 = j3·ω`` and ``ω4 = j4·ω``: ``(j3a, j3b, j4a, j4b)``; raises at a parallel singularity."""
    c2, s2, c5, s5, c3, s3, c4, s4 = st[:8]
    L2, L3, L4, L5 = k[1], k[2], k[3], k[4]
    s43 = s4 * c3 - c4 * s3
    if abs(s43) < k[20]:
        raise SingularConfiguration(
            f"five-bar at P = ({st[8]:.6g}, {st[9]:.6g}) m is in a parallel singularity: "
            f"sin(θ3−θ4) = {-s43:.3g} (the couplers are aligned)")
    s42 = s4 * c2 - c4 * s2
    s45 = s4 * c5 - c4 * s5
    s32 = s3 * c2 - c3 * s2
    s35 = s3 * c5 - c3 * s5
    i3 = 1.0 / (L3 * s43)
    i4 = -1.0 / (L4 * s43)
    return -L2 * s42 * i3, L5 * s45 * i3, L2 * s32 * i4, -L5 * s35 * i4


def coupler_cg_jacobians(k: tuple, st: tuple, rows: tuple) -> tuple:
    """Columns a (ω2) and b (ω5) of the couplers' CG velocity Jacobians (eqs. 37, 40) [m/rad]:
    ``(x3a, y3a, x3b, y3b, x4a, y4a, x4b, y4b)``; ``rows`` from :func:`passive_rows`."""
    L2, L5, r3, r4 = k[1], k[4], k[14], k[15]
    c2, s2, c5, s5, c3, s3, c4, s4 = st[:8]
    j3a, j3b, j4a, j4b = rows
    return (-L2 * s2 - r3 * s3 * j3a, L2 * c2 + r3 * c3 * j3a, -r3 * s3 * j3b, r3 * c3 * j3b,
            -r4 * s4 * j4a, r4 * c4 * j4a, -L5 * s5 - r4 * s4 * j4b, L5 * c5 + r4 * c4 * j4b)


def dynamics(k: tuple, st: tuple, rows: tuple, w2: float, w5: float, with_bias: bool = True) -> tuple:
    """``M`` (3 entries), ``g`` and ``C(θ, ω) ω`` on floats.

    Returns
    -------
    tuple
        ``(M00, M01, M11, g0, g1, c0, c1)`` [kg·m², N·m]; ``c0 = c1 = 0`` when
        ``with_bias`` is False.
    """
    (L1, L2, L3, L4, L5, m2, m3, m4, m5, I2, I3, I4, I5, r2, r3, r4, r5, g0, Jr, _, _) = k
    c2, s2, c5, s5, c3, s3, c4, s4 = st[:8]
    j3a, j3b, j4a, j4b = rows
    x3a, y3a, x3b, y3b, x4a, y4a, x4b, y4b = coupler_cg_jacobians(k, st, rows)
    M00 = m2 * r2 * r2 + I2 + Jr + m3 * (x3a * x3a + y3a * y3a) + I3 * j3a * j3a \
        + m4 * (x4a * x4a + y4a * y4a) + I4 * j4a * j4a
    M01 = m3 * (x3a * x3b + y3a * y3b) + I3 * j3a * j3b + m4 * (x4a * x4b + y4a * y4b) + I4 * j4a * j4b
    M11 = m5 * r5 * r5 + I5 + Jr + m3 * (x3b * x3b + y3b * y3b) + I3 * j3b * j3b \
        + m4 * (x4b * x4b + y4b * y4b) + I4 * j4b * j4b
    G0 = g0 * (m2 * r2 * c2 + m3 * y3a + m4 * y4a)
    G1 = g0 * (m5 * r5 * c5 + m3 * y3b + m4 * y4b)
    if not with_bias:
        return M00, M01, M11, G0, G1, 0.0, 0.0
    w3 = j3a * w2 + j3b * w5
    w4 = j4a * w2 + j4b * w5
    # crank-tip accelerations at zero actuated acceleration
    aBx, aBy = -L2 * w2 * w2 * c2, -L2 * w2 * w2 * s2
    aDx, aDy = -L5 * w5 * w5 * c5, -L5 * w5 * w5 * s5
    # loop closure: L3 α3 e3⊥ − L4 α4 e4⊥ = R
    Rx = aDx - L4 * w4 * w4 * c4 - aBx + L3 * w3 * w3 * c3
    Ry = aDy - L4 * w4 * w4 * s4 - aBy + L3 * w3 * w3 * s3
    s43 = s4 * c3 - c4 * s3
    al3 = (Rx * c4 + Ry * s4) / (L3 * s43)
    al4 = (Rx * c3 + Ry * s3) / (L4 * s43)
    # CG accelerations of the couplers (cranks contribute nothing: J_vᵀ a ⊥)
    a3x = aBx - r3 * al3 * s3 - r3 * w3 * w3 * c3
    a3y = aBy + r3 * al3 * c3 - r3 * w3 * w3 * s3
    a4x = aDx - r4 * al4 * s4 - r4 * w4 * w4 * c4
    a4y = aDy + r4 * al4 * c4 - r4 * w4 * w4 * s4
    C0 = m3 * (x3a * a3x + y3a * a3y) + I3 * j3a * al3 + m4 * (x4a * a4x + y4a * a4y) + I4 * j4a * al4
    C1 = m3 * (x3b * a3x + y3b * a3y) + I3 * j3b * al3 + m4 * (x4b * a4x + y4b * a4y) + I4 * j4b * al4
    return M00, M01, M11, G0, G1, C0, C1


def bias_vector(k: tuple, t2: float, t5: float, w2: float, w5: float) -> tuple[float, float]:
    """``C(θ, ω) ω`` alone (no gravity) [N·m]."""
    st = fk_state(k, t2, t5)
    rows = passive_rows(k, st)
    out = dynamics(k, st, rows, w2, w5)
    return out[5], out[6]
