"""The project's control laws as registered components (entry-point group ``vservo.controllers``).

* ``ibvs_pid``: IBVS-PID on the image features (seed 001), with its stability certificate;
* ``ctc``: computed torque on a desired joint motion (seed 000);
* ``pid``: joint PID without the model, for comparison.
"""

from __future__ import annotations

import math

from experiments.config import CTCConfig, IBVSConfig
from vservo.certificate import certify
from vservo.ctc import ComputedTorque, CTCGains, JointPID, JointPIDGains
from vservo.ibvs import IBVSPID, IBVSPIDGains, IBVSPIDOptions
from vservo.registry import ControlContext, ControllerComponent

__all__ = ["IBVSPIDComponent", "ComputedTorqueComponent", "JointPIDComponent"]


def _gains(c: IBVSConfig) -> IBVSPIDGains:
    return IBVSPIDGains(a=c.a, k1=c.k1, k2=c.k2, k3=c.k3 if c.integral else 0.0)


class IBVSPIDComponent(ControllerComponent):
    """IBVS-PID (seed 001): ``u = k1 a² Y + k2 a² ϑ + k3 a² ∫Y`` on the rotated image error, ``Sᵀτ = u``."""

    name = "ibvs_pid"
    description = "IBVS-PID on the image features, lead-filtered, with a Lyapunov stability certificate"
    inputs = "features"
    config_cls = IBVSConfig

    def build(self, c: IBVSConfig, ctx: ControlContext) -> IBVSPID:
        options = IBVSPIDOptions(discretization=c.discretization, invalid_policy=c.invalid_policy,
                                 lost_timeout_s=c.lost_timeout_s, decay_tau_s=c.decay_tau_s,
                                 reacquire_frames=c.reacquire_frames,
                                 brake_damping_Nms_per_rad=c.brake_damping_Nms_per_rad,
                                 damping_threshold=c.damping_threshold,
                                 anti_windup=c.anti_windup, tau_max_Nm=tuple(ctx.tau_max_Nm),
                                 gravity_compensation=c.gravity_compensation)
        return IBVSPID(_gains(c), ctx.model, ctx.camera_estimate, ctx.reference, control_dt_s=ctx.control_dt_s,
                       frame_period_s=ctx.frame_period_s, options=options, true_camera=ctx.true_camera)

    def certificate(self, c: IBVSConfig, ctx: ControlContext):
        timing = dict(schedule=ctx.schedule) if ctx.schedule is not None else dict(
            frame_period_s=ctx.frame_period_s, latency_s=ctx.latency_s, control_dt_s=ctx.control_dt_s)
        return certify(_gains(c), ctx.model, ctx.region_W_m, ctx.true_camera, ctx.camera_estimate, **timing,
                       discretization=c.discretization, gravity_compensation=c.gravity_compensation)

    def notes(self, c: IBVSConfig, ctx: ControlContext) -> list[str]:
        gains = _gains(c)
        if gains.k3 <= 0:
            return []
        tau_i = gains.k1 / gains.k3  # the slow closed-loop pole is at about -k3/k1
        removed = 100.0 * (1.0 - math.exp(-ctx.duration_s / tau_i))
        note = (f"integral time constant k1/k3 = {tau_i:.3g} s: over the {ctx.duration_s:g} s run the "
                f"integral action removes about {removed:.0f} % of a constant offset")
        if tau_i > ctx.duration_s:
            note += " (raise controller.k3 to see it act)"
        return [note]

    def summary(self, c: IBVSConfig, ctx: ControlContext) -> dict:
        gains = _gains(c)
        return {"integral_time_constant_s": gains.k1 / gains.k3 if gains.k3 > 0 else None}


class ComputedTorqueComponent(ControllerComponent):
    """Computed torque (seed 000) on a desired joint motion: :class:`vservo.ctc.ComputedTorque`."""

    name = "ctc"
    description = "computed torque on a desired joint motion (model-based PID)"
    inputs = "joints"
    config_cls = CTCConfig

    def build(self, c: CTCConfig, ctx: ControlContext) -> ComputedTorque:
        return ComputedTorque(CTCGains(c.kp, c.kv, c.ki), ctx.model, ctx.desired, control_dt_s=ctx.control_dt_s)


class JointPIDComponent(ControllerComponent):
    """Joint PID without the model: :class:`vservo.ctc.JointPID`."""

    name = "pid"
    description = "joint PID on a desired joint motion, without the model (for comparison)"
    inputs = "joints"
    config_cls = CTCConfig

    def build(self, c: CTCConfig, ctx: ControlContext) -> JointPID:
        return JointPID(JointPIDGains(c.kp, c.kv, c.ki), ctx.model, ctx.desired, control_dt_s=ctx.control_dt_s)
