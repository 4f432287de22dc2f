"""Seed 000's experiment: computed-torque control of the five-bar along a circle.

The desired circle (Ø 100 mm centred at (77.5, 350) mm, period configurable:
the seed does not state it) is mapped to joint space by IK, J⁻¹ and eq. (44);
the law is ``τ = M(θ)(α_d + Kp e + Kv ė + Ki ∫e) + C(θ,ω)ω + g(θ)``.

Two starts:

``start = "trajectory"``
    on the circle at its first point, moving with it, with the seed's
    simulation gains (Kp = 20, Kv = 10) and no friction — the seed's Figs. 7–10;
``start = "rest"``
    at rest from θ2 = 0°, θ5 = 180° (the prototype's home) with the experimental
    gains (Kp = 100, Kv = 500, Ki = 10) and joint friction — the seed's Figs. 11–13.

Gains and friction left unset are chosen by the start (the resolved values are
written to ``config.toml``).  ``controller.gain_reading`` reads the seed's printed
gains as printed (``"as_printed"``, the default) or with Kp and Kv swapped
(``"swapped"``: Kp = 500, Kv = 100 from rest).  As printed, Kv ≫ Kp makes the
error decay with the slow root ≈ Kp/Kv = 0.2 /s; swapped, the same run converges
within 1 s (both measured in the README's fidelity section).

Joint friction lives in one place, the ``[robot]`` table (``robot.friction``,
``robot.viscous_Nms``, ``robot.coulomb_Nm``, ``robot.coulomb_velocity_scale_rad_s``);
the ``[model]`` table holds seed 000's Tables 1 and 2 without friction and refuses
the friction keys with a message that names the ``robot.`` key.

"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from experiments.config import CTCConfig, check_common, check_kind, robot_model
from experiments.metrics import circle_metrics
from robots import FiveBarParams
from vsbase.errors import ParameterError, SingularConfiguration, UnreachablePoint
from vsbase.params import check_choice, check_finite, check_nonnegative, check_positive, check_range
from vservo import registry
from vservo.ctc import EXPERIMENTAL_GAINS, SIMULATION_GAINS, DesiredJointMotion
from vservo.encoders import VELOCITY_MODES
from vservo.experiment import Experiment, Setup
from vservo.loop import LoopOptions, RunResult
from vservo.references import CartesianCircle, CartesianCircleParams
from vservo.safety import conditioning, well_conditioned

__all__ = ["PAPER", "FRICTION_KEYS", "TrajectoryConfig", "CircleRobotConfig", "CircleModelParams", "CircleConfig",
           "CircleExperiment"]

#: the seed's simulation figures (Figs. 8–10), shown beside ours
PAPER = {"max_joint_error_rad": 0.014, "max_joint_velocity_error_rad_s": 0.008, "max_abs_torque_Nm": 0.4}


#: the five-bar's friction fields, configured in ``[robot]`` only
FRICTION_KEYS = ("viscous_Nms", "coulomb_Nm", "coulomb_velocity_scale_rad_s")
#: the seed's simulation figures (Figs. 8–10), shown beside ours
PAPER = {"max_joint_error_rad": 0.014, "max_joint_velocity_error_rad_s": 0.008, "max_abs_torque_Nm": 0.4}


@dataclass(frozen=True)
class TrajectoryConfig:
    """The desired circle: ``p(t) = c + r (cos(ωt + φ₀), ±sin(ωt + φ₀))``.

    The defaults are :class:`vservo.references.CartesianCircleParams`'s (the one
    definition of the seed's circle); ``phase_deg`` is its ``phase_rad`` in degrees."""

    period_s: float = CartesianCircleParams.period_s
    center_m: tuple[float, float] = CartesianCircleParams.center_m
    diameter_m: float = CartesianCircleParams.diameter_m
    phase_deg: float = math.degrees(CartesianCircleParams.phase_rad)
    direction: int = CartesianCircleParams.direction

    def __post_init__(self) -> None:
        check_range("trajectory.period_s", self.period_s, 0.0, 1e6, lo_open=True)
        check_positive("trajectory.diameter_m", self.diameter_m)
        for i, c in enumerate(self.center_m):
            check_finite(f"trajectory.center_m[{i}]", c)
        check_finite("trajectory.phase_deg", self.phase_deg)
        check_choice("trajectory.direction", self.direction, (1, -1))


@dataclass(frozen=True)
class CircleRobotConfig:
    """Joint friction of the five-bar, ``τ_f = b ω + c tanh(ω/ω_s)`` [N·m] (ours: the seed measures
    none), the one place it is configured; ``friction`` unset: on from rest, off on the trajectory.

    ``kind`` names the registered robot (its parameters are the ``model`` table)."""

    kind: str = "five_bar"
    friction: bool | None = None
    viscous_Nms: float = 0.01
    coulomb_Nm: float = 0.02
    coulomb_velocity_scale_rad_s: float = 0.01

    def __post_init__(self) -> None:
        check_kind(self.kind)
        check_nonnegative("robot.viscous_Nms", self.viscous_Nms)
        check_nonnegative("robot.coulomb_Nm", self.coulomb_Nm)
        check_positive("robot.coulomb_velocity_scale_rad_s", self.coulomb_velocity_scale_rad_s)


@dataclass(frozen=True)
class CircleModelParams(FiveBarParams):
    """Seed 000's Tables 1 and 2 (:class:`FiveBarParams`) without the friction, which is ``[robot]``'s.

    The friction fields stay unset (None, not written to ``config.toml``); giving
    one is refused with the ``robot.`` key to use instead.
    """

    viscous_Nms: float | None = None
    coulomb_Nm: float | None = None
    coulomb_velocity_scale_rad_s: float | None = None

    def __post_init__(self) -> None:
        for name in FRICTION_KEYS:
            value = getattr(self, name)
            if value is not None:
                raise ParameterError(f"model.{name} = {value!r} is not allowed: the circle's joint friction is set "
                                     f"in one place, robot.{name} (with robot.friction = true)")
        object.__setattr__(self, "working_mode", self.five_bar_params().working_mode)   # validates the rest

    def five_bar_params(self, friction: CircleRobotConfig | None = None) -> FiveBarParams:
        """The model's :class:`FiveBarParams`, with ``friction``'s values (None: frictionless)."""
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(FiveBarParams)
                  if f.name not in FRICTION_KEYS}
        if friction is not None:
            values.update({k: getattr(friction, k) for k in FRICTION_KEYS})
        return FiveBarParams(**values)


@dataclass(frozen=True)
class CircleConfig:
    """Configuration of ``vservo run circle``."""

    duration_s: float = 8.0
    seed: int = 0
    physics_dt_s: float = 1e-4
    control_dt_s: float = 1e-3
    start: str = "trajectory"
    encoder_velocity: str = "difference"
    quantize_encoders: bool = True
    trajectory: TrajectoryConfig = TrajectoryConfig()
    controller: CTCConfig = CTCConfig()
    robot: CircleRobotConfig = CircleRobotConfig()
    model: CircleModelParams = CircleModelParams()  #: seed 000's Tables 1 and 2 (friction from ``robot``)

    def __post_init__(self) -> None:
        check_common(self.duration_s, self.seed, self.physics_dt_s, self.control_dt_s)
        check_choice("start", self.start, ("trajectory", "rest"))
        if self.trajectory.period_s < 20 * self.control_dt_s:
            raise ParameterError(f"trajectory.period_s = {self.trajectory.period_s!r} is not allowed: expected "
                                 f">= 20 control periods (20 × control_dt_s = {20 * self.control_dt_s:g} s)")
        check_choice("encoder_velocity", self.encoder_velocity, VELOCITY_MODES)


def _circle(tr: TrajectoryConfig) -> CartesianCircle:
    """The desired circle of a ``trajectory`` table."""
    return CartesianCircle(CartesianCircleParams(center_m=tr.center_m, diameter_m=tr.diameter_m,
                                                 period_s=tr.period_s, phase_rad=math.radians(tr.phase_deg),
                                                 direction=tr.direction))


class CircleExperiment(Experiment):
    name = "circle"
    description = ("seed 000: five-bar under computed torque along a Ø100 mm circle at (77.5, 350) mm "
                   "(period 4 s by default)")
    config_cls = CircleConfig

    def config_class(self, table, sets) -> type:
        """The configuration type for the chosen ``robot.kind`` and ``controller.law`` (joint-space laws)."""
        return registry.config_class(self.config_cls, table, sets, inputs="joints")

    def finalize(self, cfg: CircleConfig) -> CircleConfig:
        preset = SIMULATION_GAINS if cfg.start == "trajectory" else EXPERIMENTAL_GAINS
        c = cfg.controller
        kp, kv = (preset.kv, preset.kp) if c.gain_reading == "swapped" else (preset.kp, preset.kv)
        ctrl = dataclasses.replace(c, kp=kp if c.kp is None else c.kp,
                                   kv=kv if c.kv is None else c.kv,
                                   ki=preset.ki if c.ki is None else c.ki)
        friction = cfg.start == "rest" if cfg.robot.friction is None else cfg.robot.friction
        return dataclasses.replace(cfg, controller=ctrl, robot=dataclasses.replace(cfg.robot, friction=friction))

    def build(self, cfg: CircleConfig) -> Setup:
        cfg = self.finalize(cfg)
        law = registry.controller(cfg.controller.law, inputs="joints")
        params = cfg.model
        if isinstance(params, CircleModelParams):   # the five-bar's table: its friction comes from [robot]
            params = params.five_bar_params(cfg.robot if cfg.robot.friction else None)
        model = robot_model(cfg.robot, params)
        tr = cfg.trajectory
        circle = _circle(tr)
        self._check_path(model, circle, tr)
        desired = DesiredJointMotion(model, circle, cfg.control_dt_s)
        c = cfg.controller
        plant = model.plant(physics_dt_s=cfg.physics_dt_s)
        ctx = registry.ControlContext(model=model, control_dt_s=cfg.control_dt_s,
                                      tau_max_Nm=tuple(float(t) for t in plant.tau_max_Nm),
                                      duration_s=cfg.duration_s, desired=desired)
        ctrl = law.build(c, ctx)
        if cfg.start == "trajectory":
            q0, qd0, _ = desired.at(0.0)
        else:
            q0, qd0 = np.array([0.0, math.pi]), np.zeros(2)
        return Setup(plant=plant, controller=ctrl, sensor=None,
                     options=LoopOptions(duration_s=cfg.duration_s, control_dt_s=cfg.control_dt_s,
                                         encoder_velocity=cfg.encoder_velocity,
                                         quantize_encoders=cfg.quantize_encoders),
                     seed=cfg.seed, robot=model.name, controller_name=law.name,
                     q0=np.asarray(q0), qd0=np.asarray(qd0),
                     extra={"paper": PAPER,
                            "headline": ["max_joint_error_rad", "max_joint_velocity_error_rad_s",
                                         "max_abs_torque_Nm", "max_path_error_m", "max_tracking_error_m"]})

    @staticmethod
    def _check_path(model, circle: CartesianCircle, tr: TrajectoryConfig | None = None, n: int = 72) -> None:
        """Refuse a circle that leaves the workspace or passes near a singularity (at ``n`` points)."""
        key = "trajectory"
        if tr is not None:
            key = (f"trajectory.center_m = {list(tr.center_m)!r}, trajectory.diameter_m = {tr.diameter_m!r}")
        for k in range(n):
            p = circle.sample(k * circle.params.period_s / n)[0]
            try:
                cond = conditioning(model, p)
            except (UnreachablePoint, SingularConfiguration) as exc:
                raise ParameterError(f"{key} is not allowed: the circle reaches ({p[0]:.4f}, {p[1]:.4f}) m, "
                                     f"which the five-bar cannot use: {exc}") from None
            if not well_conditioned(cond):
                raise ParameterError(f"{key} is not allowed: the circle passes ({p[0]:.4f}, {p[1]:.4f}) m, "
                                     f"too close to a singularity (cond(J⁻¹) = {cond:.3g} > 1e3)")

    def _desired_path(self, cfg: CircleConfig, t: np.ndarray) -> np.ndarray:
        circle = _circle(cfg.trajectory)
        return np.array([circle.sample(ti)[0] for ti in t])

    def metrics(self, cfg: CircleConfig, setup: Setup, result: RunResult) -> dict:
        log = result.log
        p_ref = self._desired_path(cfg, log["t_s"])
        return circle_metrics(log, p_ref, cfg.trajectory.center_m, 0.5 * cfg.trajectory.diameter_m)

    def log_video(self, cfg: CircleConfig, setup: Setup, result: RunResult, out_dir: Path) -> list[Path]:
        """``camera.mp4``: a witness camera over the five-bar, drawn from the log (the circle has no camera
        in the loop)."""
        from experiments.log_video import write_log_video
        log = result.log
        model = setup.plant.model
        # joint_points: A, C2, B, D, P; the links: crank 2 (C2-B), coupler 3 (B-P), coupler 4 (D-P), crank 5 (A-D)
        return write_log_video(out_dir, log, model.joint_points, [(1, 2), (2, 4), (3, 4), (0, 3)],
                               self._desired_path(cfg, log["t_s"]))

    def plots(self, cfg: CircleConfig, setup: Setup, result: RunResult, out_dir: Path) -> list[Path]:
        log = result.log
        p_ref = self._desired_path(cfg, log["t_s"])
        from experiments import plots  # matplotlib is imported only when figures are drawn
        lab = plots.labels_for(setup)
        return [plots.plane_path(log, out_dir, p_ref, cfg.trajectory.center_m, 0.5 * cfg.trajectory.diameter_m,
                                 labels=lab),
                plots.joint_errors(log, out_dir, "position", labels=lab),
                plots.joint_errors(log, out_dir, "velocity", labels=lab),
                plots.torques(log, out_dir, setup.plant.tau_max_Nm, labels=lab)]
