"""Conformance of every registered robot (model and plant) and controller, and of the cameras, to
``vservo.contracts``, through its public checkers.

The runner relies on these contracts only (Gymnasium-like ``reset``/``step``):
shapes, units, the float members against the numpy ones, the kinematics against
finite differences, time advancing by whole physics ticks, and determinism
after a reset.  The lists come from :mod:`vservo.registry`, not from this file:
a robot or controller registered by an entry point is checked too.
"""

import warnings

import numpy as np
import pytest

from camera import CameraSensor, PinholeCamera
from robots.point_mass import PointMassPlant
from vservo import registry
from vservo.contracts import (
    ContractError,
    ContractWarning,
    Controller,
    Plant,
    RobotModel,
    Sensor,
    check_controller,
    check_plant,
    check_robot,
    check_sensor,
)
from vservo.references import CartesianCircle, CartesianCircleParams, SquareWaveParams, SquareWaveReference

ROBOTS = sorted(registry.robots())
CONTROLLERS = sorted(registry.controllers())


def test_the_project_registers_its_components():
    assert {"three_rrr", "five_bar"} <= set(ROBOTS)
    assert {"ibvs_pid", "ctc", "pid"} <= set(CONTROLLERS)
    assert registry.broken() == {}


@pytest.mark.parametrize("name", ROBOTS)
def test_robot_contract(name):
    model = registry.robot(name).model()
    assert isinstance(model, RobotModel) and isinstance(model.plant(), Plant)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ContractWarning)  # the 3-RRR's ik still returns (active, passive)
        check_robot(model)


def test_point_mass_plant_contract():
    check_plant(PointMassPlant())


def _sensors():
    cam = PinholeCamera.looking_down((0.0, 0.0), height_m=0.5, scale_px_per_m=1800.0, fps=500.0,
                                     exposure_s=1e-3, latency_s=2e-3)
    return {"rendered": CameraSensor(cam, blur_samples=3, style=None),
            "ground_truth": CameraSensor(cam, render=False)}


@pytest.mark.parametrize("name", ["rendered", "ground_truth"])
def test_sensor_contract(name):
    sensor = _sensors()[name]
    assert isinstance(sensor, Sensor)
    check_sensor(sensor)


def _context(comp, model):
    """The context an experiment would give ``comp`` on ``model`` (camera over its workspace centre)."""
    p0 = model.workspace_center()
    cam = PinholeCamera.looking_down(tuple(p0), height_m=0.5, scale_px_per_m=1800.0).planar()
    tau = tuple(float(t) for t in model.plant().tau_max_Nm)
    if comp.inputs == "features":
        g = np.linspace(-18.0, 18.0, 3)
        region = cam.to_world(np.array([[cam.c_px[0] + a, cam.c_px[1] + b] for a in g for b in g]))
        return registry.ControlContext(
            model=model, control_dt_s=1e-3, tau_max_Nm=tau, duration_s=1.0, frame_period_s=2e-3, latency_s=2.5e-3,
            camera_estimate=cam, true_camera=cam, reference=SquareWaveReference(
                SquareWaveParams(center_px=cam.c_px), dt_s=1e-3), region_W_m=region), cam.c_px
    from vservo.ctc import DesiredJointMotion
    circle = CartesianCircle(CartesianCircleParams(center_m=tuple(p0), diameter_m=0.01))
    return registry.ControlContext(model=model, control_dt_s=1e-3, tau_max_Nm=tau, duration_s=1.0,
                                   desired=DesiredJointMotion(model, circle, 1e-3)), None


def _config(comp):
    cfg = comp.config_cls()
    if hasattr(cfg, "kp") and getattr(cfg, "kp", 0) is None:  # the joint laws take their gains from a preset
        import dataclasses
        cfg = dataclasses.replace(cfg, kp=20.0, kv=10.0, ki=0.0)
    return cfg


@pytest.mark.parametrize("robot_name", ROBOTS)
@pytest.mark.parametrize("law", CONTROLLERS)
def test_controller_contract(law, robot_name):
    comp = registry.controller(law)
    model = registry.robot(robot_name).model()
    ctx, uv = _context(comp, model)
    if comp.inputs == "joints" and model.n_active != 2:
        pytest.skip("the joint laws drive a non-redundant robot (n_active = 2)")
    ctrl = comp.build(_config(comp), ctx)
    assert isinstance(ctrl, Controller)
    q = ctx.desired.at(0.0)[0] if ctx.desired is not None else model.home()
    check_controller(ctrl, q, uv_px=None if uv is None else (uv[0] + 3.0, uv[1] - 2.0))
    cert = comp.certificate(_config(comp), ctx)
    assert cert is None or isinstance(cert.certified, bool) and isinstance(cert.to_dict(), dict)


class _Broken:
    """A plant whose fast state disagrees with its numpy state."""

    def __init__(self):
        self.inner = PointMassPlant()

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def state_lists(self):
        q, qd = self.inner.q.tolist(), self.inner.qd.tolist()
        return [x + 1e-9 for x in q], qd


def test_checker_names_the_member_that_breaks_the_contract():
    with pytest.raises(ContractError, match=r"state_lists\(\)"):
        check_plant(_Broken())
    model = registry.robot("five_bar").model()

    class WrongJacobian:
        def __getattr__(self, name):
            return getattr(model, name)

        def actuation_jacobian(self, q):
            return 1.01 * model.actuation_jacobian(q)

    with pytest.raises(ContractError, match="(?s)actuation_jacobian.*central difference of ik"):
        check_robot(WrongJacobian(), check_plant_too=False)
    with pytest.raises(ContractError, match="missing"):
        check_controller(object(), [0.0, 0.0])
