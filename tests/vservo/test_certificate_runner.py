"""The certificate's verdict at its own boundaries, checked with the project's runner.

A point mass (``robots.point_mass``, ``q = p``, force = task force) under IBVS-PID, seen by an exact
camera whose frame is the mean of the blur samples' images, run by :func:`vservo.loop.run_loop`: for
every latency (0–3 frames) the frame period just inside the certified range and the next one (0.1 ms
longer), the growth rate of the image error in the run has the sign the certificate gives, and
is the certificate's ``ln ρ / T_H`` within 0.2 /s.  Measured: within 0.01 /s at 0, 2 and 3 frames of
latency; with one frame −0.647 against −0.480 /s (5.3 ms) and +0.055 against +0.081 /s (5.4 ms), where
a second mode decays nearly as slowly as the first within the 5 s run.
"""

import math

import numpy as np
import pytest

from robots.point_mass import PointMassParams, PointMassPlant
from vsbase.measurement import Measurement
from vsbase.planar import PlanarCamera
from vservo.certificate import certify
from vservo.certificate_sampled import timing_schedule
from vservo.ibvs import IBVSPID, IBVSPIDGains
from vservo.loop import LoopOptions, run_loop
from vservo.references import ConstantReference

MASS_KG = 0.23
GAINS = IBVSPIDGains(k3=0.0)   # no integral: its slow mode would hide the oscillation's growth or decay
CAM = PlanarCamera(1800.0, theta_rad=math.radians(30.0))


class PointMassModel:
    """The point mass as a robot model: S = I (joint = task coordinates), M = m I."""

    n_active = 2

    def actuation_jacobian(self, q):
        return np.eye(2)

    def actuation_rows(self, q):   # the contract's plain-float form of actuation_jacobian, which the law calls
        return [[1.0, 0.0], [0.0, 1.0]]

    def task_mass_matrix(self, p):
        return MASS_KG * np.eye(2)


class ExactCamera:
    """A sensor whose frame is the mean of the images of the blur samples (what the renderer's centroid is)."""

    def __init__(self, frame_period_s, exposure_s, latency_s, blur_samples):
        self.frame_period_s, self.exposure_s = frame_period_s, exposure_s
        self.latency_s, self.blur_samples = latency_s, blur_samples

    def reset(self, rng):
        pass

    def capture(self, t_s, p_WE_samples):
        return Measurement(t_s, np.mean(CAM.to_image(np.asarray(p_WE_samples)), axis=0), True)


# (frame period [ms], frames of latency): the last certified period and the next one, from the certificate
BOUNDARY = [(12.8, 0), (12.9, 0), (13.0, 0), (13.1, 0), (5.3, 1), (5.4, 1), (3.3, 2), (3.4, 2), (2.4, 3), (2.5, 3)]


def _growth_rate(t, err, period_s):
    """Slope [1/s] of the log of the error's maxima over windows of ``period_s``, after the first third."""
    w = max(1, round(period_s / (t[1] - t[0])))
    n = len(err) // w
    env = np.log([err[i * w:(i + 1) * w].max() for i in range(n)])
    tc = np.array([t[i * w] for i in range(n)])
    k = n // 3
    return np.polyfit(tc[k:], env[k:], 1)[0]


@pytest.mark.parametrize("T_ms,lat", BOUNDARY)
def test_runner_follows_the_certificate_at_its_boundaries(T_ms, lat):
    Tf = round(T_ms * 10) * 1e-4
    sched = timing_schedule(1e-3, Tf, lat * Tf, 1e-3, 3, physics_dt_s=1e-4)
    model = PointMassModel()
    cert = certify(GAINS, model, np.zeros((1, 2)), CAM, schedule=sched, search_a=False)
    sd = cert.condition("sampled_data_stable")
    rho, T_H = sd.value, sd.details.hyperperiod_s
    rate = math.log(rho) / T_H
    neighbours = [c for c in BOUNDARY if c[1] == lat]
    assert abs(rate) > 0.05          # the listed periods sit on the two sides of a boundary
    ref = ConstantReference(tuple(CAM.to_image(np.zeros(2)).tolist()))
    ctrl = IBVSPID(GAINS, model, CAM, ref, control_dt_s=1e-3, frame_period_s=Tf)
    plant = PointMassPlant(PointMassParams(mass_kg=MASS_KG, force_max_N=1e3))
    sensor = ExactCamera(Tf, 1e-3, lat * Tf, 3)
    out = run_loop(plant, ctrl, sensor, LoopOptions(duration_s=5.0, quantize_encoders=False, progress=False),
                   np.random.default_rng(0), q0=(0.001, -0.0005))
    assert out.error is None
    log = out.log
    err = np.hypot(log["Y1_px"], log["Y2_px"])
    ok = np.isfinite(err)
    measured = _growth_rate(log["t_s"][ok], err[ok], 8 * Tf * (lat + 1))  # ≥ 2 oscillation periods
    assert bool(measured < 0) is cert.certified, (measured, rate, neighbours)
    assert measured == pytest.approx(rate, abs=0.2)   # the next mode's transient, where modes are close
