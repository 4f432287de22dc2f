"""IBVS-PID of Trujano, Garrido, Soria, *Control visual tipo PID para un robot paralelo plano redundante*.

.. math::

    Y &= \\hat R^T (X_i^* - X_i)                       && \\text{[px]}\\\\
    \\vartheta &= \\frac{a^2 s}{s + 2a} Y              && \\text{[px/s²], lead filter}\\\\
    u &= k_1 a^2 Y + k_2 a^2 \\vartheta + k_3 a^2 \\int Y\\,dt  && \\text{[N]}\\\\
    \\tau_a &= (S^T)^\\dagger u = S (S^T S)^{-1} u    && \\text{[N·m]}

with ``R̂ = R(θ̂)F̂`` from the controller's camera estimate and ``S = ∂q_a/∂X``
from the robot model (``model.actuation_jacobian(q)``).

Timing (the same as the certificate's sampled-data model)
---------------------------------------------------------
* :meth:`IBVSPID.measure` (frame arrival) validates and stores the feature.
* :meth:`IBVSPID.step` (every control tick): the reference ``X_i*(t)`` is
  advanced, ``Y`` is formed with the last valid feature, and **if a valid frame
  arrived since the previous tick the lead filter runs once** (its period is the
  camera period ``frame_period_s``); ``ϑ`` is held between frames.  The integral
  is accumulated at control ticks, ``∫Y ← ∫Y + T_c·Y`` (rectangle rule).
* No valid frame yet: ``u = 0`` (only gravity compensation, if enabled).

Invalid measurements (the tracker never invents one; neither does this law)
-------------------------------------------------------------------------------
``"hold"``: keep the last valid feature, the filter is not updated (ϑ held),
the integral frozen.  Under every policy the first valid frame after a gap
restarts the lead filter at rest (ϑ = 0 on that frame) instead of
differencing across the gap, which would read the motion over the whole gap
as one frame's and kick the torque.  ``"decay"``: ``u`` decays from its last value as
``exp(−Δt/decay_tau_s)``, integral frozen.  ``"stop"``: zero torque (no gravity
compensation either).  After ``lost_timeout_s`` without a valid frame (counted
from the last valid one, or from the first tick), ``lost`` is set and, with
``raise_on_lost`` (default), :class:`vsbase.errors.TrackingLost` is raised from
:meth:`step` — the runner then stops with zero torque (exit code 4).

Options: conditional-integration anti-windup (an increment is discarded at a
tick whose commanded torque exceeds ``tau_max_Nm`` on some joint); gravity
compensation ``τ += model.gravity(q)`` (five-bar).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vsbase.errors import ConfigurationRefused, ParameterError, TrackingLost
from vsbase.measurement import Measurement
from vsbase.params import check_choice, check_nonnegative, check_positive
from vsbase.planar import PlanarCamera
from vservo.filters import DEFAULT_METHOD, METHODS, LeadFilter
from vservo.loop import fast_method
from vservo.torque_map import DEFAULT_DAMPING_THRESHOLD, torque_map_rows

POLICIES = ("hold", "decay", "stop")


@dataclass(frozen=True)
class IBVSPIDGains:
    """IBVS-PID gains (seed 001's experimental values as defaults).

    Parameters
    ----------
    a : float
        Filter / gain scale [1/s], > 0 (paper: 150).
    k1 : float
        Proportional gain [N·s²/px], > 0 (paper: 3.863e-6).
    k2 : float
        Derivative (filter) gain [N·s⁴/px], > 0 (paper: 9.66e-9).
    k3 : float
        Integral gain [N·s/px], ≥ 0; 0 means no integral action (paper: 5.73e-8).
    """

    a: float = 150.0
    k1: float = 3.863e-6
    k2: float = 9.66e-9
    k3: float = 5.73e-8

    def __post_init__(self) -> None:
        for name in ("a", "k1", "k2"):
            object.__setattr__(self, name, check_positive(name, getattr(self, name)))
        object.__setattr__(self, "k3", check_nonnegative("k3", self.k3))


@dataclass(frozen=True)
class IBVSPIDOptions:
    """Options of :class:`IBVSPID` (see the module docstring)."""

    discretization: str = DEFAULT_METHOD
    invalid_policy: str = "hold"
    decay_tau_s: float = 0.05
    lost_timeout_s: float = 0.5
    raise_on_lost: bool = True
    anti_windup: bool = False
    tau_max_Nm: tuple[float, ...] = ()
    gravity_compensation: bool = False
    damping_threshold: float = DEFAULT_DAMPING_THRESHOLD

    def __post_init__(self) -> None:
        check_choice("discretization", self.discretization, METHODS)
        check_choice("invalid_policy", self.invalid_policy, POLICIES)
        check_positive("decay_tau_s", self.decay_tau_s)
        check_positive("lost_timeout_s", self.lost_timeout_s)
        check_nonnegative("damping_threshold", self.damping_threshold)
        for i, t in enumerate(self.tau_max_Nm):
            check_positive(f"tau_max_Nm[{i}]", t)
        if self.anti_windup and not self.tau_max_Nm:
            raise ParameterError("anti_windup = True is not allowed without tau_max_Nm (the torque limits)")


def check_handedness(estimate: PlanarCamera, true_camera: PlanarCamera) -> None:
    """Refuse an estimate whose image handedness differs from the camera's."""
    if estimate.handedness != true_camera.handedness:
        raise ConfigurationRefused(
            f"camera estimate handedness = {estimate.handedness} differs from the camera's "
            f"{true_camera.handedness}: with a mirrored R̂ the IBVS loop diverges for every rotation "
            "estimate (the image handedness F enters R̂ = R(θ̂)F̂); give the controller an estimate with the "
            "camera's handedness")


class IBVSPID:
    """IBVS-PID controller implementing :class:`vservo.interfaces.Controller`.

    Parameters
    ----------
    gains : IBVSPIDGains
    model
        Robot model: ``actuation_jacobian(q) → S (n_active, 2)``; ``gravity(q)``
        when gravity compensation is on.
    camera_estimate : PlanarCamera
        The controller's estimate of the camera (only ``R̂ = R(θ̂)F̂`` is used).
    reference
        Image reference with ``reset()`` and ``xy(t_s) → (u, v)`` [px]
        (:mod:`vservo.references`).
    control_dt_s : float
        Control period [s].
    frame_period_s : float, optional
        Camera period [s] (the lead filter's update period); default ``control_dt_s``.
    options : IBVSPIDOptions
    true_camera : PlanarCamera, optional
        If given, a mismatched handedness is refused here (ConfigurationRefused).
    """

    log_columns = ("u_ref_px", "v_ref_px", "Y1_px", "Y2_px", "vt1", "vt2", "intY1_px_s", "intY2_px_s",
                   "ux_N", "uy_N", "sigma_min_S", "damped", "meas_valid")

    def __init__(self, gains: IBVSPIDGains, model, camera_estimate: PlanarCamera, reference, *,
                 control_dt_s: float = 1e-3, frame_period_s: float | None = None,
                 options: IBVSPIDOptions = IBVSPIDOptions(), true_camera: PlanarCamera | None = None):
        if not isinstance(gains, IBVSPIDGains):
            raise ParameterError(f"gains = {gains!r} is not allowed: expected IBVSPIDGains")
        if not isinstance(camera_estimate, PlanarCamera):
            raise ParameterError(f"camera_estimate = {camera_estimate!r} is not allowed: expected PlanarCamera")
        self.gains = gains
        self.model = model
        self.camera_estimate = camera_estimate
        self.reference = reference
        self.control_dt_s = check_positive("control_dt_s", control_dt_s)
        self.frame_period_s = self.control_dt_s if frame_period_s is None else check_positive(
            "frame_period_s", frame_period_s)
        self.options = options
        if true_camera is not None:
            check_handedness(camera_estimate, true_camera)
        n = int(getattr(model, "n_active", 0) or 0)
        if options.tau_max_Nm and n and len(options.tau_max_Nm) != n:
            raise ParameterError(f"tau_max_Nm has {len(options.tau_max_Nm)} entries: expected n_active = {n}")
        Rh = camera_estimate.R_hat
        # Y = R̂ᵀ e: Y1 = r00 e1 + r10 e2, Y2 = r01 e1 + r11 e2
        self._r = (float(Rh[0, 0]), float(Rh[1, 0]), float(Rh[0, 1]), float(Rh[1, 1]))
        a2 = gains.a * gains.a
        self._g1, self._g2, self._g3 = gains.k1 * a2, gains.k2 * a2, gains.k3 * a2
        self.filter = LeadFilter(gains.a, self.frame_period_s, options.discretization)
        self._tau_max = tuple(float(t) for t in options.tau_max_Nm)
        # plain-float fast paths of the robot model when it has them (robots.three_rrr, five_bar)
        self._rows = fast_method(model, "actuation_rows", "actuation_jacobian") or (
            lambda q: np.asarray(self.model.actuation_jacobian(q), dtype=float).tolist())
        self._gravity = fast_method(model, "gravity_floats", "gravity") or (
            lambda q: [float(g) for g in np.asarray(self.model.gravity(q), dtype=float)])
        self.reset()

    # ------------------------------------------------------------------ protocol
    def reset(self) -> None:
        self.filter.reset()
        if hasattr(self.reference, "reset"):
            self.reference.reset()
        self._X = None              # last valid feature (u, v) [px]
        self._new_frame = False
        self._restart = True        # start the lead filter at rest on the next valid frame (first, after a gap)
        self._last_valid_t = None
        self._invalid_since = None  # arrival time of the first invalid frame of the current gap
        self._t0 = None
        self._vt = (0.0, 0.0)
        self._I = (0.0, 0.0)
        self._u_last = (0.0, 0.0)
        self._u_at_gap = (0.0, 0.0)
        self.lost = False
        self.lost_reason = ""
        self.n_invalid = 0
        self._log = (math.nan,) * len(self.log_columns)

    def measure(self, t_s: float, m: Measurement) -> None:
        """Store a frame's feature (valid) or start/continue an invalid gap."""
        uv = m.uv_px
        ok = bool(m.valid)
        if ok:
            u, v = float(uv[0]), float(uv[1])
            ok = math.isfinite(u) and math.isfinite(v)
        if ok:
            self._X = (u, v)
            self._new_frame = True
            self._last_valid_t = t_s
            if self._invalid_since is not None:
                self._restart = True  # the first valid frame after a gap: never difference across it
            self._invalid_since = None
        else:
            self.n_invalid += 1
            if self._invalid_since is None:
                self._invalid_since = t_s
                self._u_at_gap = self._u_last

    def step(self, t_s: float, q, qd) -> np.ndarray:
        """Actuator torques [N·m] at the control tick ``t_s``."""
        if self._t0 is None:
            self._t0 = t_s
        ref = self.reference.xy(t_s)
        since = self._t0 if self._last_valid_t is None else self._last_valid_t
        if t_s - since > self.options.lost_timeout_s + 1e-12:
            self.lost = True
            self.lost_reason = (f"no valid frame for {t_s - since:.3f} s (lost_timeout_s = "
                                f"{self.options.lost_timeout_s} s)")
            if self.options.raise_on_lost:
                raise TrackingLost(self.lost_reason)
        opts = self.options
        gap = self._invalid_since is not None
        rows = self._rows(q)
        n = len(rows)
        if self._X is None or (gap and opts.invalid_policy == "stop"):
            Y1 = Y2 = math.nan
            if self._X is not None:
                Y1, Y2 = self._error(ref)
            self._u_last = (0.0, 0.0)
            _, smin, damped = torque_map_rows(rows, 0.0, 0.0, opts.damping_threshold)
            tau = [0.0] * n
            if opts.gravity_compensation and self._X is None:
                tau = list(self._gravity(q))
            self._log = (ref[0], ref[1], Y1, Y2, self._vt[0], self._vt[1], self._I[0], self._I[1], 0.0, 0.0,
                         smin, float(damped), 0.0 if gap or self._X is None else 1.0)
            return np.array(tau, dtype=float)
        Y1, Y2 = self._error(ref)
        I_prev = self._I
        if not gap:
            if self._new_frame:
                if self._restart:  # the first frame, or the first after a gap: at rest, ϑ = 0, no kick
                    self.filter.reset((Y1, Y2))
                    self._restart = False
                self._vt = tuple(self.filter.step((Y1, Y2)))
                self._new_frame = False
            if self._g3 != 0.0:
                dt = self.control_dt_s
                self._I = (I_prev[0] + dt * Y1, I_prev[1] + dt * Y2)
        g1, g2, g3 = self._g1, self._g2, self._g3
        vt, I = self._vt, self._I
        if gap and opts.invalid_policy == "decay":
            f = math.exp(-(t_s - self._invalid_since) / opts.decay_tau_s)
            ux, uy = f * self._u_at_gap[0], f * self._u_at_gap[1]
        else:
            ux = g1 * Y1 + g2 * vt[0] + g3 * I[0]
            uy = g1 * Y2 + g2 * vt[1] + g3 * I[1]
        tau, smin, damped = torque_map_rows(rows, ux, uy, opts.damping_threshold)
        if opts.gravity_compensation:
            tau = [t + gi for t, gi in zip(tau, self._gravity(q))]
        if opts.anti_windup and self._I is not I_prev:  # the total torque is what saturates
            for t, tm in zip(tau, self._tau_max):
                if abs(t) > tm:
                    self._I = I_prev
                    break
        self._u_last = (ux, uy)
        self._log = (ref[0], ref[1], Y1, Y2, vt[0], vt[1], self._I[0], self._I[1], ux, uy, smin, float(damped),
                     0.0 if gap else 1.0)
        return np.array(tau)

    def log_values(self) -> tuple[float, ...]:
        return self._log

    # ------------------------------------------------------------------ helpers
    def _error(self, ref) -> tuple[float, float]:
        e1 = ref[0] - self._X[0]
        e2 = ref[1] - self._X[1]
        r00, r10, r01, r11 = self._r
        return r00 * e1 + r10 * e2, r01 * e1 + r11 * e2

    @property
    def integral(self) -> np.ndarray:
        """``∫Y dt`` [px·s]."""
        return np.array(self._I)

    @property
    def velocity_estimate(self) -> np.ndarray:
        """The held lead-filter output ``ϑ`` [px/s²]."""
        return np.array(self._vt)
