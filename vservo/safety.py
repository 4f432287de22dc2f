"""The safety region: a workspace fence that stops a run before the robot can run away.

A run with a :class:`SafetyRegion` checks, at every control tick and before the
controller is called, that the simulated end-effector position ``p = (x, y)``
[m] lies in the disc

    ‖p − c‖² ≤ r²

about the centre ``c`` [m] (the experiments use the start position) with radius
``r`` [m] — two subtractions, two products and one comparison per tick, as a
light curtain around a real robot would act on its true position.  On leaving
it the run records a ``left_safe_region`` event and stops with
:class:`~vsbase.errors.LeftSafeRegion` (exit 4), log and summary kept.

The region is validated when the run is configured (:func:`check_workspace`):
every point of the disc must be reachable by the robot with a well-conditioned
actuation Jacobian (``cond(S) ≤ max_cond``), so a model error (an unreachable
point, a singular ``S``) cannot happen inside it; the fence trips first.  A
model error during a run is therefore a bug, never the normal end of a fault.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from vsbase.errors import LeftSafeRegion, ParameterError, SingularConfiguration, UnreachablePoint
from vsbase.params import check_finite, check_range

__all__ = ["MAX_RADIUS_M", "SafetyRegion", "MAX_COND_S", "conditioning", "well_conditioned", "check_workspace"]

#: largest radius [m] a region may have (a planar lab robot spans well under a metre)
MAX_RADIUS_M = 1.0


@dataclass(frozen=True)
class SafetyRegion:
    """A disc ``‖p − center_m‖ ≤ radius_m`` [m] the end-effector must stay in.

    Parameters
    ----------
    center_m : tuple of float
        Centre ``c`` of the disc, world frame [m].
    radius_m : float
        Radius ``r`` [m], in ``(0, 1]``.
    key : str
        The configuration key that sets the radius (named in the messages).
    """

    center_m: tuple[float, float]
    radius_m: float
    key: str = "safety.radius_m"
    _cx: float = field(init=False, repr=False, compare=False)
    _cy: float = field(init=False, repr=False, compare=False)
    _r2: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if len(self.center_m) != 2:
            raise ParameterError(f"center_m = {self.center_m!r} is not allowed: expected (x, y) in m")
        cx, cy = (check_finite(f"center_m[{i}]", c) for i, c in enumerate(self.center_m))
        r = check_range(self.key, self.radius_m, 0.0, MAX_RADIUS_M, lo_open=True)
        object.__setattr__(self, "center_m", (cx, cy))
        object.__setattr__(self, "_cx", cx)
        object.__setattr__(self, "_cy", cy)
        object.__setattr__(self, "_r2", r * r)

    def contains(self, x_m: float, y_m: float) -> bool:
        """True when ``(x_m, y_m)`` [m] lies in the closed disc (a NaN position does not)."""
        dx = x_m - self._cx
        dy = y_m - self._cy
        return dx * dx + dy * dy <= self._r2

    def check(self, t_s: float, x_m: float, y_m: float, events: list[dict]) -> None:
        """The per-tick test: outside the disc, append ``left_safe_region`` to ``events`` and raise.

        Raises
        ------
        LeftSafeRegion
            The end-effector at ``(x_m, y_m)`` [m] is outside the disc (or not finite).
        """
        dx = x_m - self._cx
        dy = y_m - self._cy
        if dx * dx + dy * dy <= self._r2:
            return
        detail = (f"end-effector at ({x_m:.5f}, {y_m:.5f}) m, {math.hypot(dx, dy) * 1e3:.2f} mm from "
                  f"({self._cx:.5f}, {self._cy:.5f}) m: outside the safe region of {self.key} = "
                  f"{self.radius_m:g} m")
        events.append({"t_s": t_s, "kind": "left_safe_region", "detail": detail})
        raise LeftSafeRegion(f"{detail}; the run stops (t = {t_s:.4f} s)")

    def boundary_points(self, n_rings: int = 6, n_angles: int = 48) -> np.ndarray:
        """Points [m] covering the disc: its centre and ``n_rings`` circles up to the rim, ``(N, 2)``."""
        pts = [np.array(self.center_m)]
        for k in range(1, n_rings + 1):
            rho = self.radius_m * k / n_rings
            a = np.linspace(0.0, 2.0 * math.pi, n_angles, endpoint=False)
            pts.append(np.stack([self._cx + rho * np.cos(a), self._cy + rho * np.sin(a)], axis=1))
        return np.vstack([p.reshape(-1, 2) for p in pts])

    def to_dict(self) -> dict:
        return {"shape": "disc", "center_m": list(self.center_m), "radius_m": self.radius_m}


MAX_COND_S = 1e3   #: the largest cond(S) a point of a run may have (references, the circle, the safe region)


def conditioning(model, p_WE_m) -> float:
    """``cond(S(ik(p)))`` of the actuation Jacobian at the point ``p_WE_m`` [m] (2-norm condition number).

    The one evaluation behind every singular-path check (the square's reference,
    the circle, the safety region): a point is usable when the model reaches it
    (``ik`` and ``actuation_jacobian`` raise
    :class:`~vsbase.errors.UnreachablePoint` / :class:`~vsbase.errors.SingularConfiguration`
    otherwise, passed on) and :func:`well_conditioned` holds.
    """
    return float(np.linalg.cond(model.actuation_jacobian(model.ik(p_WE_m))))


def well_conditioned(cond: float, max_cond: float = MAX_COND_S) -> bool:
    """``cond(S) ≤ max_cond`` and finite: the rule of :func:`conditioning`'s callers."""
    return math.isfinite(cond) and cond <= max_cond


def check_workspace(model, region: SafetyRegion, max_cond: float = MAX_COND_S) -> float:
    """Refuse a region the robot cannot use everywhere; returns the largest ``cond(S)`` in it.

    Every point of :meth:`SafetyRegion.boundary_points` must have an inverse
    kinematics solution ``q = ik(p)`` and an actuation Jacobian ``S(q)`` with
    ``cond(S) ≤ max_cond`` (the reference check's bound), so that nothing the
    model computes while the end-effector is inside can fail.

    Raises
    ------
    ParameterError
        Naming ``region.key``, the radius, the first failing point and why.
    """
    worst = 1.0
    for p in region.boundary_points():
        try:
            cond = conditioning(model, p)
        except (UnreachablePoint, SingularConfiguration) as exc:
            raise ParameterError(
                f"{region.key} = {region.radius_m!r} is not allowed: the safe region about "
                f"({region.center_m[0]:.4f}, {region.center_m[1]:.4f}) m reaches ({p[0]:.4f}, {p[1]:.4f}) m, "
                f"which the {model.name} cannot use ({exc}); give a smaller radius") from None
        if not well_conditioned(cond, max_cond):
            raise ParameterError(
                f"{region.key} = {region.radius_m!r} is not allowed: the safe region about "
                f"({region.center_m[0]:.4f}, {region.center_m[1]:.4f}) m reaches ({p[0]:.4f}, {p[1]:.4f}) m, "
                f"too close to a singularity of the {model.name} (cond(S) = {cond:.3g} > {max_cond:g}); "
                "give a smaller radius")
        worst = max(worst, cond)
    return worst
