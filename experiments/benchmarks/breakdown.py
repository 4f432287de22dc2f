"""Where a simulated millisecond of an experiment goes: ``python -m experiments.benchmarks.breakdown [NAME]``.

Runs the experiment's loop (``duration_s`` 1 s, at its defaults) with parts
taken out, and prints µs per simulated ms for each, as the minimum over
``repeats`` runs (the least disturbed by a busy machine):

1. the plant alone, stepped 1 ms at a time with zero torque;
2. the runner and the plant, with a controller that returns zeros and no camera;
3. the same with the camera in ground-truth mode (``camera.render=false``);
4. the same with the camera rendering and tracking;
5. the experiment's controller, ground-truth camera;
6. the whole experiment.

Differences between the lines are the costs of the parts: (2 − 1) the runner's
control ticks, (3 − 2) the camera's way through the loop, (4 − 3) rendering and
tracking, (6 − 4) the controller.
"""

from __future__ import annotations

import sys
import time

import numpy as np


class ZeroController:
    """A controller (``vservo.contracts.Controller``) that commands zero torque."""

    log_columns: tuple[str, ...] = ()

    def __init__(self, control_dt_s: float, n: int):
        self.control_dt_s = control_dt_s
        self._zero = np.zeros(n)

    def reset(self) -> None:
        pass

    def measure(self, t_s, m) -> None:
        pass

    def step(self, t_s, q, qd) -> np.ndarray:
        return self._zero.copy()

    def log_values(self) -> tuple[float, ...]:
        return ()


def breakdown(name: str = "square", repeats: int = 7) -> dict[str, float]:
    """The six figures [µs per simulated ms] (see the module docstring)."""
    from vservo import experiment
    from vservo.loop import run_loop
    exp = experiment.get(name)

    def loop(sets, zero: bool, camera: bool) -> float:
        cfg = exp.resolve_config(None, ["duration_s=1", *sets])
        best = np.inf
        for _ in range(repeats):
            s = exp.build(cfg)
            ctl = ZeroController(s.controller.control_dt_s, s.plant.n_active) if zero else s.controller
            r = run_loop(s.plant, ctl, s.sensor if camera else None, s.options, np.random.default_rng(s.seed),
                         q0=s.q0, qd0=s.qd0)
            if r.error is not None:
                raise RuntimeError(f"breakdown run of {name} {list(sets)} failed: {r.error}")
            best = min(best, 1e3 * r.wall_s / r.sim_s)
        return best

    s = exp.build(exp.resolve_config(None, ["duration_s=1"]))
    plant, tau = s.plant, np.zeros(s.plant.n_active)
    per_ms = round(1e-3 / plant.physics_dt_s)
    best = np.inf
    for _ in range(repeats):
        plant.reset(s.q0, s.qd0)
        t0 = time.perf_counter()
        for _ in range(1000):
            plant.step(tau, per_ms)
        best = min(best, (time.perf_counter() - t0) * 1e3)
    has_camera = s.sensor is not None
    out = {"plant": best, "runner, zero torque": loop((), True, False)}
    if has_camera:
        out["+ camera, ground truth"] = loop(("camera.render=false",), True, True)
        out["+ camera, rendered and tracked"] = loop((), True, True)
        out[f"{s.controller_name}, ground-truth camera"] = loop(("camera.render=false",), False, True)
    out[f"whole {name}"] = loop((), False, has_camera)
    return out


def main(argv: list[str] | None = None) -> None:
    name = (argv if argv is not None else sys.argv[1:] or ["square"])[0]
    rows = breakdown(name)
    w = max(map(len, rows))
    print(f"{name}: µs per simulated ms (minimum of 7 runs of 1 s)")
    for k, v in rows.items():
        print(f"  {k:<{w}}  {v:6.1f}")


if __name__ == "__main__":
    main()
