"""Small closed forms on plain floats shared by both robots: a 2R leg's IK and angle unwrapping."""

from __future__ import annotations

import math

import numpy as np

from vsbase.errors import ParameterError, UnreachablePoint

TWO_PI = 2.0 * math.pi

__all__ = ["floats", "leg_ik", "unwrap_near", "wrap_into"]


def leg_ik(ox: float, oy: float, a: float, b: float, px: float, py: float, sign: int,
           what: str) -> tuple[float, float]:
    """Inverse kinematics of a planar 2R leg from base ``O`` to the point ``P``.

    ``P − O = a e(θ_k) + b e(θ_k + φ)``: with ``ρ = |P − O|``,

    .. math::  \\cos φ = (ρ^2 - a^2 - b^2)/(2ab),\\quad \\sin φ = s\\sqrt{1 - \\cos^2 φ},
               \\quad θ_k = \\operatorname{atan2}(P - O) - \\operatorname{atan2}(b \\sin φ, a + b\\cos φ)

    Parameters
    ----------
    ox, oy : float
        Base joint [m].
    a, b : float
        Crank (proximal) and coupler (distal) lengths [m].
    px, py : float
        Target [m].
    sign : int
        Branch: the sign ``s`` of ``sin φ`` (elbow side).
    what : str
        Name of the leg, for the error message.

    Returns
    -------
    theta_k, phi : float
        Absolute crank angle and relative elbow angle ``φ`` [rad].

    Raises
    ------
    UnreachablePoint
        ``ρ`` outside ``[|a − b|, a + b]``.
    """
    rx, ry = px - ox, py - oy
    rho2 = rx * rx + ry * ry
    c = (rho2 - a * a - b * b) / (2.0 * a * b)
    if not (-1.0 <= c <= 1.0):
        rho = math.sqrt(rho2)
        raise UnreachablePoint(
            f"point p = ({px:.6g}, {py:.6g}) m is unreachable: it is {rho:.6g} m from the base of {what}, "
            f"outside [{abs(a - b):.6g}, {a + b:.6g}] m")
    s = sign * math.sqrt(1.0 - c * c)
    phi = math.atan2(s, c)
    theta = math.atan2(ry, rx) - math.atan2(b * s, a + b * c)
    return theta, phi


def wrap_into(angle: float, lo: float) -> float:
    """``angle`` shifted by a multiple of 2π into ``[lo, lo + 2π)``."""
    return lo + (angle - lo) % TWO_PI


def unwrap_near(angle: float, ref: float) -> float:
    """``angle`` shifted by a multiple of 2π to lie within π of ``ref``."""
    return ref + math.remainder(angle - ref, TWO_PI)


def floats(name: str, v, n: int) -> tuple[float, ...]:
    """``v`` as a tuple of ``n`` finite floats, or ParameterError naming ``name`` (fast path for controllers)."""
    try:
        if type(v) is np.ndarray:
            v = v.tolist()
        if n == 2:
            a, b = v
            out = (float(a), float(b))
        elif n == 3:
            a, b, c = v
            out = (float(a), float(b), float(c))
        else:
            out = tuple(map(float, v))
            if len(out) != n:
                raise ValueError
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {v!r} is not allowed: expected {n} finite numbers") from None
    for e in out:
        if not math.isfinite(e):
            raise ParameterError(f"{name} = {v!r} is not allowed: expected {n} finite numbers")
    return out
