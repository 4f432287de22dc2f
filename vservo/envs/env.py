"""The camera-in-the-loop robot as a Gymnasium environment: an experiment's loop, stepped by an agent.

:class:`VServoEnv` builds an experiment (``square``: the 3-RRR in the
horizontal plane; ``square-fivebar``: the five-bar in the vertical plane)
from the same configuration keys as ``vservo run --set`` and drives its
:class:`vservo.loop.Simulator` with the agent's action in place of the
experiment's controller.  Everything else is the lab as the CLI runs it: the
plant, the camera's frame rate, exposure, latency and faults, the tracker,
the encoders, the actuator saturation, the run's checks and its one
generator.

Time
----
An agent step lasts ``agent_dt_s`` (a multiple of ``control_dt_s``; 1 ms
by default): the action is applied at each of its control ticks (held by the
plant in between), then the loop pauses at the next control tick, where the
observation is what the controller would get there.  The episode is
truncated at ``duration_s``.

Action
------
``action_type = "force"`` (default): a Cartesian force on the end-effector
``u`` [N], ``Box(-force_max_N, force_max_N, (2,))``, mapped at every control
tick through the robot's torque map ``τ = S (SᵀS)⁻¹ u`` on the encoder
angles (plus ``g(q)`` when ``controller.gravity_compensation``: on by default
for the five-bar in the vertical plane); ``"torque"``: the joint torques
``τ`` [N·m], ``Box(-tau_max, tau_max, (n,))``.  Either way the torque is
saturated at the actuator limits as the runner saturates a controller's
(``saturated`` column and events).  A non-finite action is refused.

Observation (``Dict``)
----------------------
``features_px`` (2,)
    The latest valid delivered feature (marker centroid) [px], held over
    invalid frames as IBVS-PID holds it; zeros before the first valid frame.
``valid``
    1 if the latest delivered frame is valid (``Discrete(2)``).
``age_s`` (1,)
    ``t − t_capture`` of the latest delivered frame [s]: latency plus hold
    (``t`` before the first frame).
``reference_px`` (2,)
    The experiment's image reference at ``t`` [px].
``q_rad``, ``qd_rad_s`` (n,)
    The encoder angles [rad] and velocities [rad/s] the controller reads at ``t``.
``image`` (``obs_type = "image"`` only)
    The latest delivered camera frame, ``Box(0, 255, (height_px, width_px), uint8)``
    (zeros before the first; a dropped frame leaves the previous image).

Reward
------
``r = −‖X* − X‖ − torque_penalty · Σᵢ (τᵢ/τ_max,i)²``: the image error
[px] between ``reference_px`` and ``features_px`` at the end of the step (0
before the first valid frame) and the squared saturated torque of the step,
normalised by the limits (``torque_penalty`` default 0.01 px).

Episode end and ``info``
------------------------
``terminated``: a lab fault ended the run, any
:class:`~vsbase.errors.VServoError` the runner stops on (exit code 4 of
``vservo run``): tracking lost past ``controller.lost_timeout_s``
(:class:`~vsbase.errors.TrackingLost`), the robot leaving its safe region,
a singularity or an error the model raises (``info["error"]`` names it), the
plant diverging.  Any other exception is a bug and propagates.
``truncated``: ``duration_s`` reached.  ``info``: ``t_s``, ``frames``
(delivered during the step), ``events`` (the step's ``marker_lost``,
``marker_found``, ``saturation_start`` / ``saturation_end``, ``error``
events, as in ``events.csv``), ``image_error_px`` and, on a fault, ``error``.

Seeding
-------
``reset(seed=…)`` seeds the run's one generator (camera noise, faults,
latency jitter) exactly as ``vservo run`` seeds it with ``seed``: the first
``reset()`` without a seed uses the configuration's ``seed``; later ones go
on with the generator.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from vsbase.errors import ParameterError, VServoError
from vsbase.measurement import Measurement
from vsbase.params import check_choice, check_multiple, check_nonnegative, check_positive, override, valid_keys
from vservo import experiment as registry
from vservo.envs.actions import ACTION_TYPES, ExternalAction
from vservo.loop import Simulator
from vservo.torque_map import DEFAULT_DAMPING_THRESHOLD, torque_map_rows

__all__ = ["OBS_TYPES", "VServoEnv", "ENV_ARGUMENTS"]

#: ``"features"``: the Dict of features, reference and encoders; ``"image"``: also the camera frame
OBS_TYPES = ("features", "image")
#: the environment's own keyword arguments (every other one is a configuration key)
ENV_ARGUMENTS = ("experiment", "render_mode", "action_type", "obs_type", "agent_dt_s", "torque_penalty",
                 "force_max_N")
_NAN2 = np.array([math.nan, math.nan])
_NAN2.setflags(write=False)


def resolve_config(exp: registry.Experiment, config: dict[str, Any]) -> Any:
    """The experiment's configuration with the dotted ``config`` keys set (typed values or strings),
    validated as ``vservo run --set`` validates them (ParameterError naming the key)."""
    cfg = exp.default_config()
    if config:
        try:
            cfg = override(cfg, config)
        except ParameterError as exc:
            keys = set(valid_keys(type(cfg)))
            if any(k not in keys for k in config):
                raise ParameterError(f"{exc}; the environment's own arguments: {', '.join(ENV_ARGUMENTS)}") \
                    from None
            raise
    return exp.finalize(cfg)


def force_limit_N(model, q0, tau_max_Nm, directions: int = 360) -> float:
    """The largest Cartesian force [N] the actuators can exert in every direction at ``q0``.

    ``min over unit d of 1 / maxᵢ |τᵢ(d)| / τ_max,i`` with ``τ(d) = S (SᵀS)⁻¹ d``
    (the torque map at ``q0``), over ``directions`` evenly spread directions."""
    rows = np.asarray(model.actuation_jacobian(q0), dtype=float).tolist()
    worst = 0.0
    for k in range(directions):
        a = 2.0 * math.pi * k / directions
        tau, _, _ = torque_map_rows(rows, math.cos(a), math.sin(a), DEFAULT_DAMPING_THRESHOLD)
        worst = max(worst, max(abs(t) / m for t, m in zip(tau, tau_max_Nm)))
    return 1.0 / worst


class VServoEnv(gym.Env):
    """An experiment of the lab as a Gymnasium environment (see the module docstring).

    Parameters
    ----------
    experiment : str
        ``"square"`` (``vservo/Square-v0``) or ``"square-fivebar"``
        (``vservo/SquareFiveBar-v0``): an experiment with a camera and an image reference.
    render_mode : {None, "rgb_array"}
        ``"rgb_array"``: :meth:`render` returns the annotated camera frame of ``--video``'s ``camera.mp4``.
    action_type : {"force", "torque"}
    obs_type : {"features", "image"}
    agent_dt_s : float
        Agent step [s], a multiple of ``control_dt_s``.
    torque_penalty : float
        Weight [px] of the normalised squared torque in the reward (>= 0).
    force_max_N : float, optional
        Half-width of the force action box [N]; default :func:`force_limit_N` at the start
        configuration.  Larger forces are accepted and saturate at the joints.
    **config
        Configuration keys of the experiment, dotted as for ``vservo run --set``:
        ``duration_s``, ``seed``, ``camera.fps``, ``faults.drop_prob``, ``controller.lost_timeout_s`` ...
        (pass dotted keys as ``**{"camera.fps": 250.0}``).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, experiment: str = "square", render_mode: str | None = None, *,
                 action_type: str = "force", obs_type: str = "features", agent_dt_s: float = 1e-3,
                 torque_penalty: float = 0.01, force_max_N: float | None = None, **config: Any):
        check_choice("render_mode", render_mode, (None, *self.metadata["render_modes"]))
        self.action_type = check_choice("action_type", action_type, ACTION_TYPES)
        self.obs_type = check_choice("obs_type", obs_type, OBS_TYPES)
        self.torque_penalty = check_nonnegative("torque_penalty", torque_penalty)
        self.render_mode = render_mode
        exp = registry.get(experiment)
        self.experiment = exp
        self.config = cfg = resolve_config(exp, config)
        self.agent_dt_s = check_positive("agent_dt_s", agent_dt_s)
        self._m = check_multiple("agent_dt_s", agent_dt_s, cfg.control_dt_s, "control_dt_s")
        if obs_type == "image" and not cfg.camera.render:
            raise ParameterError("obs_type = 'image' is not allowed with camera.render = false: no image is made "
                                 "(set camera.render = true, or obs_type = 'features')")
        self.setup = setup = exp.build(cfg)
        law = setup.controller
        if setup.sensor is None or not hasattr(getattr(law, "reference", None), "xy"):
            raise ParameterError(f"experiment = {experiment!r} is not allowed: the environment needs an "
                                 "experiment with a camera and an image reference (square, square-fivebar)")
        control_dt = setup.options.control_dt_s
        self.metadata = {**self.metadata, "render_fps": 1.0 / agent_dt_s}
        plant, model = setup.plant, law.model
        n = plant.n_active
        self._tau_max = np.broadcast_to(np.asarray(plant.tau_max_Nm, dtype=float), (n,)).tolist()
        self._inv_tau_max2 = [1.0 / (m * m) for m in self._tau_max]
        ccfg = getattr(cfg, "controller", None)
        law_opts = getattr(law, "options", None)
        self._actor = ExternalAction(
            n, control_dt, action_type=action_type, model=model,
            gravity_compensation=bool(getattr(ccfg, "gravity_compensation", False)),
            damping_threshold=getattr(law_opts, "damping_threshold", DEFAULT_DAMPING_THRESHOLD),
            lost_timeout_s=getattr(ccfg, "lost_timeout_s", None))
        self.reference = law.reference
        # the camera sensor keeps a copy of each image only when someone looks at it
        self._wants_image = cfg.camera.render and (obs_type == "image" or render_mode == "rgb_array")
        if self._wants_image:
            getattr(setup.sensor, "sensor", setup.sensor).keep_frame = True
        options = dataclasses.replace(setup.options, progress=False)
        self._sim = Simulator(plant, self._actor, setup.sensor, options, label=exp.name)
        self._N = self._sim.sched.n_total
        self._done = True
        self._image = None

        cam = cfg.camera
        w, h = cam.width_px, cam.height_px
        lo, hi = np.array([-0.5, -0.5]), np.array([w - 0.5, h - 0.5])
        obs = {"features_px": spaces.Box(lo, hi, dtype=np.float64),
               "valid": spaces.Discrete(2),
               "age_s": spaces.Box(0.0, setup.options.duration_s, (1,), dtype=np.float64),
               "reference_px": spaces.Box(lo, hi, dtype=np.float64),
               "q_rad": spaces.Box(-np.inf, np.inf, (n,), dtype=np.float64),
               "qd_rad_s": spaces.Box(-np.inf, np.inf, (n,), dtype=np.float64)}
        if obs_type == "image":
            obs["image"] = spaces.Box(0, 255, (h, w), dtype=np.uint8)
        self.observation_space = spaces.Dict(obs)
        if action_type == "torque":
            tm = np.array(self._tau_max)
            self.action_space = spaces.Box(-tm, tm, dtype=np.float64)
        else:
            f = force_limit_N(model, setup.q0, self._tau_max) if force_max_N is None else \
                check_positive("force_max_N", force_max_N)
            self.force_max_N = f
            self.action_space = spaces.Box(-f, f, (2,), dtype=np.float64)
        self._shape = self.action_space.shape

    # ------------------------------------------------------------------ Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """A new episode from the experiment's start configuration (``options`` is not used)."""
        if seed is None and self._np_random is None:
            seed = self.config.seed      # the first episode is the run of `vservo run` with this seed
        super().reset(seed=seed)
        self.reference.reset()
        self._image = None
        sim = self._sim
        sim.reset(self.np_random, q0=self.setup.q0, qd0=self.setup.qd0)
        err = sim.result.error
        if err is not None:   # a fault at t = 0: nothing to step
            raise err
        self._done = False
        t, obs, e, frames, _ = self._observation()
        return obs, {"t_s": t, "frames": frames, "events": [], "image_error_px": e}

    def step(self, action):
        """Apply ``action`` for ``agent_dt_s`` and pause at the next control tick (the module docstring).

        Returns
        -------
        tuple
            ``(observation, reward, terminated, truncated, info)``, as the module docstring defines them.
        """
        if self._done:
            raise gym.error.ResetNeeded("the episode has ended (terminated or truncated): call reset() first")
        self._actor.set(self._check_action(action))
        sim = self._sim
        events = sim.result.events
        n_events, n_frames = len(events), sim.frames_delivered
        sim.step(self._m)
        err = sim.result.error
        if err is not None and not isinstance(err, VServoError):
            raise err   # not a lab fault: a bug, as `vservo run` re-raises it
        terminated = err is not None
        truncated = not terminated and (sim.finished or sim.tick >= self._N)
        self._done = terminated or truncated
        t, obs, e, frames, tau = self._observation()
        penalty = 0.0
        for x, w in zip(tau.tolist(), self._inv_tau_max2):
            penalty += x * x * w
        new = events[n_events:]
        info = {"t_s": t, "frames": frames - n_frames, "events": [dict(ev) for ev in new] if new else [],
                "image_error_px": e}
        if terminated:
            info["error"] = f"{type(err).__name__}: {err}"
        return obs, -e - self.torque_penalty * penalty, terminated, truncated, info

    def render(self):
        """The annotated camera frame (RGB, uint8, 4× the image), as ``--video`` draws ``camera.mp4``."""
        if self.render_mode != "rgb_array":
            return None
        import cv2

        from experiments.scene import annotate_frame
        sim = self._sim
        m = sim.measurement
        cam = self.config.camera
        frame = self._image if self._image is not None else np.zeros((cam.height_px, cam.width_px), np.uint8)
        if m is None:
            m = Measurement(sim.t_s, _NAN2, False, "no frame yet", frame)
        elif m.frame is None:
            m = dataclasses.replace(m, frame=frame)
        img = annotate_frame(m, self.reference.xy(sim.t_s), zoom=4)
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)

    def close(self) -> None:
        self._done = True

    # ------------------------------------------------------------------ lab side
    @property
    def simulator(self) -> Simulator:
        """The loop being stepped (its ``result`` holds the log and events of the episode)."""
        return self._sim

    @property
    def log(self):
        """The episode's log (:class:`vservo.runlog.RunLog`, the columns of ``log.csv``)."""
        return self._sim.result.log

    @property
    def image_to_world(self) -> np.ndarray:
        """``R̂ᵀ`` (2×2) of the controller's camera estimate: an image error [px] as a plane direction,
        ``Y = R̂ᵀ (X* − X)`` of IBVS-PID (a force along it moves the marker towards the reference)."""
        return np.array(self.setup.controller.camera_estimate.R_hat, dtype=float).T

    @property
    def certificate(self):
        """The experiment's stability certificate of its own controller at this configuration."""
        return self.setup.certificate

    def _check_action(self, action) -> list[float]:
        if type(action) is np.ndarray and action.dtype == np.float64 and action.shape == self._shape:
            vals = action.tolist()
        else:
            try:
                a = np.asarray(action, dtype=float)
            except (TypeError, ValueError):
                raise ParameterError(f"action = {action!r} is not allowed: expected {self._shape} numbers") from None
            if a.shape != self._shape:
                what = "a Cartesian force [N]" if self.action_type == "force" else "joint torques [N·m]"
                raise ParameterError(f"action of shape {a.shape} is not allowed: expected {what} of shape "
                                     f"{self._shape}")
            vals = a.tolist()
        if not math.isfinite(sum(vals)) and not all(map(math.isfinite, vals)):   # a finite sum: finite terms
            raise ParameterError(f"action = {vals} is not allowed: expected finite numbers")
        return vals

    def _observation(self) -> tuple:
        """``(t_s, observation, image error [px] of the reward, frames delivered, held torque)`` at the pause."""
        t, m, lv, frames, q_m, qd_m, tau = self._sim.pause()
        ref = self.reference.xy(t)
        if lv is None:
            feats, e = np.zeros(2), 0.0
        else:
            feats = lv.uv_px.copy()
            e = math.hypot(ref[0] - feats[0], ref[1] - feats[1])
        obs = {"features_px": feats, "valid": 0 if m is None or not m.valid else 1,
               "age_s": np.array([t if m is None else t - m.t_capture_s]),
               "reference_px": np.array(ref), "q_rad": q_m.copy(), "qd_rad_s": qd_m.copy()}
        if self._wants_image:
            if m is not None and m.frame is not None:
                self._image = m.frame
            if self.obs_type == "image":
                cam = self.config.camera
                obs["image"] = (np.zeros((cam.height_px, cam.width_px), np.uint8) if self._image is None
                                else self._image.copy())
        return t, obs, e, frames, tau
