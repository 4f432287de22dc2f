"""Reference policies acting through the environment."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from vsbase.errors import ParameterError
from vsbase.measurement import Measurement
from vservo.ibvs import IBVSPID

__all__ = ["IBVSPIDPolicy"]

_NAN2 = np.array([math.nan, math.nan])
_NAN2.setflags(write=False)


class IBVSPIDPolicy:
    """Seed 001's IBVS-PID (:class:`vservo.ibvs.IBVSPID`) as a policy: ``action = policy(obs, info)``.

    The law is built with the environment's configuration (``controller.*``
    gains and options, the camera estimate) and fed only what the
    environment returns (the reference is ``reference_px``): a frame reported in ``info["frames"]`` is given
    to the law (``features_px`` when ``valid``, capture time ``t − age_s``)
    and the law's torque (``action_type = "torque"``) or Cartesian force
    ``(ux_N, uy_N)`` (``"force"``) is the action.  With ``agent_dt_s =
    control_dt_s`` and frames arriving at control ticks (a latency of whole
    frames, a frame period that is a multiple of the control period: the
    CLI's defaults) the episode's log is ``vservo run``'s at the same
    configuration.  When more than one frame arrives within a step the law
    sees the latest only.  The law never raises TrackingLost itself: the
    environment's watchdog ends the episode at the same tick.  In force mode
    the episode is ``vservo run``'s while the marker is tracked; during a gap
    the law's blind policies act in joint space (the braking −D·q̇, zero torque
    under ``"stop"`` where the environment would still add ``g(q)``), which a
    Cartesian force cannot carry: use ``action_type = "torque"`` to match the
    law through gaps as well.

    Parameters
    ----------
    env : gymnasium.Env
        A ``vservo`` environment (wrapped or not) of an IBVS-PID experiment.
    """

    def __init__(self, env):
        base = env.unwrapped
        law = base.setup.controller
        if not isinstance(law, IBVSPID):
            raise ParameterError(f"env = {env!r} is not allowed: its experiment's controller is "
                                 f"{type(law).__name__}, not IBVS-PID")
        self.action_type = base.action_type
        self._reference = _Observed()   # the law's reference is the observed one
        self.law = IBVSPID(law.gains, law.model, law.camera_estimate, self._reference,
                           control_dt_s=base.agent_dt_s, frame_period_s=law.frame_period_s,
                           options=dataclasses.replace(law.options, raise_on_lost=False))
        self._iu = law.log_columns.index("ux_N")
        self._t: float | None = None

    def reset(self) -> None:
        """Forget the episode (done by itself when ``info["t_s"]`` goes back)."""
        self.law.reset()
        self._t = None

    def __call__(self, obs: dict, info: dict) -> np.ndarray:
        t = info["t_s"]
        law = self.law
        if self._t is not None and t <= self._t:
            self.reset()   # a new episode
        self._t = t
        if info["frames"]:
            valid = bool(obs["valid"])
            law.measure(t, Measurement(t - float(obs["age_s"][0]), obs["features_px"] if valid else _NAN2, valid))
        self._reference.uv = obs["reference_px"].tolist()
        tau = law.step(t, obs["q_rad"], obs["qd_rad_s"])
        if self.action_type == "torque":
            return tau
        v = law.log_values()
        return np.array([v[self._iu], v[self._iu + 1]])


class _Observed:
    """A reference that is what the environment observed (``uv`` [px], set before each law step)."""

    uv = (math.nan, math.nan)

    def xy(self, t_s: float):
        return self.uv
