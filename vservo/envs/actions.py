"""A controller whose command comes from outside the loop: an agent's joint torques or Cartesian force.

:class:`ExternalAction` is a :class:`vservo.contracts.Controller` like any
other, so the runner treats it as it treats IBVS-PID: it reads the encoders
for it, saturates its torque at the actuator limits and logs it.  Between
:meth:`vservo.loop.Simulator.step` calls the command is set with
:meth:`ExternalAction.set`; it is held until the next call.
"""

from __future__ import annotations

import math

import numpy as np

from vsbase.errors import ParameterError, TrackingLost
from vsbase.measurement import Measurement
from vsbase.params import check_choice, check_int, check_positive
from vservo.ibvs import lost_too_long
from vservo.torque_map import DEFAULT_DAMPING_THRESHOLD, torque_map_rows

__all__ = ["ACTION_TYPES", "ExternalAction"]

#: what an agent's action is: a Cartesian force on the end-effector [N], or the joint torques [N·m]
ACTION_TYPES = ("force", "torque")


class ExternalAction:
    """The agent's command as a controller, held between steps.

    ``action_type = "torque"``: the command is the actuator torque ``τ``
    [N·m], shape ``(n_active,)``.  ``action_type = "force"``: the command is a
    Cartesian force ``u`` [N], shape ``(2,)``, mapped at every control tick
    through the robot's torque map on the encoder angles (seed 001, eq. 18,
    :mod:`vservo.torque_map`), the map IBVS-PID uses:

    .. math::  τ = S (SᵀS)^{-1} u \\; (+\\, g(q) \\text{ with gravity compensation}),
               \\qquad S = ∂q_a/∂X \\; [\\mathrm{rad/m}]

    The runner then saturates ``τ`` at the actuator limits, as for any controller.

    Tracking watchdog: after ``lost_timeout_s`` [s] without a valid frame
    (counted from the last valid arrival, or from the first tick)
    :class:`~vsbase.errors.TrackingLost` is raised from :meth:`step`, the rule
    of :class:`vservo.ibvs.IBVSPID`, so that the run stops where the law's would.

    Parameters
    ----------
    n_active : int
        Actuated joints.
    control_dt_s : float
        Control period [s].
    action_type : {"force", "torque"}
    model : robot model, optional
        Needed for ``"force"``: ``actuation_jacobian(q)`` (and ``gravity(q)``).
    gravity_compensation : bool
        Add ``model.gravity(q)`` to the mapped force (``"force"`` only).
    damping_threshold : float
        ε [rad/m] of the damped torque map near a singularity.
    lost_timeout_s : float or None
        Watchdog timeout [s]; None: no watchdog.
    """

    def __init__(self, n_active: int, control_dt_s: float, *, action_type: str = "force", model=None,
                 gravity_compensation: bool = False, damping_threshold: float = DEFAULT_DAMPING_THRESHOLD,
                 lost_timeout_s: float | None = None):
        self.n_active = check_int("n_active", n_active, 1)
        self.control_dt_s = check_positive("control_dt_s", control_dt_s)
        self.action_type = check_choice("action_type", action_type, ACTION_TYPES)
        self.lost_timeout_s = None if lost_timeout_s is None else check_positive("lost_timeout_s", lost_timeout_s)
        self._force = action_type == "force"
        if self._force and model is None:
            raise ParameterError("action_type = 'force' is not allowed without the robot model (its torque map)")
        self.model = model
        self.gravity_compensation = bool(gravity_compensation) and self._force
        self.damping_threshold = damping_threshold
        self.log_columns = ("ux_N", "uy_N") if self._force else ()
        if self._force:
            # the model's plain-float members (RobotModel contract); gravity_floats only with compensation
            self._rows = model.actuation_rows
            self._gravity = model.gravity_floats if self.gravity_compensation else None
        self.reset()

    @property
    def shape(self) -> tuple[int]:
        """Shape of the command: (2,) for a force, (n_active,) for torques."""
        return (2,) if self._force else (self.n_active,)

    def set(self, action: list[float]) -> None:
        """The command from now on: finite floats of :attr:`shape` (the caller checks them)."""
        if self._force:
            self._u = (action[0], action[1])
        else:
            self._tau = np.array(action, dtype=float)

    # ------------------------------------------------------------------ Controller protocol
    def reset(self) -> None:
        self._u = (0.0, 0.0)
        self._tau = np.zeros(self.n_active)
        self._t0: float | None = None
        self._last_valid_t: float | None = None

    def measure(self, t_s: float, m: Measurement) -> None:
        if m.valid and math.isfinite(m.uv_px[0]) and math.isfinite(m.uv_px[1]):
            self._last_valid_t = t_s

    def step(self, t_s: float, q, qd) -> np.ndarray:
        """The torque for the control tick ``t_s`` from the held command [N·m]."""
        if self.lost_timeout_s is not None:
            if self._t0 is None:
                self._t0 = t_s
            since = self._t0 if self._last_valid_t is None else self._last_valid_t
            if lost_too_long(t_s, since, self.lost_timeout_s):
                raise TrackingLost(f"no valid frame for {t_s - since:.3f} s (lost_timeout_s = "
                                   f"{self.lost_timeout_s} s)")
        if not self._force:
            return self._tau
        ux, uy = self._u
        tau, _, _ = torque_map_rows(self._rows(q), ux, uy, self.damping_threshold)
        if self.gravity_compensation:
            tau = [t + gi for t, gi in zip(tau, self._gravity(q))]
        return np.array(tau)

    def log_values(self) -> tuple[float, ...]:
        return self._u if self._force else ()
