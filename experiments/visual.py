"""The square-reference experiments of seed 001: IBVS-PID through the camera, on either robot.

``square`` runs the redundant 3-RRR in the horizontal plane; ``square-fivebar``
the same law on the five-bar in the vertical plane, where gravity makes the
integral action and gravity compensation matter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from camera import TrackerParams
from experiments.config import (
    CameraConfig,
    FaultConfig,
    IBVSConfig,
    RobotConfig,
    SafetyConfig,
    SquareReferenceConfig,
    check_common,
    check_timing,
    config_keys,
    robot_model,
)
from experiments.metrics import square_metrics
from experiments.scene import CameraVideo, SceneSensor, estimate_of, make_camera, make_sensor
from robots import FiveBarParams, ThreeRRRParams
from vsbase.errors import ParameterError, SingularConfiguration, UnreachablePoint
from vservo import registry
from vservo.experiment import Experiment, Setup
from vservo.ibvs import check_handedness
from vservo.loop import LoopOptions, RunResult
from vservo.safety import SafetyRegion, check_workspace, conditioning, well_conditioned
from vservo.timing import Schedule

__all__ = [
    "SquareConfig", "SquareFiveBarConfig", "check_reference", "safety_region", "check_marker", "SquareExperiment",
    "SquareFiveBarExperiment"
]

#: the runner's and the camera's bare names → the configuration keys that set them
_KEYS = {"camera frame period (1/fps)": "camera.fps (frame period 1/fps)",
         "frame_period_s": "camera.fps (frame period 1/fps)",
         "exposure_s": "camera.exposure_s", "latency_s": "camera.latency_frames (latency_s)",
         "latency_jitter_s": "faults.latency_jitter_s", "blur_samples": "camera.blur_samples",
         "drop_prob": "faults.drop_prob", "salt_pepper": "faults.salt_pepper",
         "occlusions_s": "faults.occlusion_start_s/occlusion_duration_s",
         "noise_sigma": "camera.noise_std", "marker_radius_m": "camera.marker_radius_m"}


@dataclass(frozen=True)
class SquareConfig:
    """Configuration of ``vservo run square`` (keys as in ``config.toml``)."""

    duration_s: float = 10.0
    seed: int = 0
    physics_dt_s: float = 1e-4
    control_dt_s: float = 1e-3
    camera: CameraConfig = CameraConfig()
    controller: IBVSConfig = IBVSConfig()
    reference: SquareReferenceConfig = SquareReferenceConfig()
    robot: RobotConfig = RobotConfig()
    faults: FaultConfig = FaultConfig()
    model: ThreeRRRParams = ThreeRRRParams()  #: the parameters of ``robot.kind`` (our 3-RRR defaults, docs/theory.md)
    safety: SafetyConfig = SafetyConfig()

    def __post_init__(self) -> None:
        check_common(self.duration_s, self.seed, self.physics_dt_s, self.control_dt_s)
        check_timing(self.physics_dt_s, self.camera, self.faults)


@dataclass(frozen=True)
class SquareFiveBarConfig(SquareConfig):
    """Configuration of ``vservo run square-fivebar`` (gravity compensation on by default)."""

    controller: IBVSConfig = IBVSConfig(gravity_compensation=True)
    robot: RobotConfig = RobotConfig(kind="five_bar")
    model: FiveBarParams = FiveBarParams()  #: seed 000's Tables 1 and 2


def _region(planar, center_px, half_px: float, n: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Image grid ``center ± half_px`` [px] and its plane points [m]."""
    g = np.linspace(-half_px, half_px, n)
    img = np.array([[center_px[0] + a, center_px[1] + b] for a in g for b in g])
    return img, planar.to_world(img)


def check_reference(model, cam_cfg: CameraConfig, img_pts: np.ndarray, world_pts: np.ndarray,
                    amplitude_px: float | None = None) -> None:
    """Refuse a reference that leaves the image or the robot's well-conditioned workspace."""
    margin = 2.0
    w, h = cam_cfg.width_px, cam_cfg.height_px
    key = "reference.amplitude_px" + ("" if amplitude_px is None else f" = {amplitude_px!r}")
    for (u, v) in img_pts:
        if not (margin <= u <= w - 1 - margin and margin <= v <= h - 1 - margin):
            raise ParameterError(
                f"{key} is not allowed: the reference (± 2 px) reaches (u, v) = ({u:.1f}, {v:.1f}) px, "
                f"outside the {w}×{h} image of camera.width_px × camera.height_px (keep it {margin:g} px "
                "inside)")
    scale = f"camera.scale_px_per_m = {cam_cfg.scale_px_per_m!r}"
    for p in world_pts:
        try:
            cond = conditioning(model, p)
        except (UnreachablePoint, SingularConfiguration) as exc:
            raise ParameterError(f"{key} is not allowed with {scale}: the reference asks for the point "
                                 f"({p[0]:.4f}, {p[1]:.4f}) m, which the {model.name} cannot use: {exc}") from None
        if not well_conditioned(cond):
            raise ParameterError(f"{key} is not allowed with {scale}: the reference asks for the point "
                                 f"({p[0]:.4f}, {p[1]:.4f}) m, too close to a singularity of the "
                                 f"{model.name} (cond(S) = {cond:.3g} > 1e3)")


def safety_region(model, cfg: SafetyConfig, start_m, reference_m: np.ndarray) -> SafetyRegion | None:
    """The run's safety region about ``start_m`` [m], checked against the robot and the reference.

    Refused (ParameterError naming ``safety.radius_m``) when part of the disc is
    unreachable or near a singularity, or when the reference (``reference_m``,
    the certified region's points [m]) leaves it.
    """
    if not cfg.enabled:
        return None
    region = SafetyRegion((float(start_m[0]), float(start_m[1])), cfg.radius_m)
    check_workspace(model, region)
    d = np.hypot(reference_m[:, 0] - region.center_m[0], reference_m[:, 1] - region.center_m[1])
    if d.max() > cfg.radius_m:
        raise ParameterError(
            f"safety.radius_m = {cfg.radius_m!r} is not allowed with this reference: the reference region "
            f"(reference.amplitude_px + 2 px) reaches {d.max() * 1e3:.1f} mm from the start; give a radius "
            f"above {d.max():.4f} m (or a smaller reference.amplitude_px)")
    return region


def check_marker(cam_cfg: CameraConfig, h_px_per_m: float, tracker: TrackerParams | None = None) -> None:
    """Refuse a marker the tracker would reject in every frame (too few or too many pixels)."""
    tracker = TrackerParams() if tracker is None else tracker
    if not cam_cfg.render:
        return
    r_px = cam_cfg.marker_radius_m * h_px_per_m
    area = math.pi * r_px ** 2
    lo = math.sqrt(tracker.min_area_px / math.pi) / h_px_per_m
    hi = math.sqrt(tracker.max_area_px / math.pi) / h_px_per_m
    limit = min(cam_cfg.width_px, cam_cfg.height_px) / 4.0 / h_px_per_m
    hi = min(hi, limit)
    if not (lo <= cam_cfg.marker_radius_m <= hi):
        raise ParameterError(
            f"camera.marker_radius_m = {cam_cfg.marker_radius_m!r} is not allowed with camera.scale_px_per_m = "
            f"{cam_cfg.scale_px_per_m!r}: the marker would be {r_px:.3g} px in radius ({area:.3g} px²), which "
            f"the tracker cannot use (blobs of {tracker.min_area_px:g}–{tracker.max_area_px:g} px², at most a "
            f"quarter of the image wide); expected a radius in [{lo:.3g}, {hi:.3g}] m")


class SquareExperiment(Experiment):
    """Seed 001's experiment: square-wave image references under IBVS-PID."""

    name = "square"
    description = ("seed 001: 3-RRR under IBVS-PID, 128×128 camera at 500 frames/s, 16 px square "
                   "references at 0.2 Hz")
    config_cls = SquareConfig

    def config_class(self, table, sets) -> type:
        """The configuration type for the chosen ``robot.kind`` and ``controller.law`` (image-feature laws)."""
        return registry.config_class(self.config_cls, table, sets, inputs="features")

    def build(self, cfg: SquareConfig) -> Setup:
        law = registry.controller(cfg.controller.law, inputs="features")
        model = robot_model(cfg.robot, cfg.model)
        p0 = model.workspace_center()
        q0 = model.home()
        plant = model.plant(physics_dt_s=cfg.physics_dt_s,
                            disturbance_N=cfg.robot.disturbance_N if cfg.robot.disturbance else (0.0, 0.0))
        with config_keys(_KEYS, "camera"):
            cam = make_camera(cfg.camera, p0)
        true_planar = cam.planar()
        est = estimate_of(true_planar, cfg.camera)
        r = cfg.reference
        center = np.asarray(true_planar.c_px)
        img_pts, world_pts = _region(true_planar, center, r.amplitude_px + 2.0)
        check_reference(model, cfg.camera, img_pts, world_pts, r.amplitude_px)
        check_marker(cfg.camera, true_planar.h_px_per_m)
        safety = safety_region(model, cfg.safety, p0, world_pts)
        frame_period = 1.0 / cfg.camera.fps
        with config_keys(_KEYS):  # the runner's schedule, checked now rather than after the files are opened
            sched = Schedule(cfg.physics_dt_s, cfg.control_dt_s, cfg.duration_s, frame_period,
                             cfg.camera.exposure_s, cfg.camera.latency_s, cfg.camera.blur_samples)
        ctx = registry.ControlContext(
            model=model, control_dt_s=cfg.control_dt_s, tau_max_Nm=tuple(float(t) for t in plant.tau_max_Nm),
            duration_s=cfg.duration_s, frame_period_s=frame_period,
            latency_s=cfg.camera.latency_s, schedule=sched, camera_estimate=est,
            true_camera=true_planar, reference=r.build(center, cfg.control_dt_s), region_W_m=world_pts)
        timing = (f"camera.fps = {cfg.camera.fps!r}, camera.latency_frames = {cfg.camera.latency_frames!r}, "
                  f"control_dt_s = {cfg.control_dt_s!r}")
        with config_keys({}, f"{timing}: the stability certificate cannot analyse this timing"):
            cert = law.certificate(cfg.controller, ctx)
        # never run, even --uncertified: it always diverges
        check_handedness(est, true_planar, key="camera.handedness_error = true", certificate=cert)
        ctrl = law.build(cfg.controller, ctx)
        with config_keys(_KEYS, "camera/faults"):
            sensor = make_sensor(cam, cfg.camera, cfg.faults)
        notes = []
        f = cfg.faults
        if f.latency_jitter_s > 0.0:
            notes.append(f"faults.latency_jitter_s = {f.latency_jitter_s:g} s: the certificate checks the nominal "
                         f"latency ({cfg.camera.latency_s:g} s) only, not the jittered one")
        if f.occlusion_duration_s > 0.0 and f.occlusion_start_s >= cfg.duration_s:
            notes.append(f"faults.occlusion_start_s = {f.occlusion_start_s:g} s is after the end of the run "
                         f"(duration_s = {cfg.duration_s:g} s): no occlusion happens")
        notes.extend(law.notes(cfg.controller, ctx))
        cols = tuple(ctrl.log_columns)  # a visual law logs the reference it uses as u_ref_px, v_ref_px
        iu, iv = (cols.index("u_ref_px"), cols.index("v_ref_px")) if {"u_ref_px", "v_ref_px"} <= set(cols) else (
            None, None)

        def reference_px() -> tuple[float, float]:
            if iu is None:
                return (math.nan, math.nan)
            vals = ctrl.log_values()
            return (vals[iu], vals[iv])

        def video(out_dir: Path):
            return CameraVideo(out_dir, sensor, reference_px)

        return Setup(plant=plant, controller=ctrl, sensor=SceneSensor(sensor, plant, cfg.camera.draw_links),
                     options=LoopOptions(duration_s=cfg.duration_s, control_dt_s=cfg.control_dt_s,
                                         latency_jitter_s=f.latency_jitter_s, safety=safety),
                     seed=cfg.seed, robot=model.name, controller_name=law.name, q0=q0,
                     certificate=cert, notes=notes, video=video if cfg.camera.render else None,
                     extra={"camera_planar": {"h_px_per_m": true_planar.h_px_per_m,
                                              "theta_deg": math.degrees(true_planar.theta_rad),
                                              "handedness": true_planar.handedness,
                                              "c_px": list(true_planar.c_px)},
                            "reference_center_px": center.tolist(),
                            "safety_region": None if safety is None else safety.to_dict(),
                            **law.summary(cfg.controller, ctx),
                            "headline": ["rise_time_s", "overshoot_pct", "settling_time_s",
                                         "steady_state_error_px", "max_error_before_switch_px",
                                         "max_abs_torque_Nm"]})

    def metrics(self, cfg: SquareConfig, setup: Setup, result: RunResult) -> dict:
        log = result.log
        y = np.stack([log["u_px"], log["v_px"]], axis=1)
        ref = cfg.reference.build(setup.extra["reference_center_px"], cfg.control_dt_s)
        m = square_metrics(log["t_s"], y, log["valid"] > 0.5, ref.params)
        n = setup.plant.n_active
        m["max_abs_torque_Nm"] = [float(np.max(np.abs(log[f"tau{i + 1}"]))) for i in range(n)]
        return m

    def plots(self, cfg: SquareConfig, setup: Setup, result: RunResult, out_dir: Path) -> list[Path]:
        log = result.log
        from experiments import plots  # matplotlib is imported only when figures are drawn
        lab = plots.labels_for(setup)
        return [plots.image_trajectory(log, out_dir, labels=lab), plots.features(log, out_dir, labels=lab),
                plots.image_error(log, out_dir, labels=lab),
                plots.torques(log, out_dir, setup.plant.tau_max_Nm, labels=lab)]


class SquareFiveBarExperiment(SquareExperiment):
    """The same law on the five-bar in the vertical plane (gravity)."""

    name = "square-fivebar"
    description = ("IBVS-PID on the five-bar in the vertical plane (gravity; gravity compensation "
                   "on by default), the same camera and square references")
    config_cls = SquareFiveBarConfig
