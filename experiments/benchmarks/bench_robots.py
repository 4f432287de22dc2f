"""Speed of the robots: pymunk plant steps and the model terms a controller needs.

Run ``python -m experiments.benchmarks.bench_robots``.  Targets (issue 3): a plant step
≤ 30 µs per simulated millisecond (10 substeps of 1e-4 s, 20 iterations,
error_bias = 0); one evaluation of ``(M, bias, S)`` ≤ 20 µs.  Each figure is
the median over ``repeats`` timing runs.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

import robots

__all__ = ["run"]


def _median_us(fn, n: int, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(n)
        times.append((time.perf_counter() - t0) / n * 1e6)
    return statistics.median(times)


def run(repeats: int = 5) -> dict[str, float]:
    """Measure and return ``{name: µs}``.

    Keys: ``five_bar_plant_us_per_ms``, ``three_rrr_plant_us_per_ms`` (one
    ``step(tau, 10)`` = 1 simulated ms) and ``five_bar_terms_us``,
    ``three_rrr_terms_us`` (``model.task_terms(q, qd)`` = M, bias, S with a fresh
    configuration each call, so no cache helps), plus ``three_rrr_S_us``
    (``actuation_jacobian(q)``, what the IBVS law needs each tick).
    """
    out: dict[str, float] = {}
    fb, rrr = robots.five_bar(), robots.three_rrr()
    for name, model in (("five_bar", fb), ("three_rrr", rrr)):
        plant = model.plant()
        q0 = model.home()
        tau = model.gravity(q0)

        plant.reset(q0)   # held there by τ = g(q0): the timing sees steps only, not the rebuild

        def steps(n, plant=plant, tau=tau):
            for _ in range(n):
                plant.step(tau, 10)
        out[f"{name}_plant_us_per_ms"] = _median_us(steps, 500, repeats)

    rng = np.random.default_rng(0)
    qs_fb = [fb.ik(fb.workspace_center() + rng.uniform(-0.04, 0.04, 2)) for _ in range(200)]
    qs_rrr = [rrr.ik(rng.uniform(-0.04, 0.04, 2)) for _ in range(200)]
    qd2, qd3 = np.array([0.3, -0.2]), np.array([0.3, -0.2, 0.1])

    def fb_terms(n):
        for i in range(n):
            fb.terms(qs_fb[i % 200], qd2)

    def rrr_terms(n):
        for i in range(n):
            rrr.task_terms(qs_rrr[i % 200], qd3)

    def rrr_S(n):
        for i in range(n):
            rrr.actuation_jacobian(qs_rrr[i % 200])
    out["five_bar_terms_us"] = _median_us(fb_terms, 4000, repeats)
    out["three_rrr_terms_us"] = _median_us(rrr_terms, 4000, repeats)
    out["three_rrr_S_us"] = _median_us(rrr_S, 4000, repeats)
    return out


_TARGETS = {"plant_us_per_ms": 30.0, "terms_us": 20.0, "S_us": 20.0}


def main() -> None:
    res = run()
    print(f"{'quantity':32s} {'µs':>8s} {'target':>8s}")
    for k, v in res.items():
        target = next(t for suffix, t in _TARGETS.items() if k.endswith(suffix))
        print(f"{k:32s} {v:8.2f} {target:8.1f}  {'ok' if v <= target else 'OVER'}")


if __name__ == "__main__":
    main()
