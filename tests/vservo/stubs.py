"""Small analytic stand-ins for the runner tests: a ground-truth camera and scripted controllers."""

from __future__ import annotations

import numpy as np

from vsbase.measurement import Measurement
from vsbase.planar import PlanarCamera


class GroundTruthSensor:
    """A camera that reports the planar projection of the mean sampled position (plus optional noise)."""

    def __init__(self, fps=500.0, exposure_s=0.0, latency_s=0.0, blur_samples=1,
                 planar=None, noise_px=0.0):
        self.frame_period_s = 1.0 / fps
        self.exposure_s = exposure_s
        self.latency_s = latency_s
        self.blur_samples = blur_samples
        self.planar = planar or PlanarCamera(h_px_per_m=1000.0, theta_rad=0.0, handedness=1,
                                             c_px=(64.0, 64.0))
        self.noise_px = noise_px
        self.captures: list[tuple[float, np.ndarray]] = []

    def reset(self, rng):
        self.rng = rng
        self.captures = []

    def capture(self, t_s, p_WE_samples):
        self.captures.append((t_s, np.array(p_WE_samples)))
        uv = self.planar.to_image(np.mean(p_WE_samples, axis=0))
        if self.noise_px:
            uv = uv + self.rng.normal(0.0, self.noise_px, 2)
        return Measurement(t_capture_s=t_s, uv_px=uv, valid=True)


class HeldController:
    """Returns ``self.tau`` exactly as it was set (no conversion), set from outside between steps."""

    log_columns: tuple[str, ...] = ()
    control_dt_s = 1e-3

    def __init__(self, tau=None):
        self.tau = np.zeros(2) if tau is None else tau

    def reset(self):
        pass

    def measure(self, t_s, m):
        pass

    def step(self, t_s, q, qd):
        return self.tau

    def log_values(self):
        return ()


class ScriptedController:
    """Returns ``force(t)`` and records every call; ``fail_at_s`` raises ``error`` there."""

    log_columns = ("n_measure",)

    def __init__(self, force, control_dt_s=1e-3, fail_at_s=None, error=None):
        self.force = force
        self.control_dt_s = control_dt_s
        self.fail_at_s = fail_at_s
        self.error = error

    def reset(self):
        self.measured: list[tuple[float, Measurement]] = []
        self.steps: list[tuple[float, np.ndarray, np.ndarray]] = []

    def measure(self, t_s, m):
        self.measured.append((t_s, m))

    def step(self, t_s, q, qd):
        if self.fail_at_s is not None and t_s >= self.fail_at_s - 1e-12:
            raise self.error
        self.steps.append((t_s, q.copy(), qd.copy()))
        return np.asarray(self.force(t_s), dtype=float)

    def log_values(self):
        return (float(len(self.measured)),)


class ImagePD:
    """A PD law on the measured image feature, for closed-loop determinism tests."""

    log_columns = ()

    def __init__(self, target_px, kp=2e-3, kd=5e-2, control_dt_s=1e-3):
        self.target = np.asarray(target_px, float)
        self.kp, self.kd, self.control_dt_s = kp, kd, control_dt_s

    def reset(self):
        self.uv = None

    def measure(self, t_s, m):
        if m.valid:
            self.uv = m.uv_px

    def step(self, t_s, q, qd):
        if self.uv is None:
            return np.zeros(2)
        return self.kp * (self.target - self.uv) - self.kd * qd

    def log_values(self):
        return ()
