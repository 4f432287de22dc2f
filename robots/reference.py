"""Reference trajectories of the analytic models integrated with :func:`scipy.integrate.solve_ivp`.

They are what the pymunk plants are validated against: the same torques, held
(zero-order hold) over intervals of ``hold_s``, integrated to tight tolerances
interval by interval so that no step straddles a torque jump.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from vsbase.errors import ParameterError, SimulationDiverged

__all__ = ["simulate_five_bar", "simulate_three_rrr"]


def _held(model, y0, taus, hold_s, rhs, rtol, atol):
    taus = np.atleast_2d(np.asarray(taus, dtype=float))
    if taus.shape[1] != model.n_active:
        raise ParameterError(f"taus shape {taus.shape} is not allowed: expected (K, {model.n_active})")
    out = np.empty((taus.shape[0] + 1, y0.size))
    out[0] = y = y0
    for i, tau in enumerate(taus):
        sol = solve_ivp(lambda t, s, tau=tau: rhs(s, tau), (0.0, hold_s), y, method="DOP853", rtol=rtol, atol=atol)
        if not sol.success:
            raise SimulationDiverged(f"reference integration of {model.name} failed at interval {i}: {sol.message}")
        out[i + 1] = y = sol.y[:, -1]
    return np.arange(taus.shape[0] + 1) * hold_s, out


def simulate_five_bar(model, q0, qd0, taus, hold_s: float, f_WE=None, rtol: float = 1e-10,
                      atol: float = 1e-12) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Integrate ``M α + C ω + g + τ_f = τ + Jᵀ F`` with ``taus[k]`` held over ``[k h, (k+1) h)``.

    Parameters
    ----------
    model : FiveBar
    q0, qd0 : array_like, shape (2,)
        Initial active angles [rad] and rates [rad/s].
    taus : array_like, shape (K, 2)
        Held torques [N·m].
    hold_s : float
        Hold interval ``h`` [s].
    f_WE : array_like, shape (2,), optional
        Constant force at P [N].

    Returns
    -------
    t, q, qd : ndarray, shapes (K+1,), (K+1, 2), (K+1, 2)
        At the interval boundaries.
    """
    def rhs(s, tau):
        return np.concatenate([s[2:], model.forward_dynamics(s[:2], s[2:], tau, f_WE)])

    t, y = _held(model, np.r_[np.asarray(q0, float), np.asarray(qd0, float)], taus, hold_s, rhs, rtol, atol)
    return t, y[:, :2], y[:, 2:]


def simulate_three_rrr(model, x0, v0, taus, hold_s: float, f_WE=None, rtol: float = 1e-10,
                       atol: float = 1e-13) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Integrate the task-space model ``M Ẍ + C Ẋ = Sᵀ(τ − τ_f) + F`` (eq. 10) with held torques.

    Returns
    -------
    t, x, v : ndarray, shapes (K+1,), (K+1, 2), (K+1, 2)
        End-effector position [m] and velocity [m/s] at the interval boundaries.
    """
    def rhs(s, tau):
        return np.concatenate([s[2:], model.task_forward_dynamics(s[:2], s[2:], tau, f_WE)])

    t, y = _held(model, np.r_[np.asarray(x0, float), np.asarray(v0, float)], taus, hold_s, rhs, rtol, atol)
    return t, y[:, :2], y[:, 2:]
