"""Actuator saturation: the one clipping rule for commanded torques (or forces).

``clip(τ_i) = −m_i if τ_i < −m_i, m_i if τ_i > m_i, else τ_i`` with the limits
``m_i`` [N·m] (or [N] for a prismatic axis); a NaN passes through unchanged (the
callers refuse non-finite torques before clipping).  Used by the runner's
saturation step (:mod:`vservo.loop`), the IBVS-PID anti-windup test
(:mod:`vservo.ibvs`) and the pymunk plants' Python path
(:mod:`robots.pymunk_common`); the plants' compiled kernel
(:mod:`robots.chipmunk_loop`) spells the same expression in numba.
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = ["clip_torques"]


def clip_torques(tau: Iterable[float], tau_max: Iterable[float]) -> list[float]:
    """``τ`` clipped to ``±tau_max`` element by element, as a list of floats.

    Parameters
    ----------
    tau : iterable of float
        Commanded torques [N·m].
    tau_max : iterable of float
        Positive limits [N·m], one per torque (``itertools.repeat(m)`` for one limit for all).

    Returns
    -------
    list of float
        ``clip(τ_i)``; it equals ``list(tau)`` exactly when nothing saturates.
    """
    return [-m if t < -m else (m if t > m else t) for t, m in zip(tau, tau_max)]
