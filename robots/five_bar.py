"""The 2-RR five-bar of seed 000: kinematics, joint- and task-space dynamics.

Conventions: crank 5 (actuated θ5) pivots at A = (0, 0), crank 2
(actuated θ2) at (L1, 0); coupler 3 hangs from crank 2's tip B, coupler 4 from
crank 5's tip D; they meet at the end-effector P.  Angles are absolute from +x
[rad]; ``q = (θ2, θ5)`` in the paper's order; ``p = (x, y)`` [m].

The joint-space model is ``τ = M(θ) α + C(θ, ω) ω + g(θ)`` (eqs. 44–49); with
``S = J⁻¹`` (``ω = S v``) the task-space model is

.. math::  F = M_x a + C_x v + g_x,\\quad M_x = S^T M S,\\quad
           C_x = S^T M \\dot S + S^T C S,\\quad g_x = S^T g,

and ``F = Sᵀ τ`` is the force at P the actuators produce.
"""

from __future__ import annotations

import math

import numpy as np

from robots import five_bar_dynamics as fd
from robots.params import FiveBarParams, joint_friction_Nm
from robots.planar_geometry import floats, leg_ik, unwrap_near, wrap_into
from vsbase.errors import ParameterError

__all__ = ["FiveBar", "five_bar"]

_HOME_P_m = (0.0775, 0.350)   # centre of the seed's circle experiment


def _vec2(name, v) -> tuple[float, float]:
    return floats(name, v, 2)


class FiveBar:
    """Analytic model of the five-bar.

    Parameters
    ----------
    params : FiveBarParams, optional
        Geometry, inertia, branches; seed 000 defaults.
    """

    name = "five_bar"
    joint_names = ("θ2", "θ5")   #: the actuated joints as the paper names them (order of q)
    n_active = 2

    def __init__(self, params: FiveBarParams | None = None):
        self.params = params if params is not None else FiveBarParams()
        if not isinstance(self.params, FiveBarParams):
            raise ParameterError(f"params = {params!r} is not allowed: expected FiveBarParams")
        self._k = fd.constants(self.params)
        self._cache_q = None
        self._cache = None

    # ------------------------------------------------------------------ kinematics
    def _state(self, t2: float, t5: float):
        key = (t2, t5)
        if key != self._cache_q:
            st = fd.fk_state(self._k, t2, t5)
            self._cache = st
            self._cache_q = key
        return self._cache

    def ik(self, p, q_near=None) -> np.ndarray:
        """Inverse position kinematics in the working mode (eqs. 2–7).

        Each leg is a 2R chain; the branch is ``params.working_mode`` = the signs
        of ``sin(θ3 − θ2)`` and ``sin(θ4 − θ5)``.

        Parameters
        ----------
        p : array_like, shape (2,)
            End-effector position [m].
        q_near : array_like, shape (2,), optional
            Return the angles within π of these [rad] (continuity).  By default
            θ2 ∈ [−π, π) and θ5 ∈ [−π/2, 3π/2) (so θ5 = 180° does not wrap).

        Returns
        -------
        q : ndarray, shape (2,)
            ``(θ2, θ5)`` [rad].

        Raises
        ------
        UnreachablePoint
            ``p`` is out of reach of either leg.
        """
        px, py = _vec2("p", p)
        k = self._k
        wm = self.params.working_mode
        t2, _ = leg_ik(k[0], 0.0, k[1], k[2], px, py, wm[0], "leg 2-3 (right crank)")
        t5, _ = leg_ik(0.0, 0.0, k[4], k[3], px, py, wm[1], "leg 5-4 (left crank)")
        if q_near is None:
            t2, t5 = wrap_into(t2, -math.pi), wrap_into(t5, -0.5 * math.pi)
        else:
            r2, r5 = _vec2("q_near", q_near)
            t2, t5 = unwrap_near(t2, r2), unwrap_near(t5, r5)
        return np.array([t2, t5])

    def fk(self, q) -> np.ndarray:
        """Forward position kinematics (circle intersection, ``params.assembly_mode``).

        Parameters
        ----------
        q : array_like, shape (2,)
            ``(θ2, θ5)`` [rad].

        Returns
        -------
        p : ndarray, shape (2,)
            ``P`` [m].

        Raises
        ------
        UnreachablePoint
            The loop cannot close for these angles.
        """
        st = self._state(*_vec2("q", q))
        return np.array([st[8], st[9]])

    def passive_angles(self, q) -> np.ndarray:
        """``(θ3, θ4)`` [rad] of the couplers, absolute from +x."""
        st = self._state(*_vec2("q", q))
        return np.array([math.atan2(st[5], st[4]), math.atan2(st[7], st[6])])

    def joint_points(self, q) -> np.ndarray:
        """Joint positions ``A, C2 = (L1, 0), B, D, P`` [m], shape (5, 2)."""
        t2, t5 = _vec2("q", q)
        st = self._state(t2, t5)
        k = self._k
        return np.array([[0.0, 0.0], [k[0], 0.0], [k[0] + k[1] * st[0], k[1] * st[1]],
                         [k[4] * st[2], k[4] * st[3]], [st[8], st[9]]])

    def singularity_measures(self, q) -> dict[str, float]:
        """Serial ``sin(θ3−θ2)``, ``sin(θ4−θ5)`` and parallel ``sin(θ3−θ4)`` (0 = singular)."""
        c2, s2, c5, s5, c3, s3, c4, s4 = self._state(*_vec2("q", q))[:8]
        return {"serial_2": s3 * c2 - c3 * s2, "serial_5": s4 * c5 - c4 * s5,
                "parallel": s3 * c4 - c3 * s4}

    def inverse_jacobian(self, q) -> np.ndarray:
        """``J⁻¹`` (eq. 21): ``ω = J⁻¹ v`` [1/m]; raises SingularConfiguration (serial)."""
        st = self._state(*_vec2("q", q))
        a, b, c, d = fd.inverse_jacobian(self._k, st)
        return np.array([[a, b], [c, d]])

    def actuation_jacobian(self, q) -> np.ndarray:
        """``S = ∂q_a/∂X = J⁻¹`` (2, 2) at the active angles ``q`` [1/m]."""
        return self.inverse_jacobian(q)

    def jacobian(self, q) -> np.ndarray:
        """``J`` (eq. 29): ``v = J ω`` [m/rad]; the inverse of :meth:`inverse_jacobian`."""
        return np.linalg.inv(self.inverse_jacobian(q))

    def passive_rates(self, q, qd) -> np.ndarray:
        """``(ω3, ω4)`` [rad/s] from the active rates (eqs. 24–25, re-derived)."""
        st = self._state(*_vec2("q", q))
        w2, w5 = _vec2("qd", qd)
        a, b, c, d = fd.passive_rows(self._k, st)
        return np.array([a * w2 + b * w5, c * w2 + d * w5])

    def link_jacobians(self, q) -> np.ndarray:
        """CG Jacobians ``J_θ,i`` of links 2, 3, 4, 5 (eqs. 34, 37, 40, 43), shape (4, 3, 2).

        Row 0, 1: CG velocity x, y [m/rad]; row 2: link angular rate [1].
        """
        st = self._state(*_vec2("q", q))
        c2, s2, c5, s5 = st[:4]
        rows = fd.passive_rows(self._k, st)
        j3a, j3b, j4a, j4b = rows
        x3a, y3a, x3b, y3b, x4a, y4a, x4b, y4b = fd.coupler_cg_jacobians(self._k, st, rows)
        r2, r5 = self._k[13], self._k[16]
        return np.array([[[-r2 * s2, 0.0], [r2 * c2, 0.0], [1.0, 0.0]],
                         [[x3a, x3b], [y3a, y3b], [j3a, j3b]],
                         [[x4a, x4b], [y4a, y4b], [j4a, j4b]],
                         [[0.0, -r5 * s5], [0.0, r5 * c5], [0.0, 1.0]]])

    def inverse_acceleration(self, p, v, a, q_near=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Inverse kinematics of position, velocity and acceleration (eqs. 18, 44–45).

        .. math::  α = J^{-1} A_p + \\dot{J^{-1}} V_p,\\quad
                   (\\dot{J^{-1}} V_p)_1 = \\frac{L_2 ω_2^2 c_{32} + L_3 ω_3^2}{L_2 s_{32}},\\quad
                   (\\dot{J^{-1}} V_p)_2 = \\frac{L_5 ω_5^2 c_{45} + L_4 ω_4^2}{L_5 s_{45}}

        Parameters
        ----------
        p, v, a : array_like, shape (2,)
            Position [m], velocity [m/s], acceleration [m/s²] of P.

        Returns
        -------
        q, qd, qdd : ndarray, shape (2,)
            Active angles [rad], rates [rad/s], accelerations [rad/s²].
        """
        q = self.ik(p, q_near)
        S = self.inverse_jacobian(q)
        v = np.asarray(v, dtype=float)
        qd = S @ v
        return q, qd, S @ np.asarray(a, dtype=float) + self.Sdot(q, qd) @ v

    def Sdot(self, q, qd) -> np.ndarray:
        """``dS/dt`` (2, 2) [1/(m·s)] along the motion ``(q, qd)``.

        Row 1 of S is ``e3ᵀ/(L2 s32)``: its derivative is
        ``ω3 e3⊥ᵀ/(L2 s32) − (ω3 − ω2) c32 e3ᵀ/(L2 s32²)``; row 2 likewise with 4, 5.
        """
        st = self._state(*_vec2("q", q))
        w2, w5 = _vec2("qd", qd)
        c2, s2, c5, s5, c3, s3, c4, s4 = st[:8]
        j3a, j3b, j4a, j4b = fd.passive_rows(self._k, st)
        w3, w4 = j3a * w2 + j3b * w5, j4a * w2 + j4b * w5
        L2, L5 = self._k[1], self._k[4]
        s32, c32 = s3 * c2 - c3 * s2, c3 * c2 + s3 * s2
        s45, c45 = s4 * c5 - c4 * s5, c4 * c5 + s4 * s5
        fd.inverse_jacobian(self._k, st)   # raises at a serial singularity
        a1, b1 = w3 / (L2 * s32), (w3 - w2) * c32 / (L2 * s32 * s32)
        a2, b2 = w4 / (L5 * s45), (w4 - w5) * c45 / (L5 * s45 * s45)
        return np.array([[-s3 * a1 - c3 * b1, c3 * a1 - s3 * b1],
                         [-s4 * a2 - c4 * b2, c4 * a2 - s4 * b2]])

    # ------------------------------------------------------------------ dynamics
    def _dyn(self, q, qd=None):
        t2, t5 = _vec2("q", q)
        st = self._state(t2, t5)
        rows = fd.passive_rows(self._k, st)
        if qd is None:
            return fd.dynamics(self._k, st, rows, 0.0, 0.0, with_bias=False)
        w2, w5 = _vec2("qd", qd)
        return fd.dynamics(self._k, st, rows, w2, w5)

    def mass_matrix(self, q) -> np.ndarray:
        """``M(θ) = Σ J_iᵀ M_i J_i`` (eq. 45) [kg·m²], (2, 2), symmetric positive definite."""
        M00, M01, M11 = self._dyn(q)[:3]   # (no bias: the rates are not needed)
        return np.array([[M00, M01], [M01, M11]])

    def gravity(self, q) -> np.ndarray:
        """``g(θ) = Σ J_iᵀ m_i g`` (eqs. 47, 49): the torques that hold the robot still [N·m]."""
        return np.array(self.gravity_floats(q))

    def coriolis(self, q, qd) -> np.ndarray:
        """``C(θ, ω) ω = Σ J_iᵀ M_i (J̇_i ω)`` (eq. 46) [N·m]."""
        out = self._dyn(q, qd)
        return np.array([out[5], out[6]])

    def bias(self, q, qd) -> np.ndarray:
        """``C(θ, ω) ω + g(θ)`` [N·m], shape (2,)."""
        return np.array(self.ctc_terms(q, qd)[3:])

    def coriolis_matrix(self, q, qd) -> np.ndarray:
        """The Christoffel matrix ``C(θ, ω)`` (2, 2) [kg·m²/s], ``Ṁ − 2C`` skew.

        ``C(θ, ω) ω`` is a quadratic form ``Σ Γ_ijk ω_j ω_k`` whose symmetric
        coefficients are the Christoffel symbols; polarising it with three
        evaluations (``e1``, ``e2``, ``e1 + e2``) gives ``C_ij = Σ_k Γ_ijk ω_k``.
        """
        t2, t5 = _vec2("q", q)
        w2, w5 = _vec2("qd", qd)
        k = self._k
        A = fd.bias_vector(k, t2, t5, 1.0, 0.0)
        B = fd.bias_vector(k, t2, t5, 0.0, 1.0)
        E = fd.bias_vector(k, t2, t5, 1.0, 1.0)
        D0, D1 = 0.5 * (E[0] - A[0] - B[0]), 0.5 * (E[1] - A[1] - B[1])
        return np.array([[A[0] * w2 + D0 * w5, D0 * w2 + B[0] * w5],
                         [A[1] * w2 + D1 * w5, D1 * w2 + B[1] * w5]])

    def friction(self, qd) -> np.ndarray:
        """Active-joint friction torque ``b ω + c tanh(ω/ω_s)`` [N·m] (opposes motion when subtracted)."""
        return np.asarray(joint_friction_Nm(self.params, qd))

    def forward_dynamics(self, q, qd, tau, f_WE=None) -> np.ndarray:
        """``α = M⁻¹ (τ − τ_f(ω) + Jᵀ F − C ω − g)`` [rad/s²] with a force ``F`` [N] at P."""
        rhs = np.asarray(tau, dtype=float) - self.bias(q, qd) - self.friction(qd)
        if f_WE is not None:
            rhs = rhs + self.jacobian(q).T @ np.asarray(f_WE, dtype=float)
        return np.linalg.solve(self.mass_matrix(q), rhs)

    def energy(self, q, qd) -> float:
        """Kinetic plus potential energy ``½ωᵀMω + Σ m_i g_0 y_i`` [J] (y measured from A)."""
        w = np.asarray(qd, dtype=float)
        k = self._k
        st = self._state(*_vec2("q", q))
        c2, s2, c5, s5, c3, s3, c4, s4 = st[:8]
        L2, L5, m2, m3, m4, m5, r2, r3, r4, r5 = k[1], k[4], k[5], k[6], k[7], k[8], k[13], k[14], k[15], k[16]
        V = k[17] * (m2 * r2 * s2 + m3 * (L2 * s2 + r3 * s3) + m4 * (L5 * s5 + r4 * s4) + m5 * r5 * s5)
        return float(0.5 * w @ self.mass_matrix(q) @ w + V)

    def terms(self, q, qd) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(M, bias, S)`` in one pass (what a computed-torque controller needs each tick): the arrays
        of :meth:`ctc_terms` and :meth:`actuation_rows`."""
        M00, M01, M11, b0, b1 = self.ctc_terms(q, qd)
        (a, b), (c, d) = self.actuation_rows(q)
        return np.array([[M00, M01], [M01, M11]]), np.array([b0, b1]), np.array([[a, b], [c, d]])

    def ctc_terms(self, q, qd) -> tuple[float, float, float, float, float]:
        """``(M00, M01, M11, b0, b1)``: :meth:`mass_matrix` and :meth:`bias` (= C ω + g) as plain floats
        in one pass (the implementation behind :meth:`terms`, :meth:`mass_matrix` and :meth:`bias`)."""
        M00, M01, M11, G0, G1, C0, C1 = self._dyn(q, qd)
        return M00, M01, M11, C0 + G0, C1 + G1

    def actuation_rows(self, q) -> list[tuple[float, float]]:
        """:meth:`actuation_jacobian` as rows of plain floats ``[(S00, S01), (S10, S11)]``."""
        st = self._state(*_vec2("q", q))
        a, b, c, d = fd.inverse_jacobian(self._k, st)
        return [(a, b), (c, d)]

    def gravity_floats(self, q) -> tuple[float, float]:
        """:meth:`gravity` as two plain floats [N·m] (the implementation behind :meth:`gravity`)."""
        out = self._dyn(q)
        return out[3], out[4]

    # ------------------------------------------------------------------ task space
    def task_mass_matrix(self, p) -> np.ndarray:
        """``M_x = Sᵀ M S`` [kg] at the point ``p`` (working-mode IK)."""
        q = self.ik(p)
        S = self.inverse_jacobian(q)
        return S.T @ self.mass_matrix(q) @ S

    def task_coriolis_matrix(self, p, v) -> np.ndarray:
        """``C_x = Sᵀ M Ṡ + Sᵀ C S`` [kg/s]; ``C_x v`` is the task-space Coriolis force, ``Ṁ_x − 2C_x`` skew."""
        q = self.ik(p)
        S = self.inverse_jacobian(q)
        qd = S @ np.asarray(v, dtype=float)
        return S.T @ (self.mass_matrix(q) @ self.Sdot(q, qd) + self.coriolis_matrix(q, qd) @ S)

    def task_gravity(self, p) -> np.ndarray:
        """``g_x = Sᵀ g`` [N]: the force at P that gravity must be balanced with."""
        q = self.ik(p)
        return self.inverse_jacobian(q).T @ self.gravity(q)

    # ------------------------------------------------------------------ misc
    def home(self) -> np.ndarray:
        """A well-conditioned default configuration [rad].

        Working assembly mode: the IK of the circle experiment's centre
        (77.5, 350) mm.  Hanging mode (``assembly_mode = −1``): both cranks down,
        ``q = (−π/2, −π/2)``.
        """
        if self.params.assembly_mode == -1:
            return np.array([-0.5 * math.pi, -0.5 * math.pi])
        return self.ik(_HOME_P_m)

    def workspace_center(self) -> np.ndarray:
        """``fk(home())`` [m]: (0.0775, 0.350) m in the working mode."""
        if self.params.assembly_mode == -1:
            return self.fk(self.home())
        return np.array(_HOME_P_m)

    def workspace_map(self, x_m, y_m):
        """Reachability and conditioning of ``S`` on a grid (see :func:`robots.workspace.workspace_map`)."""
        from robots.workspace import workspace_map
        return workspace_map(self, x_m, y_m)

    def plant(self, **options):
        """The pymunk plant built from the same parameters (see :class:`robots.pymunk_five_bar.FiveBarPlant`)."""
        from robots.pymunk_five_bar import FiveBarPlant
        return FiveBarPlant(self, **options)

    def __repr__(self) -> str:
        return f"FiveBar({self.params!r})"


def five_bar(params: FiveBarParams | None = None) -> FiveBar:
    """The five-bar model (seed 000 defaults unless ``params`` is given)."""
    return FiveBar(params)
