"""The Gymnasium environment's cost: ``vservo/Square-v0`` against the runner, and vectorised throughput.

* **overhead**: the ``square`` experiment run by :func:`vservo.loop.run_loop`
  against the same configuration stepped through ``gymnasium.make("vservo/Square-v0",
  action_type="torque")`` by :class:`vservo.envs.IBVSPIDPolicy` at ``agent_dt_s = 1 ms``
  (the same law, the same log: the difference is the environment's and the
  policy's own work), interleaved repeats; ``env_to_runner`` is the median
  over the repeats of ``env / runner`` within a repeat (the two runs of a
  repeat are back to back, so a busy moment of a shared machine hits both
  alike), and the overhead is ``100 (env_to_runner − 1)`` %;
* **vector**: ``gymnasium.make_vec(..., vectorization_mode="async")`` with
  ``num_envs`` worker processes and a zero force, environment steps per wall
  second over all workers (building the environments is not timed), and one
  environment the same way for comparison.
"""

from __future__ import annotations

import statistics
import time

import numpy as np


def overhead(duration_s: float = 2.0, repeats: int = 3) -> dict:
    """µs per simulated ms of the runner and of the environment, and their ratio."""
    import gymnasium as gym

    import vservo.envs
    from vservo import experiment
    from vservo.loop import run_loop
    exp = experiment.get("square")
    cfg = exp.resolve_config(None, [f"duration_s={duration_s:g}"])
    env = gym.make("vservo/Square-v0", duration_s=duration_s, action_type="torque")
    policy = vservo.envs.IBVSPIDPolicy(env)

    def runner() -> float:
        s = exp.build(cfg)
        t0 = time.perf_counter()
        res = run_loop(s.plant, s.controller, s.sensor, s.options, np.random.default_rng(s.seed), q0=s.q0)
        wall = time.perf_counter() - t0
        if res.error is not None:
            raise RuntimeError(f"benchmark run of square failed: {res.error}")
        return 1e3 * wall / res.sim_s

    def stepped() -> float:
        obs, info = env.reset(seed=cfg.seed)
        step = env.step
        t0 = time.perf_counter()
        while True:
            obs, _, term, trunc, info = step(policy(obs, info))
            if term or trunc:
                break
        wall = time.perf_counter() - t0
        if term:
            raise RuntimeError(f"benchmark episode of vservo/Square-v0 failed: {info.get('error')}")
        return 1e3 * wall / info["t_s"]

    runner(), stepped()   # warm-up: one-off costs
    r, e = [], []
    for _ in range(repeats):   # interleaved: a busy moment of a shared machine hits both alike
        r.append(runner())
        e.append(stepped())
    env.close()
    ratios = [ei / ri for ei, ri in zip(e, r)]
    return {"runner_us_per_sim_ms": statistics.median(r), "env_us_per_sim_ms": statistics.median(e),
            "env_to_runner": statistics.median(ratios), "ratios": ratios,
            "duration_s": duration_s, "repeats": repeats, "all_runner": r, "all_env": e}


def vector(num_envs: int = 2, steps: int = 500) -> dict:
    """Environment steps per wall second of the async vector environment and of one environment."""
    import gymnasium as gym

    import vservo.envs  # noqa: F401 - registers the environments
    duration = (steps + 10) * 1e-3

    def rate(env, action) -> float:
        env.reset(seed=0)
        env.step(action)   # warm-up
        t0 = time.perf_counter()
        for _ in range(steps):
            env.step(action)
        return steps / (time.perf_counter() - t0)

    vec = gym.make_vec("vservo/Square-v0", num_envs=num_envs, vectorization_mode="async", duration_s=duration)
    try:
        vec_rate = num_envs * rate(vec, np.zeros((num_envs, 2)))
    finally:
        vec.close()
    one = gym.make("vservo/Square-v0", duration_s=duration)
    one_rate = rate(one, np.zeros(2))
    one.close()
    return {"num_envs": num_envs, "steps": steps, "async_steps_per_s": vec_rate, "single_steps_per_s": one_rate,
            "async_realtime_factor": vec_rate * 1e-3}


def run(duration_s: float = 2.0, repeats: int = 3, num_envs: int = 2, steps: int = 500) -> dict:
    """Both figures; ``{"skipped": reason}`` without gymnasium (the ``gym`` extra)."""
    try:
        import gymnasium  # noqa: F401
    except ImportError:
        return {"skipped": "gymnasium is not installed (pip install 'vservo[gym]')"}
    return {**overhead(duration_s, repeats), "vector": vector(num_envs, steps)}
