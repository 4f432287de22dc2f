"""Configuration tables shared by the experiments (frozen, validated dataclasses).

Each table is a TOML table of the run's ``config.toml`` and a prefix of the
``--set`` keys: ``camera.fps``, ``controller.k3``, ``reference.amplitude_px``,
``robot.friction``, ``faults.drop_prob`` ...
"""

from __future__ import annotations

from dataclasses import dataclass

from vsbase.errors import ParameterError
from vsbase.params import (check_choice, check_finite, check_int, check_nonnegative, check_positive,
                           check_range)
from vservo.filters import METHODS
from vservo.ibvs import POLICIES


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

    def __post_init__(self) -> None:
        check_range("camera.fps", self.fps, 0.0, 1e5, lo_open=True)
        check_int("camera.latency_frames", self.latency_frames, 0, 100)
        check_nonnegative("camera.exposure_s", self.exposure_s)
        if self.exposure_s > 1.0 / self.fps + 1e-12:
            raise ParameterError(f"camera.exposure_s = {self.exposure_s!r} is not allowed: it must not "
                                 f"exceed the frame period 1/fps = {1.0 / self.fps:g} s")
        check_positive("camera.scale_px_per_m", self.scale_px_per_m)
        check_positive("camera.height_m", self.height_m)
        check_range("camera.rotation_deg", self.rotation_deg, -360.0, 360.0)
        check_range("camera.rotation_error_deg", self.rotation_error_deg, -180.0, 180.0)
        check_int("camera.width_px", self.width_px, 16, 8192)
        check_int("camera.height_px", self.height_px, 16, 8192)
        check_positive("camera.marker_radius_m", self.marker_radius_m)
        check_range("camera.noise_std", self.noise_std, 0.0, 100.0)
        check_int("camera.blur_samples", self.blur_samples, 1, 64)

    @property
    def latency_s(self) -> float:
        return self.latency_frames / self.fps


@dataclass(frozen=True)
class IBVSConfig:
    """IBVS-PID gains and options (seed 001's gains by default; units in :mod:`vservo.ibvs`).

    ``integral = false`` (or ``k3 = 0``) removes the integral action.
    """

    a: float = 150.0
    k1: float = 3.863e-6
    k2: float = 9.66e-9
    k3: float = 5.73e-8
    integral: bool = True
    anti_windup: bool = True
    gravity_compensation: bool = False
    invalid_policy: str = "hold"
    lost_timeout_s: float = 0.5
    discretization: str = "zoh_mean"

    def __post_init__(self) -> None:
        for name in ("a", "k1", "k2"):
            check_positive(f"controller.{name}", getattr(self, name))
        check_nonnegative("controller.k3", self.k3)
        check_choice("controller.invalid_policy", self.invalid_policy, POLICIES)
        check_positive("controller.lost_timeout_s", self.lost_timeout_s)
        check_choice("controller.discretization", self.discretization, METHODS)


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


@dataclass(frozen=True)
class RobotConfig:
    """Plant options: joint friction and a constant end-effector disturbance.

    Friction ``τ_f = b·ω + c·tanh(ω/ω_s)`` acts on the active joints when
    ``friction`` is on; ``disturbance_N`` [N] (world frame) acts on the
    end-effector from t = 0 when ``disturbance`` is on.  The magnitudes are
    ours: neither seed gives them.
    """

    friction: bool = False
    viscous_Nms: float = 0.002
    coulomb_Nm: float = 0.005
    disturbance: bool = False
    disturbance_N: tuple[float, float] = (0.5, -0.3)

    def __post_init__(self) -> None:
        check_nonnegative("robot.viscous_Nms", self.viscous_Nms)
        check_nonnegative("robot.coulomb_Nm", self.coulomb_Nm)
        for i, f in enumerate(self.disturbance_N):
            check_range(f"robot.disturbance_N[{i}]", f, -50.0, 50.0)


@dataclass(frozen=True)
class FaultConfig:
    """Camera faults injected on purpose (all off by default).

    Attributes
    ----------
    drop_prob : float
        Probability that a frame is lost.
    occlusion_start_s, occlusion_duration_s : float
        One occlusion window [s] in which the marker is hidden (duration 0: none).
    salt_pepper : float
        Fraction of pixels forced to black or white in every frame.
    """

    drop_prob: float = 0.0
    occlusion_start_s: float = 0.0
    occlusion_duration_s: float = 0.0
    salt_pepper: float = 0.0

    def __post_init__(self) -> None:
        check_range("faults.drop_prob", self.drop_prob, 0.0, 1.0, hi_open=True)
        check_nonnegative("faults.occlusion_start_s", self.occlusion_start_s)
        check_nonnegative("faults.occlusion_duration_s", self.occlusion_duration_s)
        check_range("faults.salt_pepper", self.salt_pepper, 0.0, 0.5)

    @property
    def occlusions_s(self) -> tuple[tuple[float, float], ...]:
        if self.occlusion_duration_s <= 0.0:
            return ()
        return ((self.occlusion_start_s, self.occlusion_start_s + self.occlusion_duration_s),)
