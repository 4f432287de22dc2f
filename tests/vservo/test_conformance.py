"""Conformance of every plant, sensor and controller of the project to ``vservo.interfaces``.

The runner relies on these contracts only (Gymnasium-like ``reset``/``step``):
shapes, units, time advancing by whole physics ticks, and determinism after a
reset.
"""

import math

import numpy as np
import pytest

import robots
from camera import CameraSensor, PinholeCamera
from robots.point_mass import PointMassPlant
from vsbase.measurement import Measurement
from vservo.ctc import ComputedTorque, CTCGains, DesiredJointMotion, JointPID, JointPIDGains
from vservo.ibvs import IBVSPID, IBVSPIDGains
from vservo.interfaces import Controller, Plant, Sensor
from vservo.references import CartesianCircle, SquareWaveParams, SquareWaveReference


def _plants():
    fb, tr = robots.five_bar(), robots.three_rrr()
    return {"point_mass": (PointMassPlant(), None), "five_bar": (fb.plant(), fb.home()),
            "three_rrr": (tr.plant(), tr.home())}


@pytest.mark.parametrize("name", ["point_mass", "five_bar", "three_rrr"])
def test_plant_contract(name):
    plant, q0 = _plants()[name]
    assert isinstance(plant, Plant)
    n = plant.n_active
    assert plant.physics_dt_s > 0 and np.shape(plant.tau_max_Nm) == (n,)
    assert np.shape(plant.encoder_resolution_rad) == (n,) and np.all(plant.tau_max_Nm > 0)

    def trajectory():
        plant.reset(q0, None)
        assert plant.t_s == 0.0
        out = []
        for k in range(20):
            tau = 0.05 * np.sin(np.arange(n) + 0.3 * k) * plant.tau_max_Nm
            plant.step(tau, 3)
            q, qd, p = plant.q, plant.qd, plant.p_WE
            assert q.shape == (n,) and qd.shape == (n,) and p.shape == (2,)
            out.append(np.concatenate([q, qd, p]))
        # time advances by whole ticks: 20 calls × 3 substeps
        assert plant.t_s == pytest.approx(60 * plant.physics_dt_s, rel=1e-12)
        assert 0.0 <= plant.loop_gap_m() < 1e-5  # [m]; a healthy plant closes its loops
        return np.array(out)

    a, b = trajectory(), trajectory()
    assert np.all(np.isfinite(a))
    np.testing.assert_array_equal(a, b)  # reset makes the plant deterministic


def _sensors():
    cam = PinholeCamera.looking_down((0.0, 0.0), height_m=0.5, scale_px_per_m=1800.0, fps=500.0,
                                     exposure_s=1e-3, latency_s=2e-3)
    return {"rendered": CameraSensor(cam, blur_samples=3, style=None),
            "ground_truth": CameraSensor(cam, render=False)}


@pytest.mark.parametrize("name", ["rendered", "ground_truth"])
def test_sensor_contract(name):
    sensor = _sensors()[name]
    assert isinstance(sensor, Sensor)
    assert sensor.frame_period_s == pytest.approx(2e-3) and sensor.blur_samples >= 1
    assert sensor.exposure_s >= 0 and sensor.latency_s >= 0

    def frames(seed):
        sensor.reset(np.random.default_rng(seed))
        out = []
        for k in range(5):
            P = np.array([[1e-3 * k, -5e-4 * k]] * 3)
            m = sensor.capture(2e-3 * k, P)
            assert isinstance(m, Measurement) and m.uv_px.shape == (2,) and m.t_capture_s == 2e-3 * k
            assert m.valid and np.all(np.isfinite(m.uv_px))
            out.append(m.uv_px.copy())
        return np.array(out)

    np.testing.assert_array_equal(frames(1), frames(1))


def _controllers():
    tr, fb = robots.three_rrr(), robots.five_bar()
    cam = PinholeCamera.looking_down((0.0, 0.0), height_m=0.5, scale_px_per_m=1800.0).planar()
    ref = SquareWaveReference(SquareWaveParams(center_px=cam.c_px), dt_s=1e-3)
    desired = DesiredJointMotion(fb, CartesianCircle(), 1e-3)
    return {
        "ibvs_three_rrr": (IBVSPID(IBVSPIDGains(), tr, cam, ref, frame_period_s=2e-3), tr.home(), 3),
        "ibvs_five_bar": (IBVSPID(IBVSPIDGains(), fb, cam, SquareWaveReference(
            SquareWaveParams(center_px=cam.c_px), dt_s=1e-3), frame_period_s=2e-3), fb.home(), 2),
        "ctc": (ComputedTorque(CTCGains(), fb, desired), desired.at(0.0)[0], 2),
        "joint_pid": (JointPID(JointPIDGains(20.0, 10.0, 0.0), fb, desired), desired.at(0.0)[0], 2),
    }


@pytest.mark.parametrize("name", ["ibvs_three_rrr", "ibvs_five_bar", "ctc", "joint_pid"])
def test_controller_contract(name):
    ctrl, q, n = _controllers()[name]
    assert isinstance(ctrl, Controller)
    assert ctrl.control_dt_s == 1e-3
    assert all(isinstance(c, str) for c in ctrl.log_columns)

    def outputs():
        ctrl.reset()
        out = []
        for k in range(30):
            t = k * 1e-3
            if k % 2 == 0:
                uv = np.array([64.0 + 0.1 * k, 63.0 - 0.05 * k])
                ctrl.measure(t, Measurement(t, uv, True))
            tau = np.asarray(ctrl.step(t, np.asarray(q, float) + 1e-4 * k, np.zeros(n)))
            assert tau.shape == (n,) and np.all(np.isfinite(tau))
            vals = list(ctrl.log_values())
            assert len(vals) == len(ctrl.log_columns)
            out.append(np.concatenate([tau, [v if math.isfinite(v) else 0.0 for v in vals]]))
        return np.array(out)

    np.testing.assert_array_equal(outputs(), outputs())  # reset makes the law deterministic
