"""vservo as Gymnasium environments (``pip install 'vservo[gym]'``).

Importing this package registers

* ``vservo/Square-v0``: seed 001's square references, IBVS-PID's lab on the
  3-RRR in the horizontal plane (experiment ``square``);
* ``vservo/SquareFiveBar-v0``: the same on the five-bar in the vertical
  plane (experiment ``square-fivebar``);

and the same ids without the namespace, so that
``gymnasium.make("vservo.envs:Square-v0")`` works without an import.
Keyword arguments are the configuration keys of ``vservo run --set``
(``**{"camera.fps": 250.0, "faults.drop_prob": 0.1}``) and the
environment's own (:class:`VServoEnv`: ``action_type``, ``obs_type``,
``agent_dt_s``, ``torque_penalty``, ``force_max_N``, ``render_mode``).

Example: a Cartesian PD on the image features, written by a user::

    import gymnasium as gym
    import numpy as np
    import vservo.envs  # noqa: F401 - registers the environments

    env = gym.make("vservo/Square-v0", duration_s=2.0)
    obs, info = env.reset(seed=0)
    R = env.unwrapped.image_to_world      # image axes -> plane axes (the camera's rotation)
    kp, kd = 0.08, 0.004                  # N/px, N·s/px
    e_prev = None
    done = False
    while not done:
        e = obs["reference_px"] - obs["features_px"]    # image error [px]
        de = np.zeros(2) if e_prev is None else (e - e_prev) / 1e-3
        e_prev = e
        action = R @ (kp * e + kd * de) if obs["valid"] else np.zeros(2)
        obs, reward, terminated, truncated, info = env.step(action)
        done = terminated or truncated
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from vservo.envs.actions import ACTION_TYPES, ExternalAction
from vservo.envs.env import ENV_ARGUMENTS, OBS_TYPES, VServoEnv, force_limit_N, resolve_config
from vservo.envs.policies import IBVSPIDPolicy

__all__ = ["ACTION_TYPES", "OBS_TYPES", "ENV_ARGUMENTS", "ENVIRONMENTS", "ExternalAction", "IBVSPIDPolicy",
           "VServoEnv", "force_limit_N", "resolve_config"]

#: environment name -> experiment
ENVIRONMENTS = {"Square-v0": "square", "SquareFiveBar-v0": "square-fivebar"}

for _name, _experiment in ENVIRONMENTS.items():
    for _id in (f"vservo/{_name}", _name):
        if _id not in registry:
            register(id=_id, entry_point="vservo.envs.env:VServoEnv", kwargs={"experiment": _experiment})
