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

Example (the README's section on Gymnasium has a user's Cartesian PD on the
image features, which ``tests/vservo/envs/test_env.py`` runs as written)::

    import gymnasium as gym
    import numpy as np
    import vservo.envs  # noqa: F401 - registers the environments

    env = gym.make("vservo/Square-v0", duration_s=2.0)
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(np.zeros(2))   # a Cartesian force [N]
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
            # no passive-checker wrapper: one layer less per step (the tests run the full check_env)
            register(id=_id, entry_point="vservo.envs.env:VServoEnv", kwargs={"experiment": _experiment},
                     disable_env_checker=True)
