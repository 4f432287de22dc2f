"""The camera as the experiments mount it: a pinhole camera over the robot plane, its sensor,
the controller's estimate of it, and the video of what the controller saw."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from camera import CameraSensor, FrameFaults, PinholeCamera, Recorder, RenderStyle, Tracker, TrackerParams
from experiments.config import CameraConfig, FaultConfig
from vsbase.measurement import Measurement
from vsbase.planar import PlanarCamera

__all__ = ["make_camera", "estimate_of", "make_sensor", "SceneSensor", "CameraVideo", "annotate_frame"]


def make_camera(cfg: CameraConfig, center_W) -> PinholeCamera:
    """A camera ``height_m`` above ``center_W`` looking straight down, turned by ``rotation_deg``."""
    return PinholeCamera.looking_down(
        tuple(float(c) for c in center_W), height_m=cfg.height_m, scale_px_per_m=cfg.scale_px_per_m,
        rotation_rad=math.radians(cfg.rotation_deg), width=cfg.width_px, height=cfg.height_px,
        fps=cfg.fps, exposure_s=cfg.exposure_s, latency_s=cfg.latency_s)


def estimate_of(true: PlanarCamera, cfg: CameraConfig) -> PlanarCamera:
    """The controller's estimate: the true camera with ``rotation_error_deg`` (and, if asked, the
    wrong handedness)."""
    return PlanarCamera(h_px_per_m=true.h_px_per_m,
                        theta_rad=true.theta_rad + math.radians(cfg.rotation_error_deg),
                        handedness=-true.handedness if cfg.handedness_error else true.handedness,
                        O_W_m=true.O_W_m, c_px=true.c_px)


def make_sensor(cam: PinholeCamera, cfg: CameraConfig, faults: FaultConfig) -> CameraSensor:
    return CameraSensor(cam, tracker=Tracker(TrackerParams(median_px=cfg.tracker_median_px,
                                                           backend=cfg.tracker_backend,
                                                           marker_radius_px=cfg.marker_radius_m * cfg.scale_px_per_m)),
                        blur_samples=cfg.blur_samples, render=cfg.render,
                        style=RenderStyle(marker_radius_m=cfg.marker_radius_m, noise_sigma=cfg.noise_std),
                        faults=FrameFaults(drop_prob=faults.drop_prob, occlusions_s=faults.occlusions_s,
                                           salt_pepper=faults.salt_pepper),
                        keep_frame=False)


class SceneSensor:
    """A :class:`camera.CameraSensor` that also draws the plant's links (``Sensor`` protocol)."""

    def __init__(self, sensor: CameraSensor, plant, draw_links: bool):
        self.sensor = sensor
        self.plant = plant
        # the links only matter in rendered frames
        self.draw_links = draw_links and sensor.render and hasattr(plant, "link_segments")
        self.frame_period_s = sensor.frame_period_s
        self.exposure_s = sensor.exposure_s
        self.latency_s = sensor.latency_s
        self.blur_samples = sensor.blur_samples

    def reset(self, rng: np.random.Generator) -> None:
        self.sensor.reset(rng)

    def capture(self, t_s: float, p_WE_samples: np.ndarray) -> Measurement:
        if self.draw_links:
            self.sensor.links_W = self.plant.link_segments()
        return self.sensor.capture(t_s, p_WE_samples)


class CameraVideo:
    """Writes what the controller saw.

    * ``camera_raw.avi``: every frame, lossless (FFV1), with the sidecar
      ``camera_raw.frames.csv`` of timestamps and true marker positions — ``vservo replay``
      reads both back;
    * ``camera.mp4``: for people, real time at <= 50 frames/s, enlarged, with the
      reference (green cross) and the measured centroid (red circle) drawn on it.

    Parameters
    ----------
    out_dir : Path
    sensor : CameraSensor
        Its frames are kept while recording.
    reference_px : callable
        ``() → (u*, v*)`` [px], the reference the controller is using now.
    """

    def __init__(self, out_dir: Path, sensor: CameraSensor, reference_px, zoom: int = 4,
                 max_fps: float = 50.0):
        cam = sensor.camera
        sensor.keep_frame = True
        self.sensor = sensor
        self.reference_px = reference_px
        self.zoom = zoom
        self.every = max(1, round(cam.fps / max_fps))
        self.raw = Recorder(Path(out_dir) / "camera_raw.avi", cam.fps, (cam.width, cam.height))
        self.overlay = Recorder(Path(out_dir) / "camera.mp4", cam.fps / self.every,
                                (cam.width * zoom, cam.height * zoom), color=True)
        self.n = 0

    def __call__(self, m: Measurement, p_WE: np.ndarray) -> None:
        if m.frame is None:  # dropped frame: nothing was captured
            self.n += 1
            return
        self.raw.write(m.frame, m.t_capture_s, self.sensor.last_true_uv_px, p_WE)
        if self.n % self.every == 0:
            self.overlay.write(self._annotate(m), m.t_capture_s)
        self.n += 1

    def _annotate(self, m: Measurement) -> np.ndarray:
        return annotate_frame(m, self.reference_px(), self.zoom)

    def close(self) -> list[Path]:
        self.raw.close()
        self.overlay.close()
        return [self.raw.path, self.raw.sidecar, self.overlay.path, self.overlay.sidecar]


def annotate_frame(m: Measurement, reference_px, zoom: int = 4) -> np.ndarray:
    """The ``camera.mp4`` overlay of one frame: ``m.frame`` enlarged ``zoom`` times (BGR, uint8), with the
    reference ``(u*, v*)`` [px] as a green cross, a valid centroid as a red circle and the capture time."""
    z = zoom
    img = cv2.resize(m.frame, None, fx=z, fy=z, interpolation=cv2.INTER_NEAREST)
    img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if img.ndim == 2 else img

    def px(uv):  # pixel centre (u, v) in the zoomed image
        return (int(round((uv[0] + 0.5) * z - 0.5)), int(round((uv[1] + 0.5) * z - 0.5)))

    if np.all(np.isfinite(reference_px)):
        cv2.drawMarker(img, px(reference_px), (0, 220, 0), cv2.MARKER_CROSS, 4 * z, 1)
    if m.valid:
        cv2.circle(img, px(m.uv_px), 2 * z, (0, 0, 255), 1, cv2.LINE_AA)
    label = f"t = {m.t_capture_s:6.3f} s" + ("" if m.valid else f"  INVALID: {m.reason[:30]}")
    cv2.putText(img, label, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    return img
