"""Configuration tables shared by the experiments (frozen, validated dataclasses).

Each table is a TOML table of the run's ``config.toml`` and a prefix of the
``--set`` keys: ``camera.fps``, ``controller.k3``, ``reference.amplitude_px``,
``robot.friction``, ``faults.drop_prob`` ...  Every value is checked where it
is defined, and the message names the dotted key, the value and what is
allowed (CLI exit 2); relations between tables (a frame period that is not a
multiple of ``physics_dt_s``, ...) are checked by the experiment's own
configuration (:func:`check_timing`), and errors raised deeper in a builder
are re-worded to the key the user set (:func:`config_keys`).

Fault policies
--------------
What a run does when something goes wrong, and what it records (``events`` in
``summary.json`` and ``events.csv``, columns ``t_s,kind,detail``):

* **Invalid configuration** (a value out of range, an unknown key, a period
  that is not a multiple of ``physics_dt_s``, a marker the tracker cannot see
  at this scale, ...): refused before anything runs or is written; exit 2.
* **Reference or trajectory outside the image, outside the workspace or near
  a singularity** (``cond(S) > 1e3`` / ``cond(J⁻¹) > 1e3`` at any of its
  points): refused at configure time; exit 2.
* **Not certified** by the stability certificate: refused (``config.toml`` and
  ``summary.json`` only, status ``refused``); exit 3 (``--uncertified`` runs it
  anyway).  A controller whose image handedness differs from the camera's is
  refused the same way, even with ``--uncertified`` (it always diverges).
* **Interrupted** (Ctrl-C): the log up to that tick, an ``interrupted`` event,
  status ``fault`` (``RunInterrupted``), no figures, exit 130.  While the
  results are being written the interruption waits until they are complete
  (then exit 130).  A sweep stops its running points the same way, starts no
  new one, and marks each row of ``sweep.csv`` ``finished``, ``interrupted``
  or ``not run`` (:mod:`vservo.sweep`).
* **Marker lost** (occlusion, out of view, dropped frame, a blob too small /
  too large / on the border, noise): the tracker reports the frame invalid,
  never a guessed position; the controller follows
  ``controller.invalid_policy`` — ``hold`` (last valid feature, lead filter
  and integral frozen), ``decay`` (the Cartesian force decays as
  ``exp(−t/controller.decay_tau_s)``, integral frozen) or ``stop`` (zero
  torque) — and the run records ``marker_lost`` (detail: the tracker's
  reason) and ``marker_found``; ``invalid_frames`` counts them.  The first
  valid frame after a gap restarts the lead filter (it never differences
  across the gap).
* **Lost for longer than** ``controller.lost_timeout_s`` (from the last valid
  frame): :class:`~vsbase.errors.TrackingLost`; the run stops at that control
  tick — no torque is commanded from then on — with status ``fault``, an
  ``error`` event, the log up to the stop, and exit 4.
* **Left the safety region** (``safety.radius_m``, :class:`SafetyConfig`):
  the end-effector further than the radius from its start — a run-away, for
  instance under a fault that starves the controller of frames.  Checked at
  every control tick before the controller acts; the run stops at that tick
  (:class:`~vsbase.errors.LeftSafeRegion`) with a ``left_safe_region`` event,
  an ``error`` event, the log up to the stop, status ``fault``, and exit 4.
  The region is checked at configure time to be reachable and
  well-conditioned everywhere (``cond(S) ≤ 1e3``) and to hold the
  reference (else exit 2), so the fence always trips before the model could
  fail: a model error during a run (``UnreachablePoint``, a singular ``S``)
  is a bug to report, never the normal end of a fault.
* **Singularity reached at run time** (:class:`~vsbase.errors.SingularConfiguration`
  from the model, or any other lab error the model raises mid-run, such as
  joint angles no longer consistent with the closed chain) and **plant
  divergence** (non-finite state or torque, a loop-closure gap above
  ``max_loop_gap_m``: :class:`~vsbase.errors.SimulationDiverged`): the same
  stop — ``error`` event, log kept, exit 4.
* **Torque saturation**: torques are clipped at the actuator limit, the
  ``saturated`` column and ``saturated_fraction`` count the ticks, events
  ``saturation_start`` / ``saturation_end``; with ``controller.anti_windup``
  the integral is frozen while saturated.  Not a fault: exit 0.
* **Injected camera faults** (:class:`FaultConfig`, all off by default):
  dropped frames, one occlusion window, salt-and-pepper pixels and latency
  jitter go through the same paths as real ones (invalid frames, events).
  The certificate checks the nominal latency only; a note says so when
  jitter is on.  ``--video`` with ``camera.render = false`` writes no video
  (a note says so) rather than an empty one.
* **Recorded video** (``vservo replay``): a missing, empty, truncated or
  undecodable file, a folder without images, a sidecar whose timestamps
  repeat or go backwards, frame numbers that repeat or go backwards in a
  folder, frames that change size: FrameSourceError naming the path; exit 2.
  A frame the tracker cannot use is written to ``features.csv`` with
  ``valid = 0`` and its reason.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass

from vsbase.errors import ParameterError
from vsbase.params import (
    check_choice,
    check_finite,
    check_frame_rate,
    check_int,
    check_multiple,
    check_nonnegative,
    check_positive,
    check_range,
    exposure_fits,
)
from vservo import registry
from vservo.filters import METHODS
from vservo.ibvs import POLICIES, IBVSPIDGains, IBVSPIDOptions
from vservo.references import SquareWaveParams, SquareWaveReference

__all__ = [
    "MAX_DURATION_S", "MAX_SEED", "check_kind", "check_law", "check_common", "check_timing", "robot_model",
    "config_keys", "CameraConfig", "IBVSConfig", "CTCConfig", "SquareReferenceConfig", "RobotConfig", "FaultConfig",
    "SafetyConfig"
]

#: longest run [s] (the log is preallocated: 1 h at 1 kHz is about 1 GB)
MAX_DURATION_S = 3600.0
#: largest seed (numpy accepts any non-negative integer; this keeps config.toml portable)
MAX_SEED = 2**63 - 1


def check_kind(kind: str) -> None:
    """``robot.kind``: a name (whether it is registered is checked when the configuration is resolved)."""
    if not isinstance(kind, str) or not kind:
        raise ParameterError(f"robot.kind = {kind!r} is not allowed: expected the name of a registered robot "
                             "(see `vservo list`)")


def check_law(law: str) -> None:
    """``controller.law``: a name (whether it is registered is checked when the configuration is resolved)."""
    if not isinstance(law, str) or not law:
        raise ParameterError(f"controller.law = {law!r} is not allowed: expected the name of a registered "
                             "controller (see `vservo list`)")


def check_common(duration_s: float, seed: int, physics_dt_s: float, control_dt_s: float) -> None:
    """Top-level keys every experiment has: ``duration_s``, ``seed``, ``physics_dt_s``, ``control_dt_s``."""
    check_range("duration_s", duration_s, 0.0, MAX_DURATION_S, lo_open=True)
    check_int("seed", seed, 0, MAX_SEED)
    check_range("physics_dt_s", physics_dt_s, 0.0, 0.01, lo_open=True)
    check_range("control_dt_s", control_dt_s, 0.0, 1.0, lo_open=True)
    check_multiple("control_dt_s", control_dt_s, physics_dt_s)
    check_multiple("duration_s", duration_s, physics_dt_s)


def _nearby_fps(fps: float, physics_dt_s: float) -> str:
    k = max(1, round(1.0 / (fps * physics_dt_s)))
    options = [1.0 / (j * physics_dt_s) for j in (k - 1, k, k + 1) if j >= 1]
    return ", ".join(f"{f:.12g}" for f in options)


def check_timing(physics_dt_s: float, camera: CameraConfig, faults: FaultConfig | None = None) -> None:
    """Camera periods against the physics tick, with the dotted keys the user sets."""
    period = 1.0 / camera.fps
    n = period / physics_dt_s
    if round(n) < 1 or abs(n - round(n)) > 1e-9 * max(1.0, n):
        raise ParameterError(
            f"camera.fps = {camera.fps!r} is not allowed: the frame period 1/fps = {period:.6g} s must be a "
            f"positive integer multiple of physics_dt_s = {physics_dt_s!r} s (it is {n:.6g} times it); "
            f"nearby allowed values: {_nearby_fps(camera.fps, physics_dt_s)}")
    if camera.exposure_s > 0.0:
        check_multiple("camera.exposure_s", camera.exposure_s, physics_dt_s)
    if faults is not None and faults.latency_jitter_s > 0.0:
        check_multiple("faults.latency_jitter_s", faults.latency_jitter_s, physics_dt_s)


def robot_model(robot_cfg, params):
    """The model of the registered robot ``robot_cfg.kind`` with ``params``; with ``robot.friction`` on,
    its joint friction is ``robot``'s (the parameter set must have ``viscous_Nms`` and ``coulomb_Nm``)."""
    if robot_cfg.friction:
        names = {f.name for f in dataclasses.fields(params)}
        if not {"viscous_Nms", "coulomb_Nm"} <= names:
            raise ParameterError(f"robot.friction = true is not allowed with robot.kind = {robot_cfg.kind!r}: "
                                 "its parameters (the model table) have no viscous_Nms and coulomb_Nm")
        params = dataclasses.replace(params, viscous_Nms=robot_cfg.viscous_Nms, coulomb_Nm=robot_cfg.coulomb_Nm)
    return registry.robot(robot_cfg.kind).model(params)


@contextlib.contextmanager
def config_keys(names: Mapping[str, str], context: str = "") -> Iterator[None]:
    """Re-word a ParameterError raised deep in a builder so that it names the user's dotted key.

    ``names`` maps the builder's bare names (``"exposure_s"``, ``"camera frame
    period (1/fps)"``) to the configuration keys.  The error's ``key`` field
    (:class:`vsbase.errors.ParameterError`, set by the :mod:`vsbase.params`
    checkers) picks the entry; an error without one (or with an indexed key such
    as ``tau_max_Nm[0]``) is matched by the bare name its message starts with.
    The message then names the dotted key instead of the bare name and the new
    error carries it as ``key``; any other message gets the prefix ``context``.
    """
    try:
        yield
    except ParameterError as exc:
        msg, key = str(exc), exc.key
        bare = key if key in names else None
        if bare is None:   # no key, or an indexed one (``x[0]``): the name the message starts with
            bare = next((b for b in names if msg.startswith(b + " ") or msg.startswith(b + "[")), None)
        if bare is not None and msg.startswith(bare):
            msg, key = names[bare] + msg[len(bare):], names[bare]
        elif context and not msg.startswith(context):
            msg = f"{context}: {msg}"
        try:
            new = type(exc)(msg, key=key)
        except Exception:  # noqa: BLE001 - an exotic subclass: keep the class, plain ParameterError
            new = ParameterError(msg, key=key)
        raise new from None


@dataclass(frozen=True)
class CameraConfig:
    """The synthetic camera looking at the robot plane (seed 001: a Dalsa CA-D1-128A, 128×128).

    Attributes
    ----------
    fps : float
        Frame rate [1/s]; the frame period must be a multiple of ``physics_dt_s``.
    latency_frames : int
        Capture-to-controller delay in frame periods (``latency_s = latency_frames / fps``).
    exposure_s : float
        Exposure time [s] (motion blur over it), <= the frame period.
    scale_px_per_m : float
        Planar scale ``h = f/Z`` [px/m] (chosen so the paper's gains are certified).
    height_m : float
        Camera distance ``Z`` to the plane [m] (sets ``f = h·Z`` of the pinhole).
    rotation_deg : float
        Rotation ``θ`` about the optical axis [deg].
    rotation_error_deg : float
        Error of the controller's estimate, ``θ̂ − θ`` [deg].
    handedness_error : bool
        The controller assumes the wrong image handedness (refused at configure time).
    width_px, height_px : int
        Image size [px].
    marker_radius_m : float
        End-effector marker radius [m].
    render : bool
        Render and track frames; false: the exact projection (ground truth).
    noise_std : float
        Gaussian sensor noise [grey levels].
    blur_samples : int
        Positions sampled over the exposure for motion blur.
    draw_links : bool
        Draw the robot's links (dim, below the tracker's threshold).
    tracker_median_px : int
        Median filter (0, 3 or 5 px) in the tracker before thresholding: 3 lets it
        see through salt-and-pepper noise (``faults.salt_pepper``).
    tracker_backend : {"compiled", "opencv"}
        Who labels the blobs and takes the centroid (:class:`camera.TrackerParams`):
        the compiled kernel, or OpenCV (the same results, 25 instead of 6 µs a frame).
    """

    fps: float = 500.0
    latency_frames: int = 1
    exposure_s: float = 1e-3
    scale_px_per_m: float = 1800.0
    height_m: float = 0.5
    rotation_deg: float = 30.0
    rotation_error_deg: float = 0.0
    handedness_error: bool = False
    width_px: int = 128
    height_px: int = 128
    marker_radius_m: float = 0.0025
    render: bool = True
    noise_std: float = 0.0
    blur_samples: int = 3
    draw_links: bool = True
    tracker_median_px: int = 0
    tracker_backend: str = "compiled"

    def __post_init__(self) -> None:
        check_frame_rate("camera.fps", self.fps)
        check_int("camera.latency_frames", self.latency_frames, 0, 100)
        check_nonnegative("camera.exposure_s", self.exposure_s)
        if not exposure_fits(self.exposure_s, self.fps):
            raise ParameterError(f"camera.exposure_s = {self.exposure_s!r} is not allowed with camera.fps = "
                                 f"{self.fps!r}: it must not exceed the frame period 1/fps = {1.0 / self.fps:g} s "
                                 "(lower camera.exposure_s or camera.fps)")
        check_positive("camera.scale_px_per_m", self.scale_px_per_m)
        check_positive("camera.height_m", self.height_m)
        check_range("camera.rotation_deg", self.rotation_deg, -360.0, 360.0)
        check_range("camera.rotation_error_deg", self.rotation_error_deg, -180.0, 180.0)
        check_int("camera.width_px", self.width_px, 16, 8192)
        check_int("camera.height_px", self.height_px, 16, 8192)
        check_positive("camera.marker_radius_m", self.marker_radius_m)
        check_range("camera.noise_std", self.noise_std, 0.0, 100.0)
        check_int("camera.blur_samples", self.blur_samples, 1, 64)
        check_choice("camera.tracker_median_px", self.tracker_median_px, (0, 3, 5))
        check_choice("camera.tracker_backend", self.tracker_backend, ("compiled", "opencv"))

    @property
    def latency_s(self) -> float:
        return self.latency_frames / self.fps


@dataclass(frozen=True)
class IBVSConfig:
    """IBVS-PID gains and options (seed 001's gains by default; units in :mod:`vservo.ibvs`).

    ``integral = false`` (or ``k3 = 0``) removes the integral action.
    ``invalid_policy`` (``hold``, ``decay``, ``brake``, ``stop``), ``decay_tau_s`` [s],
    ``lost_timeout_s`` [s], ``reacquire_frames`` (consecutive valid frames that end a
    gap) and ``brake_damping_Nms_per_rad`` (the joint damping while blind): what the
    law does without a valid measurement (the fault policies of :mod:`vservo.ibvs`).
    ``damping_threshold`` ε [rad/m] (the units of S): the torque map is damped only
    where σ_min(S) < ε (the log's ``sigma_min_S`` column shows where; default 0: the
    exact minimum-norm map everywhere, :mod:`vservo.torque_map`).
    ``law`` names the registered controller (:mod:`vservo.registry`): another law
    brings its own table.
    """

    # the gains and the law's options default to vservo.ibvs's (IBVSPIDGains, IBVSPIDOptions: one source)
    law: str = "ibvs_pid"
    a: float = IBVSPIDGains.a
    k1: float = IBVSPIDGains.k1
    k2: float = IBVSPIDGains.k2
    k3: float = IBVSPIDGains.k3
    integral: bool = True
    anti_windup: bool = True           #: on in the experiments (the law's own default is off)
    gravity_compensation: bool = IBVSPIDOptions.gravity_compensation
    invalid_policy: str = IBVSPIDOptions.invalid_policy
    lost_timeout_s: float = IBVSPIDOptions.lost_timeout_s
    decay_tau_s: float = IBVSPIDOptions.decay_tau_s
    reacquire_frames: int = IBVSPIDOptions.reacquire_frames
    brake_damping_Nms_per_rad: float = IBVSPIDOptions.brake_damping_Nms_per_rad
    damping_threshold: float = IBVSPIDOptions.damping_threshold
    discretization: str = IBVSPIDOptions.discretization

    def __post_init__(self) -> None:
        check_law(self.law)
        for name in ("a", "k1", "k2"):
            check_positive(f"controller.{name}", getattr(self, name))
        check_nonnegative("controller.k3", self.k3)
        check_choice("controller.invalid_policy", self.invalid_policy, POLICIES)
        check_range("controller.lost_timeout_s", self.lost_timeout_s, 0.0, MAX_DURATION_S, lo_open=True)
        check_range("controller.decay_tau_s", self.decay_tau_s, 0.0, MAX_DURATION_S, lo_open=True)
        check_int("controller.reacquire_frames", self.reacquire_frames, 1)
        check_nonnegative("controller.brake_damping_Nms_per_rad", self.brake_damping_Nms_per_rad)
        check_nonnegative("controller.damping_threshold", self.damping_threshold)
        check_choice("controller.discretization", self.discretization, METHODS)


@dataclass(frozen=True)
class CTCConfig:
    """Joint-space law and gains (``law = "pid"``: joint PID without the model, for comparison).

    ``gain_reading``: how the seed's printed gains fill the unset ``kp``, ``kv``:
    ``"as_printed"`` (Kp, Kv as printed) or ``"swapped"`` (Kp and Kv exchanged).
    Gains set explicitly are used as given.
    """

    law: str = "ctc"  #: a registered joint-space law (``ctc``, ``pid``, or one of yours)
    kp: float | None = None
    kv: float | None = None
    ki: float | None = None
    gain_reading: str = "as_printed"

    def __post_init__(self) -> None:
        check_law(self.law)
        check_choice("controller.gain_reading", self.gain_reading, ("as_printed", "swapped"))
        for name in ("kp", "kv"):
            if getattr(self, name) is not None:
                check_positive(f"controller.{name}", getattr(self, name))
        if self.ki is not None:
            check_nonnegative("controller.ki", self.ki)


@dataclass(frozen=True)
class SquareReferenceConfig:
    """Square-wave image references smoothed by ``D(s) = ω/(s + ω)`` (seed 001: 16 px, 0.2 Hz, ω = 20).

    The u wave starts with phase 0; ``phase_v_deg = 90`` delays the v wave a
    quarter period so the target visits the four corners of a square, one
    axis switching at a time (seed 001 does not state the phase).
    """

    amplitude_px: float = 16.0
    frequency_hz: float = 0.2
    phase_v_deg: float = 90.0
    prefilter_rad_s: float = 20.0

    def __post_init__(self) -> None:
        check_range("reference.amplitude_px", self.amplitude_px, 0.0, 1000.0)
        check_positive("reference.frequency_hz", self.frequency_hz)
        check_finite("reference.phase_v_deg", self.phase_v_deg)
        check_nonnegative("reference.prefilter_rad_s", self.prefilter_rad_s)

    def build(self, center_px, dt_s: float) -> SquareWaveReference:
        """The reference generator around ``center_px`` [px], stepped every ``dt_s`` [s]."""
        return SquareWaveReference(SquareWaveParams(
            center_px=(float(center_px[0]), float(center_px[1])),
            amplitude_px=(self.amplitude_px, self.amplitude_px),
            frequency_hz=(self.frequency_hz, self.frequency_hz),
            phase_rad=(0.0, math.radians(self.phase_v_deg)), prefilter_rad_s=self.prefilter_rad_s), dt_s=dt_s)


@dataclass(frozen=True)
class RobotConfig:
    """Plant options: joint friction and a constant end-effector disturbance.

    Friction ``τ_f = b·ω + c·tanh(ω/ω_s)`` acts on the active joints when
    ``friction`` is on; ``disturbance_N`` [N] (world frame) acts on the
    end-effector from t = 0 when ``disturbance`` is on.  The magnitudes are
    ours: neither seed gives them.  ``kind`` names the registered robot
    (:mod:`vservo.registry`; its parameters are the ``model`` table).
    """

    kind: str = "three_rrr"
    friction: bool = False
    viscous_Nms: float = 0.002
    coulomb_Nm: float = 0.005
    disturbance: bool = False
    disturbance_N: tuple[float, float] = (0.5, -0.3)

    def __post_init__(self) -> None:
        check_kind(self.kind)
        check_nonnegative("robot.viscous_Nms", self.viscous_Nms)
        check_nonnegative("robot.coulomb_Nm", self.coulomb_Nm)
        for i, f in enumerate(self.disturbance_N):
            check_range(f"robot.disturbance_N[{i}]", f, -50.0, 50.0)


@dataclass(frozen=True)
class FaultConfig:
    """Camera faults injected on purpose (all off by default; see the module's fault policies).

    Attributes
    ----------
    drop_prob : float
        Probability in [0, 1) that a frame is lost (invalid, reason "dropped frame").
    occlusion_start_s, occlusion_duration_s : float
        One occlusion window [s]: the marker is hidden in the frames captured at
        ``start <= t < start + duration`` (duration 0: none).
    salt_pepper : float
        Fraction in [0, 0.5] of pixels forced to black or white in every rendered frame.
    latency_jitter_s : float
        Extra capture-to-controller delay [s] per frame, uniform over whole
        physics ticks in ``[0, latency_jitter_s]`` (a multiple of
        ``physics_dt_s``); frames still arrive in capture order.
    """

    drop_prob: float = 0.0
    occlusion_start_s: float = 0.0
    occlusion_duration_s: float = 0.0
    salt_pepper: float = 0.0
    latency_jitter_s: float = 0.0

    def __post_init__(self) -> None:
        check_range("faults.drop_prob", self.drop_prob, 0.0, 1.0, hi_open=True)
        check_range("faults.occlusion_start_s", self.occlusion_start_s, 0.0, MAX_DURATION_S)
        check_range("faults.occlusion_duration_s", self.occlusion_duration_s, 0.0, MAX_DURATION_S)
        check_range("faults.salt_pepper", self.salt_pepper, 0.0, 0.5)
        check_range("faults.latency_jitter_s", self.latency_jitter_s, 0.0, 1.0)

    @property
    def occlusions_s(self) -> tuple[tuple[float, float], ...]:
        if self.occlusion_duration_s <= 0.0:
            return ()
        # rounded so that 0.2 + 0.1 ends the window at 0.3, not 0.30000000000000004 (a frame later)
        end = round(self.occlusion_start_s + self.occlusion_duration_s, 12)
        return ((self.occlusion_start_s, end),)


@dataclass(frozen=True)
class SafetyConfig:
    """The safety region (:mod:`vservo.safety`): a disc about the end-effector's start position.

    Attributes
    ----------
    enabled : bool
        Check the region at every control tick (false: no fence; a run-away then
        ends wherever the model or the plant first fails).
    radius_m : float
        Radius [m] of the disc about the start, in (0, 1].  The default, 18 mm,
        holds the square references (corners 12.6 mm from the start) and the
        largest excursion of the documented runs (16.1 mm, under
        ``robot.disturbance``) with about 2 mm to spare, and keeps a stopped
        run-away within 20 mm of its start.  Both robots are far from their
        workspace boundary and singularities there (``cond(S) ≤ 1.4``).
    """

    enabled: bool = True
    radius_m: float = 0.018

    def __post_init__(self) -> None:
        check_range("safety.radius_m", self.radius_m, 0.0, 1.0, lo_open=True)
