"""An analytic point mass in the plane: the simplest plant that satisfies the ``Plant`` protocol.

The two "active joints" are the Cartesian coordinates themselves
(``q = p_WE``), so the plant is useful to test the runner's timing semantics
and to try a visual law without robot kinematics:

.. math::  m\\,\\ddot p = \\tau - b\\,\\dot p

integrated exactly over each physics substep with the force held (zero-order
hold), so the state after ``n`` substeps does not depend on how the runner
splits them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vsbase.params import check_nonnegative, check_positive

__all__ = ["PointMassParams", "PointMassPlant"]


@dataclass(frozen=True)
class PointMassParams:
    """Point mass parameters.

    Parameters
    ----------
    mass_kg : float
        Mass ``m`` [kg], > 0.
    damping_N_s_per_m : float
        Viscous damping ``b`` [N·s/m], >= 0.
    force_max_N : float
        Actuator limit per axis [N] (reported as ``tau_max_Nm`` by the plant).
    encoder_resolution_m : float
        One encoder count [m]; 0 for an ideal encoder.
    physics_dt_s : float
        Substep ``h`` [s].
    """

    mass_kg: float = 0.2
    damping_N_s_per_m: float = 0.0
    force_max_N: float = 1.0
    encoder_resolution_m: float = 0.0
    physics_dt_s: float = 1e-4

    def __post_init__(self) -> None:
        check_positive("mass_kg", self.mass_kg)
        check_nonnegative("damping_N_s_per_m", self.damping_N_s_per_m)
        check_positive("force_max_N", self.force_max_N)
        check_nonnegative("encoder_resolution_m", self.encoder_resolution_m)
        check_positive("physics_dt_s", self.physics_dt_s)


class PointMassPlant:
    """A point mass ``m p̈ = τ − b ṗ`` advanced exactly under a held force.

    Implements ``vservo.contracts.Plant`` with ``q = p_WE`` [m] and
    ``τ`` [N].  ``steps_taken`` counts substeps and ``applied`` records the
    force of every ``step`` call, which the runner tests use to check holds.
    """

    n_active = 2

    def __init__(self, params: PointMassParams | None = None, *, record: bool = False):
        self.params = params or PointMassParams()
        self.physics_dt_s = self.params.physics_dt_s
        self.tau_max_Nm = np.full(2, self.params.force_max_N)
        self.encoder_resolution_rad = np.full(2, self.params.encoder_resolution_m)
        self._record = record
        self.applied: list[tuple[float, int, np.ndarray]] = []
        self.reset()

    def reset(self, q=None, qd=None) -> None:
        """Place the mass at ``q`` [m] with velocity ``qd`` [m/s] (default: origin, at rest)."""
        self._p = np.zeros(2) if q is None else np.array(q, dtype=float).reshape(2)
        self._v = np.zeros(2) if qd is None else np.array(qd, dtype=float).reshape(2)
        self._t = 0.0
        self._ticks = 0
        self.applied.clear()

    def step(self, tau_Nm, n_substeps: int = 1) -> None:
        """Advance ``n_substeps · h`` with the force ``tau_Nm`` [N] held."""
        f = np.asarray(tau_Nm, dtype=float)
        if self._record:
            self.applied.append((self._t, int(n_substeps), f.copy()))
        T = n_substeps * self.physics_dt_s
        m, b = self.params.mass_kg, self.params.damping_N_s_per_m
        if b == 0.0:
            a = f / m
            self._p = self._p + self._v * T + 0.5 * a * T * T
            self._v = self._v + a * T
        else:
            k = b / m
            e = math.exp(-k * T)
            v_inf = f / b
            dv = self._v - v_inf
            self._p = self._p + v_inf * T + dv * (1.0 - e) / k
            self._v = v_inf + dv * e
        self._ticks += n_substeps
        self._t = self._ticks * self.physics_dt_s

    @property
    def t_s(self) -> float:
        return self._t

    @property
    def ticks(self) -> int:
        return self._ticks

    @property
    def q(self) -> np.ndarray:
        return self._p.copy()

    @property
    def qd(self) -> np.ndarray:
        return self._v.copy()

    @property
    def p_WE(self) -> np.ndarray:
        return self._p.copy()

    def state_lists(self) -> tuple[list, list]:
        """``(q, qd)`` as lists of floats [m], [m/s]."""
        return self._p.tolist(), self._v.tolist()

    def p_WE_xy(self) -> tuple[float, float]:
        """:attr:`p_WE` as two floats [m]."""
        return float(self._p[0]), float(self._p[1])

    def loop_gap_m(self) -> float:
        return 0.0

    def link_segments(self) -> np.ndarray:
        return np.zeros((0, 2, 2))
