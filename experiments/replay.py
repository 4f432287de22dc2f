"""``vservo replay SOURCE``: recorded frames through the tracker and, open loop, the controller.

Frames come from a video file or an image folder (:func:`camera.open_source`)
and go through the same :class:`camera.Tracker` as the synthetic camera's.
``features.csv`` has the columns ``frame,t_s,u_px,v_px,valid`` (then
``reason`` and, with a sidecar, the true positions).  With
``controller.robot`` set, the IBVS-PID law runs open loop on the features, at
its control rate with each frame delivered at its timestamp plus
``controller.latency_s``, and
``controller_log.csv`` holds the torques it would command: the joint
configuration is taken from the sidecar's true end-effector positions by IK
when the recording has them, otherwise the robot's home configuration.

``[camera]`` (``scale_px_per_m``, ``rotation_deg``, ``handedness``; what
``vservo calibrate`` writes) gives the controller the calibrated planar camera
instead of ``controller.rotation_deg`` / ``controller.handedness``.  ``[lens]``
(``K``, ``dist`` or ``calibration_file``) adds the undistorted coordinates to
``features.csv``.  When most frames are invalid, the console and
``summary.json`` warn with the dominant reason and the option to try.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from camera import Tracker, TrackerParams, open_source, track_source, write_features_csv
from camera.record import sidecar_path
from camera.replay import undistort_table
from experiments.config import SquareReferenceConfig
from vsbase.errors import ParameterError, VServoError
from vsbase.measurement import Measurement
from vsbase.params import check_choice, check_frame_rate, check_int, check_nonnegative, check_positive, check_range
from vsbase.planar import PlanarCamera
from vservo import interrupt, registry
from vservo.experiment import Experiment
from vservo.ibvs import IBVSPID, IBVSPIDGains, IBVSPIDOptions
from vservo.runlog import RunLog
from vservo.session import check_previous_run, clear_previous_run, prepare_out_dir, same_file, write_json


@dataclass(frozen=True)
class ReplayControllerConfig:
    """The law run open loop on the features; ``robot = "none"``: tracking only."""

    robot: str = "none"
    a: float = 150.0
    k1: float = 3.863e-6
    k2: float = 9.66e-9
    k3: float = 5.73e-8
    control_dt_s: float = 1e-3
    rotation_deg: float = 30.0
    handedness: int = -1
    latency_s: float = 0.0  #: capture-to-controller delay [s] each frame is delivered with

    def __post_init__(self) -> None:
        if self.robot != "none":
            registry.robot(self.robot, "controller.robot")  # a registered robot, or ParameterError naming it
        check_range("controller.latency_s", self.latency_s, 0.0, 10.0)
        for name in ("a", "k1", "k2"):
            check_positive(f"controller.{name}", getattr(self, name))
        check_nonnegative("controller.k3", self.k3)
        check_range("controller.control_dt_s", self.control_dt_s, 0.0, 1.0, lo_open=True)
        check_range("controller.rotation_deg", self.rotation_deg, -360.0, 360.0)
        check_choice("controller.handedness", self.handedness, (1, -1))


@dataclass(frozen=True)
class ReplayCameraConfig:
    """The calibrated planar camera (``vservo calibrate`` writes these keys; None: not given)."""

    scale_px_per_m: float | None = None  #: ``h`` [px/m]
    rotation_deg: float | None = None    #: ``θ`` [deg]; overrides controller.rotation_deg
    handedness: int | None = None        #: +1 or -1; overrides controller.handedness

    def __post_init__(self) -> None:
        if self.scale_px_per_m is not None:
            check_positive("camera.scale_px_per_m", self.scale_px_per_m)
        if self.rotation_deg is not None:
            check_range("camera.rotation_deg", self.rotation_deg, -360.0, 360.0)
        if self.handedness is not None:
            check_choice("camera.handedness", self.handedness, (1, -1))


@dataclass(frozen=True)
class LensConfig:
    """Lens intrinsics for undistorted features: OpenCV ``K`` (9 numbers, row-major) and ``dist``,
    or an OpenCV calibration file (``cv2.FileStorage``: camera_matrix, distortion_coefficients)."""

    K: tuple[float, ...] | None = None
    dist: tuple[float, ...] | None = None
    calibration_file: str = ""

    def __post_init__(self) -> None:
        if (self.K is None) != (self.dist is None):
            raise ParameterError("lens.K and lens.dist are not allowed one without the other: give both")
        if self.K is not None:
            if self.calibration_file:
                raise ParameterError("lens.calibration_file is not allowed with lens.K and lens.dist: give one")
            from camera.lens import lens_arrays
            lens_arrays(self.K, self.dist)

    def arrays(self):
        """``(K, dist)`` or None."""
        from camera.lens import lens_arrays, load_opencv_calibration
        if self.calibration_file:
            return load_opencv_calibration(self.calibration_file)
        return None if self.K is None else lens_arrays(self.K, self.dist)


@dataclass(frozen=True)
class ReplayConfig:
    """Configuration of ``vservo replay`` (``source`` and ``fps`` also from the command line)."""

    source: str = ""
    fps: float | None = None
    max_frames: int | None = None  #: stop after this many frames (a live device never ends)
    tracker: TrackerParams = TrackerParams()  #: the tracker's own parameters (camera.TrackerParams)
    controller: ReplayControllerConfig = ReplayControllerConfig()
    reference: SquareReferenceConfig = SquareReferenceConfig()
    camera: ReplayCameraConfig = ReplayCameraConfig()
    lens: LensConfig = LensConfig()

    def __post_init__(self) -> None:
        if self.fps is not None:
            check_frame_rate("fps", self.fps)
        if self.max_frames is not None:
            check_int("max_frames", self.max_frames, 1, None)


class ReplayExperiment(Experiment):
    name = "replay"
    description = "recorded frames (video file or image folder) through the tracker and, open loop, the controller"
    config_cls = ReplayConfig

    def build(self, cfg):
        raise ParameterError("replay is not a closed-loop run: use `vservo replay SOURCE [--out DIR]`")

    def certificate(self, cfg):
        return None

    def replay(self, cfg: ReplayConfig, out_dir: str | Path, *, force: bool = False) -> dict:
        """Track the source, run the controller open loop, write the results; returns the summary.

        An ``out_dir`` holding an earlier run, replay or sweep is refused before the tracking unless
        ``force`` (:func:`vservo.session.check_previous_run`); with ``force`` its files are removed only
        once the tracking has succeeded, just before the new ones are written, and never the recording
        replayed or its sidecar (``vservo replay runs/r/camera_raw.avi --out runs/r --force``)."""
        if not cfg.source:
            raise ParameterError("source = '' is not allowed: give a video file or an image folder")
        out = Path(out_dir)
        source = Path(cfg.source)
        if out.exists():  # before the (possibly long) tracking
            prepare_out_dir(out)
            if source.is_dir() and same_file(source, out):
                raise ParameterError(f"--out {str(out)!r} is not allowed: it is the image folder being replayed "
                                     "(its figures would become frames); give another directory")
            check_previous_run(out, force)
        tracker = Tracker(cfg.tracker)
        lens = cfg.lens.arrays()            # a bad calibration file is refused before the tracking
        src = open_source(cfg.source, fps=cfg.fps)
        try:
            table = track_source(src, tracker, max_frames=cfg.max_frames)
            size, truth = src.frame_size, src.truth
        finally:
            src.close()
        if lens is not None:
            undistort_table(table, *lens)
        interrupt.begin_writing()  # Ctrl-C from here on waits until the files are written (vservo.interrupt)
        out = prepare_out_dir(out)
        clear_previous_run(out, force, keep=[source, sidecar_path(source)])  # never the recording itself
        write_features_csv(out / "features.csv", table)
        summary = {"experiment": "replay", "source": str(cfg.source), **table.summary,
                   "headline": ["frames", "valid", "invalid", "fps", "track_fps", "decode_fps"]}
        if "rms_error_px" in table.summary:
            summary["headline"] += ["rms_error_px", "max_error_px"]
        files = ["features.csv"]
        if cfg.controller.robot != "none" and len(table) > 1:
            log = self._open_loop(cfg, table, size, truth)
            log.to_csv(out / "controller_log.csv")
            from experiments import plots  # matplotlib is imported only when figures are drawn
            files += ["controller_log.csv", plots.torques(log, out, title="Torques the law would command").name]
            n = sum(1 for c in log.columns if c.startswith("tau") and c[3:].isdigit())
            summary["max_abs_torque_Nm"] = [float(np.nanmax(np.abs(log[f"tau{i + 1}"]))) for i in range(n)]
            summary["headline"].append("max_abs_torque_Nm")
        summary["files"] = files
        write_json(out / "summary.json", summary)
        return summary

    def _open_loop(self, cfg: ReplayConfig, table, size, truth) -> RunLog:
        c, r = cfg.controller, cfg.reference
        model = registry.robot(c.robot, "controller.robot").model()
        w, h = size
        center = ((w - 1) / 2.0, (h - 1) / 2.0)
        cam = cfg.camera
        theta = math.radians(c.rotation_deg if cam.rotation_deg is None else cam.rotation_deg)
        est = PlanarCamera(h_px_per_m=1.0 if cam.scale_px_per_m is None else cam.scale_px_per_m,
                           theta_rad=theta, handedness=c.handedness if cam.handedness is None else cam.handedness,
                           c_px=center)
        ref = r.build(center, c.control_dt_s)
        frame_period = float(np.median(np.diff(table.t_s)))
        ctrl = IBVSPID(IBVSPIDGains(c.a, c.k1, c.k2, c.k3), model, est, ref, control_dt_s=c.control_dt_s,
                       frame_period_s=max(frame_period, c.control_dt_s),
                       options=IBVSPIDOptions(raise_on_lost=False))
        q_home = model.home()
        has_truth = truth is not None and "x_true_m" in truth and np.isfinite(truth["x_true_m"]).any()
        lat = c.latency_s
        t_end = float(table.t_s[-1]) + lat
        n_ticks = int(math.floor((t_end - table.t_s[0]) / c.control_dt_s + 1e-9)) + 1
        n = model.n_active
        cols = ["t_s", *[f"tau{i + 1}" for i in range(n)], *ctrl.log_columns]
        log = RunLog(cols, n_ticks)
        ctrl.reset()
        k = 0
        q = q_home
        for i in range(n_ticks):
            t = float(table.t_s[0]) + i * c.control_dt_s
            while k < len(table) and table.t_s[k] + lat <= t + 1e-9:
                ctrl.measure(t, Measurement(float(table.t_s[k]), table.uv_px[k], bool(table.valid[k])))
                if has_truth and k < len(truth["x_true_m"]):
                    p = np.array([truth["x_true_m"][k], truth["y_true_m"][k]])
                    if np.all(np.isfinite(p)):
                        try:
                            q = model.ik(p)
                        except VServoError:
                            q = q_home
                k += 1
            tau = ctrl.step(t, q, np.zeros(n))
            log.append([t, *tau, *ctrl.log_values()])
        return log
