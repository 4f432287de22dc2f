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

Lost marker: blind time, policies and the safe stop
---------------------------------------------------
The tracker never invents a measurement; neither does this law.  The
controller is *tracking* from its first valid frame on.  The first invalid
frame makes it *blind*; it is tracking again only after
``reacquire_frames`` (N, default 3) **consecutive** valid frames, so a valid
frame now and then (salt-and-pepper noise, 90 % dropped frames) does not
restore it.  While blind:

* the integral is frozen; valid frames still update the feature and run the
  lead filter, which restarts at rest (ϑ = 0) on the first valid frame after
  invalid ones instead of differencing across the gap — after reacquisition
  its output is that of a fresh filter started N − 1 frames earlier;
* the policy ``invalid_policy`` decides the torque (``t_b`` = time since the
  first invalid frame of the blind period, ``D`` = ``brake_damping_Nms_per_rad``,
  ``q̇`` = the encoder rates the controller is given, ``g(q)`` the gravity
  torques when ``gravity_compensation`` is on):

  ``"hold"`` (default)
      the law on the last valid feature (ϑ held between frames, integral
      frozen), its force faded, ``u = φ (k₁a²Y + k₂a²ϑ + k₃a²∫Y)``,
      plus joint damping: ``τ = (Sᵀ)†u − D q̇ + g(q)``;
  ``"decay"``
      the force at the start of the blind period decays,
      ``u = e^{−t_b/τ_d} u(t_gap)``; ``τ = (Sᵀ)†u − D q̇ + g(q)``;
  ``"brake"``
      no visual force, the robot brakes on its encoders: ``τ = −D q̇ + g(q)``;
  ``"stop"``
      zero torque (no gravity compensation either);

  with ``τ_d`` = ``decay_tau_s``.  Under no policy does the controller keep
  pushing with the force it had when the marker was lost.
* Once tracking is re-established (at ``t_r``) the visual force fades back in
  and the brake fades out: ``u = φ u_law``, ``τ = (Sᵀ)†u − (1 − φ) D q̇ + g(q)``
  with ``φ = 1 − (1 − φ_r) e^{−(t − t_r)/τ_d}`` (``φ_r`` the weight the blind
  period had reached, 0 after a timeout), so a short re-acquisition with a
  large error and a just-restarted filter gives no kick.  ``hold`` fades its
  force the same way: ``φ = φ₀ e^{−t_b/τ_d}`` (``φ₀`` = 1 unless the blind
  period began during a fade-in).
* The lost clock runs from the last valid frame before the blind period (or
  from the first tick if no frame was ever valid) until tracking is
  re-established.  When it exceeds ``lost_timeout_s``, ``lost`` is set and,
  with ``raise_on_lost`` (default), :class:`vsbase.errors.TrackingLost` is
  raised from :meth:`IBVSPID.step` — the runner then stops with zero torque,
  an ``error`` event and exit code 4.  With ``raise_on_lost = False`` the
  controller stops safely itself: zero torque under ``"stop"``, the brake
  ``τ = −D q̇ + g(q)`` under the other policies, until tracking is
  re-established (``lost`` is then cleared).

The log's ``meas_valid`` is 0 during a stretch of invalid frames, and
``tracking`` is 1 only while tracking is established.

Options: conditional-integration anti-windup (an increment is discarded at a
tick whose commanded torque exceeds ``tau_max_Nm`` on some joint); gravity
compensation ``τ += model.gravity(q)`` (five-bar); ``damping_threshold`` ε
[rad/m], the damped pseudo-inverse below ``σ_min(S) = ε`` (default 0: the exact
map, a singular S raises :class:`vsbase.errors.SingularConfiguration`; see
:mod:`vservo.torque_map`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vsbase.actuators import saturates
from vsbase.errors import ConfigurationRefused, ParameterError, TrackingLost
from vsbase.measurement import Measurement
from vsbase.params import check_choice, check_int, check_nonnegative, check_positive
from vsbase.planar import PlanarCamera
from vservo.filters import DEFAULT_METHOD, METHODS, LeadFilter
from vservo.torque_map import DEFAULT_DAMPING_THRESHOLD, torque_map_rows

__all__ = [
    "POLICIES", "IBVSPIDGains", "IBVSPIDOptions", "lost_too_long", "same_handedness", "check_handedness", "IBVSPID"
]

POLICIES = ("hold", "decay", "stop", "brake")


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
    """Options of :class:`IBVSPID` (see the module docstring for the lost-marker policies).

    Parameters
    ----------
    discretization : {"zoh_mean", "zoh", "tustin"}
        The lead filter's discretisation (:mod:`vservo.filters`).
    invalid_policy : {"hold", "decay", "stop", "brake"}
        What the law does while blind.
    decay_tau_s : float
        τ_d [s], > 0: time constant of the fading force under ``hold`` and ``decay``.
    lost_timeout_s : float
        [s], > 0: blind for longer than this stops the run (TrackingLost).
    reacquire_frames : int
        N ≥ 1: consecutive valid frames that re-establish tracking after a gap.
    brake_damping_Nms_per_rad : float
        D [N·m·s/rad] (per actuated joint; [N·s/m] for a prismatic one), ≥ 0: the
        joint damping ``−D q̇`` applied while blind (``hold``, ``decay``, ``brake``)
        and after the timeout without ``raise_on_lost``.  The default 0.2 gives
        the 3-RRR of the square experiment (σ(S) ≈ 8–12 rad/m, task mass ≈ 0.22 kg)
        a Cartesian damping ``D SᵀS`` of 13–29 N·s/m, a braking time constant of
        8–17 ms (≥ 8 control periods: the brake on differenced encoders is stable).
    raise_on_lost : bool
        Raise TrackingLost at the timeout (default) or stop safely (see above).
    anti_windup : bool
        Conditional integration against ``tau_max_Nm``.
    tau_max_Nm : tuple of float
        Actuator limits [N·m] (one per actuated joint), required by ``anti_windup``.
    gravity_compensation : bool
        ``τ += model.gravity(q)``.
    damping_threshold : float
        ε [rad/m], ≥ 0: the torque map is damped below ``σ_min(S) = ε``
        (default 0: never, the exact pseudo-inverse; :mod:`vservo.torque_map`).
    """

    discretization: str = DEFAULT_METHOD
    invalid_policy: str = "hold"
    decay_tau_s: float = 0.05
    lost_timeout_s: float = 0.5
    reacquire_frames: int = 3
    brake_damping_Nms_per_rad: float = 0.2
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
        check_int("reacquire_frames", self.reacquire_frames, 1, 1000)
        check_nonnegative("brake_damping_Nms_per_rad", self.brake_damping_Nms_per_rad)
        check_nonnegative("damping_threshold", self.damping_threshold)
        for i, t in enumerate(self.tau_max_Nm):
            check_positive(f"tau_max_Nm[{i}]", t)
        if self.anti_windup and not self.tau_max_Nm:
            raise ParameterError("anti_windup = True is not allowed without tau_max_Nm (the torque limits)")


def lost_too_long(t_s: float, since_s: float, lost_timeout_s: float) -> bool:
    """The lost-marker watchdog: blind at ``t_s`` [s] for longer than ``lost_timeout_s`` [s] since ``since_s``.

    ``t_s − since_s > lost_timeout_s`` with a 1e-9 s allowance for the float
    control grid (a timeout that is a whole number of ticks fires on that tick,
    not one early).  ``since_s`` is the last valid frame (or the first tick when
    there has been none).  Used by :class:`IBVSPID` and by the environments'
    :class:`vservo.envs.ExternalAction`.
    """
    return t_s - since_s > lost_timeout_s + 1e-9


def same_handedness(estimate: PlanarCamera, true_camera: PlanarCamera) -> bool:
    """The handedness rule: the estimate's image handedness ``F̂`` equals the camera's ``F``.

    With a mirrored ``R̂ = R(θ̂)F̂`` the IBVS loop diverges for every rotation
    estimate, so a mismatch is refused (:func:`check_handedness`) and is a failed
    condition of the certificate (:mod:`vservo.certificate_search`).
    """
    return estimate.handedness == true_camera.handedness


def check_handedness(estimate: PlanarCamera, true_camera: PlanarCamera, *, key: str | None = None,
                     certificate: object | None = None) -> None:
    """Refuse an estimate whose image handedness differs from the camera's (:func:`same_handedness`).

    Parameters
    ----------
    key : str, optional
        The configuration setting that asked for the mismatch, put first in the message
        (``"camera.handedness_error = true"``).
    certificate : optional
        The certificate computed for the run, carried by the error (the report shows it).

    Raises
    ------
    ConfigurationRefused
    """
    if not same_handedness(estimate, true_camera):
        raise ConfigurationRefused(
            f"{key + ': ' if key else ''}camera estimate handedness = {estimate.handedness} differs from the "
            f"camera's {true_camera.handedness}: with a mirrored R̂ the IBVS loop diverges for every rotation "
            "estimate (the image handedness F enters R̂ = R(θ̂)F̂); give the controller an estimate with the "
            "camera's handedness", certificate=certificate)


class IBVSPID:
    """IBVS-PID controller implementing :class:`vservo.contracts.Controller`.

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
                   "ux_N", "uy_N", "sigma_min_S", "damped", "meas_valid", "tracking")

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
        # the model's plain-float members (RobotModel contract); gravity_floats only with gravity compensation
        self._rows = model.actuation_rows
        self._gravity = model.gravity_floats if options.gravity_compensation else None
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
        self._invalid_since = None  # arrival time of the first invalid frame of the current invalid stretch
        self._tracking = False      # tracking established (from the first valid frame; after a gap: N in a row)
        self._run = 0               # consecutive valid frames while blind
        self._clock0 = None         # start of the lost clock (the last valid frame before the blind period)
        self._blind_t = None        # arrival of the first invalid frame of the blind period (fading starts)
        self._phi_out = 1.0         # the visual force's weight φ when the blind period began
        self._fade_in = None        # (t_reacquired, φ then) while the force fades back in, else None
        self._t0 = None
        self._vt = (0.0, 0.0)
        self._I = (0.0, 0.0)
        self._u_last = (0.0, 0.0)
        self._u_at_gap = (0.0, 0.0)
        self.lost = False
        self.lost_reason = ""
        self.n_invalid = 0
        self._log = (math.nan,) * len(self.log_columns)

    @property
    def tracking(self) -> bool:
        """True while tracking is established (see the module docstring)."""
        return self._tracking

    def measure(self, t_s: float, m: Measurement) -> None:
        """Store a frame's feature (valid), or start/continue a blind period (invalid)."""
        uv = m.uv_px
        ok = bool(m.valid)
        if ok:
            u, v = float(uv[0]), float(uv[1])
            ok = math.isfinite(u) and math.isfinite(v)
        if ok:
            first = self._X is None
            self._X = (u, v)
            self._new_frame = True
            self._last_valid_t = t_s
            if self._invalid_since is not None:
                self._restart = True  # the first valid frame after invalid ones: never difference across them
                self._invalid_since = None
            if first and not self._tracking and self._blind_t is None:
                self._tracking = True  # the very first frame: nothing to re-acquire
            elif not self._tracking:
                self._run += 1
                if self._run >= self.options.reacquire_frames:
                    self._fade_in = (t_s, 0.0 if self.lost else self._weight(t_s))  # the blind weight reached
                    self._tracking = True
                    self.lost = False
                    self.lost_reason = ""
        else:
            self.n_invalid += 1
            self._run = 0
            if self._invalid_since is None:
                self._invalid_since = t_s
            if self._tracking:
                self._phi_out = self._weight(t_s)
                self._tracking = False
                self._fade_in = None
                self._clock0 = self._last_valid_t
                self._blind_t = t_s
                self._u_at_gap = self._u_last
            elif self._blind_t is None:
                self._blind_t = t_s

    def step(self, t_s: float, q, qd) -> np.ndarray:
        """Actuator torques [N·m] at the control tick ``t_s``."""
        if self._t0 is None:
            self._t0 = t_s
        ref = self.reference.xy(t_s)
        opts = self.options
        rows = self._rows(q)
        if self._tracking:
            Y1, Y2 = self._error(ref)
            self._filter_frame(Y1, Y2)
            I_prev = self._I
            if self._g3 != 0.0:
                dt = self.control_dt_s
                self._I = (I_prev[0] + dt * Y1, I_prev[1] + dt * Y2)
            vt, I = self._vt, self._I
            ux = self._g1 * Y1 + self._g2 * vt[0] + self._g3 * I[0]
            uy = self._g1 * Y2 + self._g2 * vt[1] + self._g3 * I[1]
            if self._fade_in is None:
                tau, smin, damped = torque_map_rows(rows, ux, uy, opts.damping_threshold)
            else:  # just re-acquired: the force fades back in, the brake fades out
                phi = self._weight(t_s)
                ux, uy = phi * ux, phi * uy
                tau, smin, damped = torque_map_rows(rows, ux, uy, opts.damping_threshold)
                D = (1.0 - phi) * opts.brake_damping_Nms_per_rad
                tau = [t - D * w for t, w in zip(tau, qd)]
                if phi > 1.0 - 1e-9:
                    self._fade_in = None
            if opts.gravity_compensation:
                tau = [t + gi for t, gi in zip(tau, self._gravity(q))]
            if opts.anti_windup and self._I is not I_prev:  # the total torque is what saturates
                if saturates(tau, self._tau_max):
                    self._I = I_prev
            self._u_last = (ux, uy)
            # meas_valid = 1: tracking implies that the last frame was valid (an invalid one ends tracking)
            self._log = (ref[0], ref[1], Y1, Y2, vt[0], vt[1], self._I[0], self._I[1], ux, uy, smin,
                         float(damped), 1.0, 1.0)
            return np.array(tau, dtype=float)   # float64 also for float32 rates (the fade-in's −D q̇ terms)
        return np.array(self._blind_step(t_s, ref, rows, q, qd), dtype=float)

    def log_values(self) -> tuple[float, ...]:
        return self._log

    # ------------------------------------------------------------------ while blind
    def _filter_frame(self, Y1: float, Y2: float) -> None:
        """Run the lead filter once on a new valid frame (restarting it at rest after a gap)."""
        if self._new_frame:
            if self._restart:  # the first frame, or the first after a gap: at rest, ϑ = 0, no kick
                self.filter.reset((Y1, Y2))
                self._restart = False
            self._vt = self.filter.step((Y1, Y2))
            self._new_frame = False

    def _blind_step(self, t_s: float, ref, rows, q, qd) -> list[float]:
        """The torques while tracking is not established (no frame yet, or blind); see the module docstring."""
        opts = self.options
        policy = opts.invalid_policy
        since = self._t0 if self._clock0 is None else self._clock0
        if lost_too_long(t_s, since, opts.lost_timeout_s):
            self.lost = True
            self.lost_reason = (f"tracking not re-established for {t_s - since:.3f} s (lost_timeout_s = "
                                f"{opts.lost_timeout_s} s, reacquire_frames = {opts.reacquire_frames})")
            if opts.raise_on_lost:
                raise TrackingLost(self.lost_reason)
        Y1 = Y2 = math.nan
        if self._X is not None:
            Y1, Y2 = self._error(ref)
            self._filter_frame(Y1, Y2)
        ux = uy = 0.0
        if self._X is not None and not self.lost and policy in ("hold", "decay"):
            if policy == "decay":
                f = math.exp(-(t_s - self._blind_t) / opts.decay_tau_s)
                ux, uy = f * self._u_at_gap[0], f * self._u_at_gap[1]
            else:
                f = self._weight(t_s)
                vt, I = self._vt, self._I
                ux = f * (self._g1 * Y1 + self._g2 * vt[0] + self._g3 * I[0])
                uy = f * (self._g1 * Y2 + self._g2 * vt[1] + self._g3 * I[1])
        tau, smin, damped = torque_map_rows(rows, ux, uy, opts.damping_threshold)
        if policy == "stop":
            tau = [0.0] * len(rows)
        elif self._X is not None:  # blind: brake on the encoders (never before the first frame: at rest)
            D = opts.brake_damping_Nms_per_rad
            tau = [t - D * w for t, w in zip(tau, qd)]
        if opts.gravity_compensation and (policy != "stop" or self._X is None):
            tau = [t + gi for t, gi in zip(tau, self._gravity(q))]
        self._u_last = (ux, uy)
        self._log = (ref[0], ref[1], Y1, Y2, self._vt[0], self._vt[1], self._I[0], self._I[1], ux, uy, smin,
                     float(damped), 0.0 if self._invalid_since is not None or self._X is None else 1.0, 0.0)
        return tau

    def _weight(self, t_s: float) -> float:
        """The visual force's weight φ(t) ∈ [0, 1]: 1 while tracking, ``φ₀ e^{−t_b/τ_d}`` while blind, and
        ``1 − (1 − φ_r) e^{−(t − t_r)/τ_d}`` after re-acquisition at ``t_r`` (see the module docstring)."""
        tau = self.options.decay_tau_s
        if self._tracking:
            if self._fade_in is None:
                return 1.0
            t_r, phi_r = self._fade_in
            return 1.0 - (1.0 - phi_r) * math.exp(-(t_s - t_r) / tau)
        # blind: _blind_t is set, since a law with a feature (_X) is not tracking only after an invalid frame
        return self._phi_out * math.exp(-(t_s - self._blind_t) / tau)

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
