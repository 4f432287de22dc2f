"""The joint hardware rules shared by the plants and the runner: encoder counts and actuator limits.

Encoder quantisation, :func:`quantize_floats` / :func:`quantize`: a reading is a
whole number of counts, ``round(q / r) · r``; used by the runner's encoders
(:mod:`vservo.encoders`) and the plants' own encoder readouts
(:mod:`robots.pymunk_common`).

Actuator saturation, :func:`clip_torques`: ``clip(τ_i) = −m_i if τ_i < −m_i,
m_i if τ_i > m_i, else τ_i`` with the limits ``m_i`` [N·m] (or [N] for a
prismatic axis); a NaN passes through unchanged (the callers refuse non-finite
torques first).  Used by the runner's saturation step (:mod:`vservo.loop`), the
IBVS-PID anti-windup test (:func:`saturates`, :mod:`vservo.ibvs`) and the pymunk plants' Python path
(:mod:`robots.pymunk_common`); the plants' compiled kernel
(:mod:`robots.chipmunk_loop`) spells the same expression in numba.

Plain floats inside: a robot has 2–3 joints, where numpy would cost more than
the arithmetic.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

__all__ = ["quantize", "quantize_floats", "clip_torques", "saturates"]


def quantize_floats(q, resolution) -> list[float]:
    """``round(q_i / r_i) · r_i`` per joint on plain floats (``r_i = 0``: ideal encoder) [rad] (or [m]).

    Round half to even (as ``numpy.round``); a reading of zero counts keeps the sign of ``q_i``
    (``-0.0`` for a small negative angle, as ``numpy.round(q/r)·r`` gives).
    """
    return [(round(v / r) * r or math.copysign(0.0, v) * r) if r > 0.0 else float(v)
            for v, r in zip(q, resolution)]


def quantize(q, resolution) -> np.ndarray:
    """Round ``q`` to whole encoder counts, ``round(q / r) · r`` (``r = 0``: ideal encoder).

    Parameters
    ----------
    q : array_like, shape (n,)
        True joint positions [rad] (or [m]).
    resolution : array_like, shape (n,) or scalar
        One count [rad], 0 where the encoder is ideal.
    """
    q = np.asarray(q, dtype=float)
    r = np.broadcast_to(np.asarray(resolution, dtype=float), q.shape)
    return np.array(quantize_floats(q.ravel().tolist(), r.ravel().tolist())).reshape(q.shape)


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


def saturates(tau: Iterable[float], tau_max: Iterable[float]) -> bool:
    """True when :func:`clip_torques` would change ``τ``: some ``τ_i < −m_i`` or ``τ_i > m_i``.

    The same rule as a test that stops at the first saturated torque (the
    IBVS-PID anti-windup asks it every tick, where building the clipped list
    would cost more).
    """
    for t, m in zip(tau, tau_max):
        if t < -m or t > m:
            return True
    return False
