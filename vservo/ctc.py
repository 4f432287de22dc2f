"""Computed-torque control of seed 000 (Yime, Roldán, Villa, eqs. 50–54) and a joint PID.

.. math::

    \\tau = M(\\theta)\\,\\big(\\alpha_d + K_p(\\theta_d - \\theta) + K_v(\\omega_d - \\omega)
            + K_i \\textstyle\\int(\\theta_d - \\theta)\\,dt\\big) + C(\\theta,\\omega)\\,\\omega + g(\\theta)

``M`` from ``model.mass_matrix(q)`` [kg·m²], ``C ω + g`` from ``model.bias(q, qd)``
[N·m].  With an exact model the error obeys ``ë + K_v ė + K_p e (+ K_i ∫e) = 0``.

Desired joint motion (:class:`DesiredJointMotion`)
------------------------------------------------
From a Cartesian trajectory ``(p, ṗ, p̈)(t)`` [m, m/s, m/s²]:
``θ_d = ik(p)``; ``ω_d = J⁻¹ ṗ``; ``α_d = J⁻¹ p̈ + (d/dt J⁻¹) ṗ`` (seed 000 eq. 44).
If the model has the closed form it is used: ``inverse_acceleration(p, v, a) →
(q, qd, qdd)`` (:class:`robots.five_bar.FiveBar`, eqs. 18, 44–45).  Otherwise ``J⁻¹ =
model.actuation_jacobian(q)`` and ``(d/dt J⁻¹) ṗ`` is the central difference of
``J⁻¹(ik(p ± δ ṗ))`` along the path (δ = 1e-5 s of motion: truncation
O(δ²) ≈ 1e-10 relative, round-off ≈ 1e-11/δ), i.e. the exact directional
derivative of the path map, not a difference of the sampled trajectory.  The
samples are cached on the control grid (``k = round(t/dt)``, modulo the period
for a periodic path), so the hot path is a table look-up.

One implementation each: :meth:`DesiredJointMotion.at_lists` (plain floats, one
table) with :meth:`DesiredJointMotion.at` its numpy wrapper, and
:meth:`ComputedTorque.step` on plain floats for any number of joints, taking
``M``, ``C ω + g`` from the model's ``ctc_terms`` (two joints, plain floats) when
it has one, else from ``mass_matrix``/``bias``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vsbase.errors import ParameterError
from vsbase.params import check_nonnegative, check_positive

__all__ = [
    "FD_STEP_S", "PRECOMPUTE_MAX", "CTCGains", "SIMULATION_GAINS", "EXPERIMENTAL_GAINS", "JointPIDGains",
    "joint_motion", "DesiredJointMotion", "ComputedTorque", "JointPID",
]

FD_STEP_S = 1e-5
PRECOMPUTE_MAX = 200_000   #: periodic tables up to this many ticks are filled at configure time
_TABLES: dict = {}         # filled tables shared by equal (model, trajectory, dt): sweeps rebuild them
_TABLES_MAX = 4


@dataclass(frozen=True)
class CTCGains:
    """Computed-torque gains (scalars, applied as ``K·I``).

    Parameters
    ----------
    kp : float
        [1/s²], > 0 (seed 000 simulation: 20; experiment: 100).
    kv : float
        [1/s], > 0 (simulation: 10; experiment: 500).
    ki : float
        [1/s³], ≥ 0 (experiment: 10).
    """

    kp: float = 20.0
    kv: float = 10.0
    ki: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "kp", check_positive("kp", self.kp))
        object.__setattr__(self, "kv", check_positive("kv", self.kv))
        object.__setattr__(self, "ki", check_nonnegative("ki", self.ki))


SIMULATION_GAINS = CTCGains(20.0, 10.0, 0.0)
EXPERIMENTAL_GAINS = CTCGains(100.0, 500.0, 10.0)


@dataclass(frozen=True)
class JointPIDGains:
    """Joint-space PID gains: ``τ = Kp e + Kv ė + Ki ∫e (+ g(θ))``.

    kp [N·m/rad] > 0, kv [N·m·s/rad] ≥ 0, ki [N·m/(rad·s)] ≥ 0.  Defaults are a
    starting point for the five-bar (untuned, not from the seeds).
    """

    kp: float = 5.0
    kv: float = 0.1
    ki: float = 0.0
    gravity_compensation: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "kp", check_positive("kp", self.kp))
        object.__setattr__(self, "kv", check_nonnegative("kv", self.kv))
        object.__setattr__(self, "ki", check_nonnegative("ki", self.ki))


def joint_motion(model, p, pd, pdd) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(θ_d, ω_d, α_d)`` for the Cartesian ``(p, ṗ, p̈)`` (see the module docstring)."""
    p = np.asarray(p, dtype=float)
    pd = np.asarray(pd, dtype=float)
    pdd = np.asarray(pdd, dtype=float)
    if hasattr(model, "inverse_acceleration"):
        # robots.five_bar: inverse_acceleration(p, v, a) -> (q, qd, qdd), eqs. 18, 44-45
        q, qd, qdd = model.inverse_acceleration(p, pd, pdd)
        return np.asarray(q, dtype=float), np.asarray(qd, dtype=float), np.asarray(qdd, dtype=float)
    q = np.asarray(model.ik(p), dtype=float)
    Jinv = np.asarray(model.actuation_jacobian(q), dtype=float)
    qd = Jinv @ pd
    d = FD_STEP_S
    Jp = np.asarray(model.actuation_jacobian(np.asarray(model.ik(p + d * pd))), dtype=float)
    Jm = np.asarray(model.actuation_jacobian(np.asarray(model.ik(p - d * pd))), dtype=float)
    qdd = Jinv @ pdd + ((Jp - Jm) / (2.0 * d)) @ pd
    return q, qd, qdd


class DesiredJointMotion:
    """Desired joint motion of a Cartesian trajectory, cached on the control grid.

    Parameters
    ----------
    model
        ``ik``, ``actuation_jacobian`` (or the closed forms, see the module docstring).
    trajectory
        ``sample(t) → (p, ṗ, p̈)``; with an attribute ``params.period_s`` it is
        treated as periodic.
    dt_s : float
        Control period [s].
    """

    def __init__(self, model, trajectory, dt_s: float):
        self.model = model
        self.trajectory = trajectory
        self.dt_s = check_positive("dt_s", dt_s)
        period = getattr(getattr(trajectory, "params", None), "period_s", None)
        self._n = None
        if period is not None:
            n = period / self.dt_s
            if abs(n - round(n)) < 1e-9 * max(1.0, n):
                self._n = int(round(n))
        self._cache: dict[int, tuple] = {}   # tick (modulo the period) → (θ_d, ω_d, α_d) as lists of floats

    def prepare(self) -> None:
        """Fill the table of one period now (configure time) for a periodic trajectory of at
        most :data:`PRECOMPUTE_MAX` ticks; an equal model, trajectory and period reuse a table
        filled before.  The entries are those :meth:`at` would compute on demand."""
        n = self._n
        if n is None or n > PRECOMPUTE_MAX:
            return
        try:
            key = (type(self.model), self.model.params, type(self.trajectory), self.trajectory.params,
                   self.dt_s)
            hash(key)
        except (AttributeError, TypeError):
            key = None
        if key is not None and key in _TABLES:
            self._cache = _TABLES[key]
            return
        for k in range(n):
            self.at_lists(k * self.dt_s)
        if key is not None:
            if len(_TABLES) >= _TABLES_MAX:
                _TABLES.pop(next(iter(_TABLES)))
            _TABLES[key] = self._cache

    def at_lists(self, t_s: float) -> tuple[list, list, list]:
        """``(θ_d, ω_d, α_d)`` [rad, rad/s, rad/s²] at the control tick nearest ``t_s``, as lists of floats."""
        k = int(round(t_s / self.dt_s))
        key = k % self._n if self._n else k
        hit = self._cache.get(key)
        if hit is None:
            p, pd, pdd = self.trajectory.sample(key * self.dt_s)
            hit = tuple(np.asarray(a, dtype=float).tolist() for a in joint_motion(self.model, p, pd, pdd))
            if len(self._cache) < 2_000_000:
                self._cache[key] = hit
        return hit

    def at(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`at_lists` as arrays."""
        return tuple(np.array(a) for a in self.at_lists(t_s))  # type: ignore[return-value]


class _JointTracker:
    """Shared machinery of the joint-space controllers."""

    log_columns = ("q1_ref", "q2_ref", "qd1_ref", "qd2_ref", "qdd1_ref", "qdd2_ref", "e1_rad", "e2_rad",
                   "ed1_rad_s", "ed2_rad_s")

    def __init__(self, model, desired, control_dt_s: float):
        self.model = model
        self.control_dt_s = check_positive("control_dt_s", control_dt_s)
        if not isinstance(desired, DesiredJointMotion):
            if not hasattr(desired, "sample"):
                raise ParameterError(f"desired = {desired!r} is not allowed: expected a trajectory with "
                                     "sample(t) -> (p, pd, pdd) or a DesiredJointMotion")
            desired = DesiredJointMotion(model, desired, self.control_dt_s)
        self.desired = desired
        desired.prepare()
        self.reset()

    def reset(self) -> None:
        self._I = None
        self._log = (math.nan,) * len(self.log_columns)

    def measure(self, t_s: float, m) -> None:
        """Joint-space control ignores camera frames."""

    def log_values(self) -> tuple[float, ...]:
        return self._log

    def _errors(self, t_s, q, qd):
        qr, qdr, qddr = self.desired.at(t_s)
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        e = qr - q
        ed = qdr - qd
        if self._I is None:
            self._I = np.zeros_like(e)
        self._log = (qr[0], qr[1], qdr[0], qdr[1], qddr[0], qddr[1], e[0], e[1], ed[0], ed[1])
        return q, qd, qddr, e, ed


class ComputedTorque(_JointTracker):
    """Computed-torque controller (Controller protocol).

    Parameters
    ----------
    gains : CTCGains
    model
        ``mass_matrix(q)``, ``bias(q, qd)`` (= C·qd + g) and the kinematics of
        :class:`DesiredJointMotion`.
    desired
        A trajectory (``sample(t) → (p, ṗ, p̈)``, e.g.
        :class:`vservo.references.CartesianCircle`) or a :class:`DesiredJointMotion`.
    control_dt_s : float
        Control period [s]; the integral is the rectangle rule at the ticks.
    """

    def __init__(self, gains: CTCGains, model, desired, *, control_dt_s: float = 1e-3):
        if not isinstance(gains, CTCGains):
            raise ParameterError(f"gains = {gains!r} is not allowed: expected CTCGains")
        self.gains = gains
        # the optional RobotModel member ctc_terms (two joints, plain floats: robots.five_bar) when the model
        # has one, else mass_matrix/bias; decided here, once
        self._terms = getattr(model, "ctc_terms", None)
        super().__init__(model, desired, control_dt_s)

    def step(self, t_s: float, q, qd) -> np.ndarray:
        """Joint torques [N·m] at the tick ``t_s`` for the encoder readings ``q`` [rad], ``qd`` [rad/s].

        On plain floats; ``τ_i = Σ_j M_ij acc_j + b_i`` is summed in Python in the order of
        the index (numpy's matmul goes through BLAS, whose FMA kernels depend on the CPU).
        """
        qr, qdr, qddr = self.desired.at_lists(t_s)
        ql = q.tolist() if type(q) is np.ndarray else [float(v) for v in q]
        wl = qd.tolist() if type(qd) is np.ndarray else [float(v) for v in qd]
        e = [r - v for r, v in zip(qr, ql)]
        ed = [r - v for r, v in zip(qdr, wl)]
        self._log = (qr[0], qr[1], qdr[0], qdr[1], qddr[0], qddr[1], e[0], e[1], ed[0], ed[1])
        g = self.gains
        kp, kv = g.kp, g.kv
        acc = [a + kp * x + kv * y for a, x, y in zip(qddr, e, ed)]
        if g.ki:
            dt = self.control_dt_s
            I = [0.0] * len(e) if self._I is None else self._I
            self._I = I = [i + dt * x for i, x in zip(I, e)]
            acc = [a + g.ki * i for a, i in zip(acc, I)]
        if self._terms is not None:   # two joints: M = [[M00, M01], [M01, M11]], b = C ω + g
            M00, M01, M11, b0, b1 = self._terms(q, qd)
            a0, a1 = acc
            return np.array([M00 * a0 + M01 * a1 + b0, M01 * a0 + M11 * a1 + b1])
        M = np.asarray(self.model.mass_matrix(q), dtype=float).tolist()
        b = np.asarray(self.model.bias(q, qd), dtype=float).tolist()
        out = []
        for row, bi in zip(M, b):
            t = 0.0
            for m, a in zip(row, acc):
                t += m * a
            out.append(t + bi)
        return np.array(out)


class JointPID(_JointTracker):
    """Joint-space PID ``τ = Kp e + Kv ė + Ki ∫e (+ g(θ))`` on the same desired motion (for comparison)."""

    def __init__(self, gains: JointPIDGains, model, desired, *, control_dt_s: float = 1e-3):
        if not isinstance(gains, JointPIDGains):
            raise ParameterError(f"gains = {gains!r} is not allowed: expected JointPIDGains")
        self.gains = gains
        super().__init__(model, desired, control_dt_s)

    def step(self, t_s: float, q, qd) -> np.ndarray:
        q, qd, _, e, ed = self._errors(t_s, q, qd)
        g = self.gains
        tau = g.kp * e + g.kv * ed
        if g.ki:
            self._I = self._I + self.control_dt_s * e
            tau = tau + g.ki * self._I
        if g.gravity_compensation:
            tau = tau + np.asarray(self.model.gravity(q), dtype=float)
        return tau
