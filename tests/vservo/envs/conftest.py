"""Shared environments for the ``vservo.envs`` tests (building one costs about a second: the
experiment's certificate), skipped when gymnasium (the ``gym`` extra) is not installed."""

from __future__ import annotations

import importlib.util

import pytest

if importlib.util.find_spec("gymnasium") is None:   # the `gym` extra is not installed: nothing to test
    collect_ignore_glob = ["test_*.py"]

_CACHE: dict = {}


@pytest.fixture(scope="session")
def make_env():
    """``make_env(env_id, **kwargs)``: one environment per set of arguments for the whole session
    (reset it before use)."""
    import gymnasium as gym

    import vservo.envs  # noqa: F401 - registers the environments

    def make(env_id: str = "vservo/Square-v0", **kwargs):
        key = (env_id, tuple(sorted(kwargs.items())))
        if key not in _CACHE:
            _CACHE[key] = gym.make(env_id, **kwargs)
        return _CACHE[key]
    yield make
    for env in _CACHE.values():
        env.close()
    _CACHE.clear()
