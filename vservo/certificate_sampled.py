"""The sampled-data IBVS-PID loop, linearised at one point of the operating region.

The continuous Lyapunov proof (:mod:`vservo.certificate`) ignores the camera
period, the latency and the discretisation.  This module builds the exact
discrete-time model of the loop *as the controller implements it*
(:class:`vservo.ibvs.IBVSPID`) and returns its monodromy matrix over one
hyperperiod; the loop is (locally, exponentially) stable iff its spectral
radius ρ < 1.

Model (linearised at a region point ``p``, equilibrium at rest, reference 0)
-------------------------------------------------------------------------------
* plant: ``M ẍ + K_g x = u`` with ``M = M(p)`` constant (the Coriolis term is
  quadratic in the velocity, so it vanishes in the linearisation); ``K_g`` is
  the stiffness of the task gravity ``∂N/∂X`` (zero without gravity or when it
  is compensated).  ``u`` is held over each control period (ZOH) and the plant
  is discretised exactly (matrix exponential).
* camera: captures ``X_i = A x`` with ``A = h R(θ) F`` of the **true** camera at
  ``t = k·T_f`` (instantaneous exposure); the frame reaches the controller at
  ``t + latency`` and is used at the first control tick at or after it
  (deliveries are processed before the control update of the same instant).
* controller, at each control tick ``t_j = j·T_c`` (exactly the order of
  :meth:`IBVSPID.step`): ``Y = R̂ᵀ(0 − m)`` with ``m`` the last delivered
  measurement and ``R̂`` from the controller's **estimate**; if a frame arrived
  since the last tick the lead filter runs once (``ϑ = Cξ + DY``,
  ``ξ ← Φξ + ΓY``, discretised at ``T_f``) and ``ϑ`` is held otherwise; the
  integral is ``z ← z + T_c Y`` (rectangle rule at control ticks; state omitted
  when k3 = 0); ``u = k1a²Y + k2a²ϑ + k3a²z``.

All periods are expressed in a base tick that divides the control period, the
frame period and the latency (from their ratios, as exact fractions); the
hyperperiod is ``lcm(T_c, T_f)`` in those ticks.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
from scipy.linalg import expm

from vsbase.errors import ParameterError
from vservo.filters import DEFAULT_METHOD, lead_filter_ss

MAX_HYPERPERIOD_TICKS = 20000


def schedule(control_dt_s: float, frame_period_s: float, latency_s: float):
    """Integer schedule ``(n_c, n_f, n_L, base_s)`` in base ticks of ``base_s`` seconds."""
    if not (control_dt_s > 0 and frame_period_s > 0 and latency_s >= 0):
        raise ParameterError("control_dt_s, frame_period_s must be > 0 and latency_s >= 0")
    rf = Fraction(frame_period_s / control_dt_s).limit_denominator(1000)
    rl = Fraction(latency_s / control_dt_s).limit_denominator(1000)
    den = rf.denominator * rl.denominator // math.gcd(rf.denominator, rl.denominator)
    n_c = den
    n_f = int(rf * den)
    n_L = int(rl * den)
    if n_f < 1:
        raise ParameterError(f"frame_period_s = {frame_period_s!r} is too small against the control period")
    base = control_dt_s / den
    if abs(n_f * base - frame_period_s) > 1e-6 * frame_period_s or abs(n_L * base - latency_s) > 1e-6 * max(
            latency_s, control_dt_s):
        raise ParameterError("frame_period_s and latency_s must be rational multiples of control_dt_s "
                             "(denominator <= 1000)")
    H = n_c * n_f // math.gcd(n_c, n_f)
    if H > MAX_HYPERPERIOD_TICKS:
        raise ParameterError(f"the hyperperiod of control_dt_s = {control_dt_s!r} and frame_period_s = "
                             f"{frame_period_s!r} is {H} base ticks (> {MAX_HYPERPERIOD_TICKS})")
    return n_c, n_f, n_L, base


def loop_monodromy(*, a: float, k1: float, k2: float, k3: float, M: np.ndarray, A_cam: np.ndarray,
                   R_hat: np.ndarray, control_dt_s: float, frame_period_s: float, latency_s: float = 0.0,
                   discretization: str = DEFAULT_METHOD, K_g: np.ndarray | None = None,
                   filter_ss: tuple[float, float, float, float] | None = None) -> np.ndarray:
    """Monodromy matrix of the linearised sampled loop over one hyperperiod.

    Parameters
    ----------
    a, k1, k2, k3 : float
        IBVS-PID gains (units as :class:`vservo.ibvs.IBVSPIDGains`).
    M : (2, 2) array
        Task mass matrix at the linearisation point [kg].
    A_cam : (2, 2) array
        True camera map ``h R(θ) F`` [px/m].
    R_hat : (2, 2) array
        The controller's estimate ``R(θ̂) F̂``.
    control_dt_s, frame_period_s, latency_s : float
        Control period, camera period and capture-to-controller latency [s].
    discretization : {"zoh_mean", "zoh", "tustin"}
        The lead filter's discretisation (at ``frame_period_s``).
    K_g : (2, 2) array, optional
        Gravity stiffness ``∂N/∂X`` [N/m] (uncompensated gravity).
    filter_ss : (Φ, Γ, C, D), optional
        Use this scalar filter realisation instead of ``lead_filter_ss(a, T_f, discretization)``.

    Returns
    -------
    ndarray, square
        State order: x, v, ξ, ϑ, [z], m (2 each), then the pending frames.
    """
    n_c, n_f, n_L, base = schedule(control_dt_s, frame_period_s, latency_s)
    H = n_c * n_f // math.gcd(n_c, n_f)
    if filter_ss is None:
        filter_ss = lead_filter_ss(a, frame_period_s, discretization)
    Phi_f, Gam_f, C_f, D_f = filter_ss
    Minv = np.linalg.inv(np.asarray(M, dtype=float))
    Kg = np.zeros((2, 2)) if K_g is None else np.asarray(K_g, dtype=float)
    Ac = np.zeros((4, 4))
    Ac[:2, 2:] = np.eye(2)
    Ac[2:, :2] = -Minv @ Kg
    blk = np.zeros((6, 6))
    blk[:4, :4] = Ac * base
    blk[2:4, 4:] = Minv * base
    E = expm(blk)
    Pp, Gp = E[:4, :4], E[:4, 4:]
    RhT = np.asarray(R_hat, dtype=float).T
    A_cam = np.asarray(A_cam, dtype=float)
    use_z = k3 > 0.0
    a2 = a * a
    dt_c = control_dt_s

    # pending frames at t = 0: captured at -k n_f, delivered at -k n_f + n_L >= 0
    n_pend = n_L // n_f
    blocks = ["x", "v", "xi", "vt"] + (["z"] if use_z else []) + ["m"] + [f"p{k}" for k in range(1, n_pend + 1)]
    n = 2 * len(blocks)
    I = np.eye(n)
    st = {name: I[2 * i:2 * i + 2].copy() for i, name in enumerate(blocks)}
    queue = [(-k * n_f + n_L, st[f"p{k}"]) for k in range(n_pend, 0, -1)]  # oldest first
    # a frame delivered in (-n_c, 0) has not been consumed by a control update yet
    flag = any(-n_c < (-k * n_f + n_L) < 0 for k in range(1, (n_L + n_c) // n_f + 2))
    x, v, xi, vt, m = st["x"], st["v"], st["xi"], st["vt"], st["m"]
    z = st["z"] if use_z else None
    u = np.zeros((2, n))
    for t in range(H):
        if t % n_f == 0:
            queue.append((t + n_L, A_cam @ x))
        while queue and queue[0][0] <= t:
            m = queue.pop(0)[1]
            flag = True
        if t % n_c == 0:
            Y = -(RhT @ m)
            if flag:
                vt = C_f * xi + D_f * Y
                xi = Phi_f * xi + Gam_f * Y
                flag = False
            u = k1 * a2 * Y + k2 * a2 * vt
            if use_z:
                z = z + dt_c * Y
                u = u + k3 * a2 * z
        xv = Pp @ np.vstack([x, v]) + Gp @ u
        x, v = xv[:2], xv[2:]
    end = {"x": x, "v": v, "xi": xi, "vt": vt, "m": m}
    if use_z:
        end["z"] = z
    # remaining queue entries were captured at H - k n_f: they map to p_k
    for deliver, val in queue:
        k = (H + n_L - deliver) // n_f
        end[f"p{k}"] = val
    return np.vstack([end[name] for name in blocks])


def hyperperiod_s(control_dt_s: float, frame_period_s: float, latency_s: float = 0.0) -> float:
    """Length [s] of the period over which :func:`loop_monodromy` maps the state."""
    n_c, n_f, _, base = schedule(control_dt_s, frame_period_s, latency_s)
    return (n_c * n_f // math.gcd(n_c, n_f)) * base


def decay_time_s(rho: float, period_s: float) -> float:
    """Time constant [s] of the slowest mode, ``−T_H / ln ρ`` (inf when ρ ≥ 1)."""
    if rho >= 1.0:
        return math.inf
    if rho <= 0.0:
        return 0.0
    return -period_s / math.log(rho)


def spectral_radius(Phi: np.ndarray) -> float:
    """``max |eig(Φ)|``."""
    return float(np.max(np.abs(np.linalg.eigvals(Phi))))
