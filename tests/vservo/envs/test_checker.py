"""Gymnasium's own checker on every registered environment, for every action and observation type."""

from __future__ import annotations

import warnings

import gymnasium as gym
import pytest
from gymnasium.utils.env_checker import check_env

from vservo.envs import ACTION_TYPES, ENVIRONMENTS, OBS_TYPES


@pytest.mark.parametrize("name", list(ENVIRONMENTS))
@pytest.mark.parametrize("action_type", ACTION_TYPES)
@pytest.mark.parametrize("obs_type", OBS_TYPES)
def test_check_env(name, action_type, obs_type):
    env = gym.make(f"vservo/{name}", duration_s=0.05, action_type=action_type, obs_type=obs_type)
    # the render and close checks build two more environments: once per environment is enough
    full = action_type == "force" and obs_type == "features"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=not full, skip_close_check=not full)
    # the only warnings: unbounded joint angles/rates and an action box in N or N·m rather than [-1, 1]
    allowed = ("infinity", "symmetric and normalized")
    unexpected = [str(w.message) for w in caught if not any(a in str(w.message) for a in allowed)]
    assert unexpected == []
    env.close()


def test_ids_with_and_without_namespace_are_registered():
    for name, experiment in ENVIRONMENTS.items():
        for env_id in (f"vservo/{name}", name):
            spec = gym.spec(env_id)
            assert spec.entry_point == "vservo.envs.env:VServoEnv" and spec.kwargs == {"experiment": experiment}
