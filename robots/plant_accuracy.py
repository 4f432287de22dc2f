"""How accurate the pymunk plants are per substep size, against the analytic models integrated by scipy.

Three scenarios, each run on a plant and on :mod:`robots.reference` (DOP853,
``rtol = 1e-10``) with the same torques held over the same intervals:

``free_swing``
    the five-bar in its hanging assembly mode, released from rest at
    ``q = (−1.2, −1.9)`` rad with no torque, 2 s; the error is the largest
    ``|q − q_ref|`` [rad] over the 10 ms samples.
``closed_loop``
    the five-bar in its working mode from ``home()``, under
    ``τ = g(q) + 0.02 sin(2π·1.5 t) (1, −1)`` N·m recomputed every 1 ms from each
    simulation's own state (the plant's readings for the plant), 1 s.  The
    working mode is an unstable equilibrium (growth ≈ 7.5 /s), so a stale
    reading shows here as a delay in the feedback.  Error: the largest
    ``|q − q_ref|`` [rad] at the control ticks.
``three_rrr``
    the 3-RRR from ``X = (10, −5)`` mm moving at ``(2, −1)`` mm/s under the
    minimum-norm torques of a ±0.05 N force, held over 10 ms, 2 s; the error is
    the largest ``|X − X_ref|`` [m].

Each also reports the largest loop-closure gap [m] and the plant's cost in µs of
wall time per simulated ms.  ``python -m robots.plant_accuracy`` prints the table
over substep sizes.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass

import numpy as np

import robots
from robots.params import FiveBarParams
from robots.reference import simulate_five_bar, simulate_three_rrr

__all__ = ["Accuracy", "free_swing", "closed_loop", "three_rrr", "main"]

TICK_S = 1e-4          #: the runner's event tick [s]
SWING_Q0 = (-1.2, -1.9)
_REF_CACHE: dict = {}


@dataclass(frozen=True)
class Accuracy:
    """One scenario at one substep size: error [rad or m], largest loop gap [m], cost [µs per simulated ms]."""

    error: float
    gap_m: float
    us_per_ms: float
    substeps_per_ms: float


def _cost(plant, wall_s: float) -> tuple[float, float]:
    ms = plant.t_s * 1e3
    return wall_s * 1e6 / ms, plant.substeps_taken / ms


def free_swing(max_substep_s: float, duration_s: float = 2.0) -> Accuracy:
    """The hanging five-bar released from rest (module docstring)."""
    fb = robots.five_bar(FiveBarParams(assembly_mode=-1))
    n = round(duration_s / 0.01)
    key = ("swing", n)
    if key not in _REF_CACHE:
        _REF_CACHE[key] = simulate_five_bar(fb, SWING_Q0, (0.0, 0.0), np.zeros((n, 2)), 0.01)[1]
    q_ref = _REF_CACHE[key]
    plant = fb.plant(max_substep_s=max_substep_s)
    plant.reset(SWING_Q0)
    err = gap = wall = 0.0
    zero = np.zeros(2)
    for k in range(n):
        t0 = time.perf_counter()
        plant.step(zero, 100)
        wall += time.perf_counter() - t0
        err = max(err, float(np.max(np.abs(plant.q - q_ref[k + 1]))))
        gap = max(gap, plant.loop_gap_m())
    return Accuracy(err, gap, *_cost(plant, wall))


def _loop_torque(fb, q, t: float) -> np.ndarray:
    a = 0.02 * math.sin(2.0 * math.pi * 1.5 * t)
    return fb.gravity(q) + np.array([a, -a])


def _closed_loop_reference(fb, n: int, dt: float) -> np.ndarray:
    """The analytic model under the same feedback law, integrated hold by hold."""
    q, qd = fb.home(), np.zeros(2)
    out = [q]
    for k in range(n):
        tau = _loop_torque(fb, q, k * dt)
        _, qs, qds = simulate_five_bar(fb, q, qd, tau[None, :], dt)
        q, qd = qs[-1], qds[-1]
        out.append(q)
    return np.array(out)


def closed_loop(max_substep_s: float, duration_s: float = 1.0) -> Accuracy:
    """The working-mode five-bar under gravity compensation from its own readings plus a sine (module docstring)."""
    fb = robots.five_bar()
    dt = 1e-3
    n = round(duration_s / dt)
    key = ("loop", n)
    if key not in _REF_CACHE:
        _REF_CACHE[key] = _closed_loop_reference(fb, n, dt)
    q_ref = _REF_CACHE[key]
    plant = fb.plant(max_substep_s=max_substep_s)
    plant.reset(fb.home())
    err = gap = wall = 0.0
    for k in range(n):
        tau = _loop_torque(fb, plant.q, k * dt)
        t0 = time.perf_counter()
        plant.step(tau, round(dt / TICK_S))
        wall += time.perf_counter() - t0
        err = max(err, float(np.max(np.abs(plant.q - q_ref[k + 1]))))
        gap = max(gap, plant.loop_gap_m())
    return Accuracy(err, gap, *_cost(plant, wall))


def three_rrr(max_substep_s: float, duration_s: float = 2.0) -> Accuracy:
    """The 3-RRR under a held minimum-norm force (module docstring)."""
    rrr = robots.three_rrr()
    x0, v0 = np.array([0.01, -0.005]), np.array([0.002, -0.001])
    q0, a0 = rrr.ik_arms(x0)
    S0 = rrr.S(q0, a0)
    n = round(duration_s / 0.01)
    t = np.arange(n) * 0.01
    F = np.column_stack([0.05 * np.cos(2 * np.pi * t), -0.04 * np.cos(2 * np.pi * 0.7 * t)])
    taus = F @ (S0 @ np.linalg.inv(S0.T @ S0)).T
    key = ("rrr", n)
    if key not in _REF_CACHE:
        _REF_CACHE[key] = simulate_three_rrr(rrr, x0, v0, taus, 0.01)[1]
    x_ref = _REF_CACHE[key]
    plant = rrr.plant(max_substep_s=max_substep_s)
    plant.reset(q0, S0 @ v0)
    err = gap = wall = 0.0
    for k, tau in enumerate(taus):
        t0 = time.perf_counter()
        plant.step(tau, 100)
        wall += time.perf_counter() - t0
        err = max(err, float(np.linalg.norm(plant.p_WE - x_ref[k + 1])))
        gap = max(gap, plant.loop_gap_m())
    return Accuracy(err, gap, *_cost(plant, wall))


def _substep_ms(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and v > 0.0):
        raise argparse.ArgumentTypeError(f"{text!r} is not allowed: expected a substep size > 0 [ms]")
    return v


def main(argv: list[str] | None = None) -> int:
    """Print the accuracy/cost table for the substep sizes given in ms (default 0.1 0.2 0.25 0.5 1)."""
    parser = argparse.ArgumentParser(
        prog="python -m robots.plant_accuracy",
        description="The pymunk plants' accuracy against the analytic models (scipy DOP853) and their cost, "
                    "per substep size: free swing and closed loop of the five-bar, the 3-RRR under a force.")
    parser.add_argument("sizes_ms", nargs="*", type=_substep_ms, metavar="MS",
                        default=[0.1, 0.2, 0.25, 0.5, 1.0],
                        help="largest substep sizes [ms] (default 0.1 0.2 0.25 0.5 1)")
    sizes = [v * 1e-3 for v in parser.parse_args(argv).sizes_ms]
    for h in sizes:   # compile and warm the caches first
        robots.five_bar().plant(max_substep_s=h).step([0.0, 0.0], 10)
    print("| max substep [ms] | free swing [rad] | closed loop [rad] | 3-RRR [mm] | largest gap [mm] "
          "| five-bar µs / sim ms | 3-RRR µs / sim ms |")
    print("|---|---|---|---|---|---|---|")
    for h in sizes:
        a, b, c = free_swing(h), closed_loop(h), three_rrr(h)
        gap = max(a.gap_m, b.gap_m, c.gap_m)
        print(f"| {h * 1e3:g} | {a.error:.2g} | {b.error:.2g} | {c.error * 1e3:.2g} | {gap * 1e3:.2g} "
              f"| {a.us_per_ms:.1f} | {c.us_per_ms:.1f} |")
    return 0


if __name__ == "__main__":   # pragma: no cover
    sys.exit(main(sys.argv[1:]))
