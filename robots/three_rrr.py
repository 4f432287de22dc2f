"""The redundantly actuated 3-RRR of seed 001: kinematics and task-space dynamics.

Three arms meet at the end-effector ``X`` [m]; arm i has the active absolute angle
``q_i`` and the passive relative angle ``α_i`` [rad].  Two coordinates, three
actuators: the task-space model (eq. 10) is

.. math::  M(X) \\ddot X + C(X, \\dot X) \\dot X + N = S^T τ_a,\\qquad S = ∂q_a/∂X \\ (3×2)

with ``N = 0`` in the horizontal plane.  Joint-space quantities of the active
joints (``mass_matrix``, ``bias``) are provided through the minimum-norm map
``τ_a = (Sᵀ)† F``, ``(Sᵀ)† = S (SᵀS)⁻¹`` and ``Ẍ = S⁺ (q̈_a − Ṡ Ẋ)``; they are
rank-2 3×3 matrices (documented convenience, the task-space terms are primary).
"""

from __future__ import annotations

import math

import numpy as np

from robots import three_rrr_dynamics as td
from robots.params import ThreeRRRParams, joint_friction_Nm
from robots.planar_geometry import floats, unwrap_near, wrap_into
from vsbase.errors import ParameterError, SingularConfiguration

__all__ = ["ThreeRRR", "three_rrr"]


def _vec(name, v, n) -> tuple[float, ...]:
    return floats(name, v, n)


class ThreeRRR:
    """Analytic model of the 3-RRR.

    Parameters
    ----------
    params : ThreeRRRParams, optional
        Geometry, inertia, branches; the lab's defaults (:class:`ThreeRRRParams`).
    """

    name = "three_rrr"
    joint_names = ("q1", "q2", "q3")   #: the actuated base joints (order of q)
    n_active = 3

    def __init__(self, params: ThreeRRRParams | None = None):
        self.params = params if params is not None else ThreeRRRParams()
        if not isinstance(self.params, ThreeRRRParams):
            raise ParameterError(f"params = {params!r} is not allowed: expected ThreeRRRParams")
        self._k = td.constants(self.params)

    # ------------------------------------------------------------------ kinematics
    def ik(self, x, q_near=None) -> np.ndarray:
        """Inverse kinematics: the active angles ``q`` (3,) [rad] at ``X`` (as :meth:`FiveBar.ik`:
        the active joints only; :meth:`ik_arms` also gives the passive angles).

        Parameters
        ----------
        x : array_like, shape (2,)
            End-effector ``X`` [m].
        q_near : array_like, shape (3,), optional
            Unwrap the active angles to within π of these [rad] (default: [−π, π)).

        Raises
        ------
        UnreachablePoint
            ``X`` is more than 2L from a base.
        SingularConfiguration
            An arm is stretched or folded (``|sin α_i|`` < ``singular_tol``).
        """
        return self.ik_arms(x, q_near)[0]

    def ik_arms(self, x, q_near=None) -> tuple[np.ndarray, np.ndarray]:
        """Per-arm inverse kinematics with the branches ``params.branches`` (sign of sin α_i).

        Parameters
        ----------
        x, q_near
            As :meth:`ik`.

        Returns
        -------
        q : ndarray, shape (3,)
            Active absolute angles [rad].
        alpha : ndarray, shape (3,)
            Passive relative angles ∈ (−π, π) [rad].

        Raises
        ------
        UnreachablePoint, SingularConfiguration
            As :meth:`ik`.
        """
        xx, yy = _vec("x", x, 2)
        q = np.empty(3)
        a = np.empty(3)
        ref = None if q_near is None else _vec("q_near", q_near, 3)
        for i in range(3):
            qi, ai, _, _ = td.arm_ik(self._k, i, xx, yy)
            q[i] = wrap_into(qi, -math.pi) if ref is None else unwrap_near(qi, ref[i])
            a[i] = ai
        return q, a

    def fk(self, q_active) -> np.ndarray:
        """``X`` [m] from the active angles: arms 1–2 by circle intersection, checked against arm 3."""
        q = _vec("q_active", q_active, 3)
        return np.array(td.fk_point(self._k, q[0], q[1], q[2]))

    def passive_angles(self, q_active) -> np.ndarray:
        """Passive relative angles ``α_i`` [rad] consistent with ``q_active`` (through FK)."""
        q = _vec("q_active", q_active, 3)
        x, y = td.fk_point(self._k, q[0], q[1], q[2])
        L = self._k[0]
        out = np.empty(3)
        for i, (bx, by) in enumerate(self._k[1]):
            c, s = math.cos(q[i]), math.sin(q[i])
            rx, ry = x - bx - L * c, y - by - L * s
            out[i] = math.atan2(c * ry - s * rx, c * rx + s * ry)
        return out

    def S(self, q, alpha) -> np.ndarray:
        """``S = ∂q_a/∂X`` (eq. 33): row i = ``e(q_i + α_i)ᵀ / (L sin α_i)`` [1/m], shape (3, 2).

        Raises
        ------
        SingularConfiguration
            ``|sin α_i|`` < ``singular_tol`` for some arm.
        """
        q = _vec("q", q, 3)
        a = _vec("alpha", alpha, 3)
        L, tol = self._k[0], self._k[4]
        out = np.empty((3, 2))
        for i in range(3):
            s = math.sin(a[i])
            if abs(s) < tol:
                raise SingularConfiguration(
                    f"3-RRR arm {i + 1} is singular: sin α = {s:.3g} (q = {q[i]:.6g}, α = {a[i]:.6g} rad)")
            t = q[i] + a[i]
            out[i, 0], out[i, 1] = math.cos(t) / (L * s), math.sin(t) / (L * s)
        return out

    def actuation_jacobian(self, q_active) -> np.ndarray:
        """``S(q, α)`` (3, 2) at the active angles ``q_active``, with α from FK [1/m]."""
        q1, q2, q3 = _vec("q_active", q_active, 3)
        x, y, S = td.fk_S(self._k, q1, q2, q3)
        return np.array(S).reshape(3, 2)

    def actuation_rows(self, q_active) -> list[tuple[float, float]]:
        """:meth:`actuation_jacobian` as rows of plain floats ``[(S_i1, S_i2), ...]``."""
        q1, q2, q3 = _vec("q_active", q_active, 3)
        S = td.fk_S(self._k, q1, q2, q3)[2]
        return [(S[0], S[1]), (S[2], S[3]), (S[4], S[5])]

    def gravity_floats(self, q_active) -> tuple[float, float, float]:
        """:meth:`gravity` as plain floats [N·m] (horizontal plane: zeros; the angles are checked)."""
        _vec("q_active", q_active, 3)
        return 0.0, 0.0, 0.0

    def W(self, x) -> np.ndarray:
        """``W = ∂q/∂X`` (6, 2), rows ``(q1, q2, q3, α1, α2, α3)`` [1/m]."""
        xx, yy = _vec("x", x, 2)
        out = np.empty((6, 2))
        for i in range(3):
            out[i], out[3 + i] = td.arm_rows(self._k, i, xx, yy)[4:6]
        return out

    def Wdot(self, x, v) -> np.ndarray:
        """``Ẇ = dW/dt`` (6, 2) along ``(X, Ẋ)`` [1/(m·s)], from the closed form of the rows."""
        xx, yy = _vec("x", x, 2)
        vx, vy = _vec("v", v, 2)
        out = np.empty((6, 2))
        for i in range(3):
            out[i], out[3 + i] = td.arm_rows(self._k, i, xx, yy, vx, vy)[6:8]
        return out

    def joint_points(self, x) -> np.ndarray:
        """Bases, elbows and X [m], shape (7, 2): ``B1, B2, B3, E1, E2, E3, X``."""
        q = self.ik(x)
        L = self._k[0]
        B = np.array(self._k[1])
        E = B + L * np.column_stack([np.cos(q), np.sin(q)])
        return np.vstack([B, E, np.asarray(x, float)[None, :]])

    # ------------------------------------------------------------------ task space
    def task_mass_matrix(self, x) -> np.ndarray:
        """``M = Wᵀ M̄ W`` [kg] (2, 2) at ``X`` (eq. 10)."""
        xx, yy = _vec("x", x, 2)
        M00, M01, M11 = td.task_terms(self._k, xx, yy, 0.0, 0.0, with_c=False)[:3]
        return np.array([[M00, M01], [M01, M11]])

    def task_coriolis_matrix(self, x, v) -> np.ndarray:
        """``C = Wᵀ M̄ Ẇ + Wᵀ C̄ W`` [kg/s] (2, 2); ``Ṁ − 2C`` is skew."""
        xx, yy = _vec("x", x, 2)
        vx, vy = _vec("v", v, 2)
        out = td.task_terms(self._k, xx, yy, vx, vy)
        return np.array([[out[3], out[4]], [out[5], out[6]]])

    def task_gravity(self, x) -> np.ndarray:
        """``N = Wᵀ N̄ = 0`` [N]: the robot moves in the horizontal plane."""
        _vec("x", x, 2)
        return np.zeros(2)

    def task_forward_dynamics(self, x, v, tau, f_WE=None) -> np.ndarray:
        """``Ẍ = M⁻¹ (Sᵀ(τ − τ_f(S Ẋ)) + F − C Ẋ)`` [m/s²], ``F`` [N] a force at ``X``."""
        xx, yy = _vec("x", x, 2)
        vx, vy = _vec("v", v, 2)
        M00, M01, M11, C00, C01, C10, C11, S = td.task_terms(self._k, xx, yy, vx, vy)
        Sm = np.array(S).reshape(3, 2)
        t = np.asarray(tau, dtype=float) - self.friction(Sm @ np.array([vx, vy]))
        f = Sm.T @ t - np.array([C00 * vx + C01 * vy, C10 * vx + C11 * vy])
        if f_WE is not None:
            f = f + np.asarray(f_WE, dtype=float)
        return np.linalg.solve(np.array([[M00, M01], [M01, M11]]), f)

    def kinetic_energy(self, x, v) -> float:
        """``½ Ẋᵀ M Ẋ`` [J]."""
        v = np.array(_vec("v", v, 2))
        return float(0.5 * v @ self.task_mass_matrix(x) @ v)

    def task_terms(self, q_active, qd_active) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(M, C Ẋ + N, S)`` in TASK space [kg, N, rad/m] from the encoder readings, in one pass.

        (The five-bar's :meth:`~robots.five_bar.FiveBar.terms` are joint-space; the 3-RRR is
        redundantly actuated, so its dynamics are naturally written in task space.)

        ``X`` by FK, ``Ẋ = S⁺ q̇_a`` (least squares), then eq. (10)'s terms.
        """
        q = _vec("q_active", q_active, 3)
        w = _vec("qd_active", qd_active, 3)
        k = self._k
        x, y, S0 = td.fk_S(k, q[0], q[1], q[2])
        # Ẋ = (SᵀS)⁻¹ Sᵀ q̇
        a00 = S0[0] * S0[0] + S0[2] * S0[2] + S0[4] * S0[4]
        a01 = S0[0] * S0[1] + S0[2] * S0[3] + S0[4] * S0[5]
        a11 = S0[1] * S0[1] + S0[3] * S0[3] + S0[5] * S0[5]
        r0 = S0[0] * w[0] + S0[2] * w[1] + S0[4] * w[2]
        r1 = S0[1] * w[0] + S0[3] * w[1] + S0[5] * w[2]
        det = a00 * a11 - a01 * a01
        vx, vy = (a11 * r0 - a01 * r1) / det, (a00 * r1 - a01 * r0) / det
        M00, M01, M11, C00, C01, C10, C11, S = td.task_terms(k, x, y, vx, vy)
        return (np.array([[M00, M01], [M01, M11]]),
                np.array([C00 * vx + C01 * vy, C10 * vx + C11 * vy]), np.array(S).reshape(3, 2))

    # ------------------------------------------------------------------ joint space (active joints)
    def _joint_maps(self, q_active):
        x = self.fk(q_active)
        S = self.actuation_jacobian(q_active)
        StS = S.T @ S
        Splus = np.linalg.solve(StS, S.T)           # S⁺ (2, 3)
        return x, S, Splus

    def mass_matrix(self, q_active) -> np.ndarray:
        """``(Sᵀ)† M S⁺`` (3, 3) [kg·m²], rank 2: the minimum-norm torques per active acceleration."""
        x, S, Sp = self._joint_maps(q_active)
        return Sp.T @ self.task_mass_matrix(x) @ Sp

    def bias(self, q_active, qd_active) -> np.ndarray:
        """``(Sᵀ)† (C Ẋ − M S⁺ Ṡ Ẋ + N)`` (3,) [N·m] with ``Ẋ = S⁺ q̇_a``."""
        x, S, Sp = self._joint_maps(q_active)
        v = Sp @ np.array(_vec("qd_active", qd_active, 3))
        Sdot = self.Wdot(x, v)[:3]
        M = self.task_mass_matrix(x)
        f = self.task_coriolis_matrix(x, v) @ v - M @ (Sp @ (Sdot @ v))
        return Sp.T @ f

    def gravity(self, q_active) -> np.ndarray:
        """Zeros (3,) [N·m]: horizontal plane."""
        return np.array(self.gravity_floats(q_active))

    def friction(self, qd_active) -> np.ndarray:
        """Active-joint friction torque ``b ω + c tanh(ω/ω_s)`` [N·m]."""
        return np.asarray(joint_friction_Nm(self.params, qd_active))

    # ------------------------------------------------------------------ misc
    def workspace_center(self) -> np.ndarray:
        """Centre of the base triangle [m]."""
        return np.array(self.params.center_W_m)

    def home(self) -> np.ndarray:
        """Active angles at the workspace centre [rad]."""
        return self.ik(self.workspace_center())

    def workspace_map(self, x_m, y_m):
        """Reachability and conditioning of ``S`` on a grid (see :func:`robots.workspace.workspace_map`)."""
        from robots.workspace import workspace_map
        return workspace_map(self, x_m, y_m)

    def plant(self, **options):
        """The pymunk plant built from the same parameters (see :class:`robots.pymunk_three_rrr.ThreeRRRPlant`)."""
        from robots.pymunk_three_rrr import ThreeRRRPlant
        return ThreeRRRPlant(self, **options)

    def __repr__(self) -> str:
        return f"ThreeRRR({self.params!r})"


def three_rrr(params: ThreeRRRParams | None = None) -> ThreeRRR:
    """The 3-RRR model (:class:`ThreeRRRParams` defaults unless ``params`` is given)."""
    return ThreeRRR(params)
