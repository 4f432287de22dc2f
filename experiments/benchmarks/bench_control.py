"""Control benchmark: one IBVS-PID update (with S and the torque map) and one CTC update.

``python -m experiments.benchmarks.bench_control`` prints a table; :func:`run` returns the
numbers (median over ``repeats``).  Targets (issue 5): IBVS-PID ≤ 15 µs per
update including ``S`` and ``(Sᵀ)†u``; CTC ≤ 25 µs.  "stand-in" rows use a
constant-S / analytic model, so they time the control law alone; the
``three_rrr`` / ``five_bar`` rows add the robot model's ``S`` (FK inside) or
``M``, ``C ω + g`` (when :mod:`robots` is importable).
"""

from __future__ import annotations

import math
import statistics
import time

import numpy as np

from vsbase.measurement import Measurement
from vsbase.planar import PlanarCamera
from vservo.ctc import SIMULATION_GAINS, ComputedTorque
from vservo.ibvs import IBVSPID, IBVSPIDGains
from vservo.references import CartesianCircle, SquareWaveParams, SquareWaveReference
from vservo.torque_map import torque_map_rows

TARGET_IBVS_US = 15.0
TARGET_CTC_US = 25.0


class _ConstS:
    n_active = 3

    def __init__(self):
        self.S = np.array([[7.0, 1.0], [-3.0, 6.0], [-4.0, -6.5]])

    def actuation_jacobian(self, q):
        return self.S

    def actuation_rows(self, q):
        return [tuple(r) for r in self.S.tolist()]

    def gravity_floats(self, q):
        return (0.0, 0.0, 0.0)


class _Arm2R:
    """Analytic 2R arm (plain floats) standing in for the five-bar."""

    n_active = 2
    L1, L2 = 0.25, 0.22

    def ik(self, p):
        x, y = p
        c2 = (x * x + y * y - self.L1 ** 2 - self.L2 ** 2) / (2 * self.L1 * self.L2)
        q2 = math.acos(max(-1.0, min(1.0, c2)))
        return np.array([math.atan2(y, x) - math.atan2(self.L2 * math.sin(q2), self.L1 + self.L2 * math.cos(q2)),
                         q2])

    def actuation_jacobian(self, q):
        s1, c1 = math.sin(q[0]), math.cos(q[0])
        s12, c12 = math.sin(q[0] + q[1]), math.cos(q[0] + q[1])
        return np.linalg.inv(np.array([[-self.L1 * s1 - self.L2 * s12, -self.L2 * s12],
                                       [self.L1 * c1 + self.L2 * c12, self.L2 * c12]]))

    def mass_matrix(self, q):
        c2 = math.cos(q[1])
        return np.array([[0.02 + 0.014 * c2, 0.004 + 0.007 * c2], [0.004 + 0.007 * c2, 0.004]])

    def bias(self, q, qd):
        hh = -0.007 * math.sin(q[1])
        return np.array([hh * qd[1] * (2 * qd[0] + qd[1]) + 0.5 * math.cos(q[0]), -hh * qd[0] ** 2])


def _time_ibvs(model, q, n: int) -> float:
    cam = PlanarCamera(1800.0, theta_rad=0.2, c_px=(64.0, 64.0))
    ref = SquareWaveReference(SquareWaveParams(), 1e-3)
    ctrl = IBVSPID(IBVSPIDGains(), model, cam, ref, control_dt_s=1e-3, frame_period_s=1e-3)
    ms = [Measurement(k * 1e-3, np.array([64.0 + 0.01 * (k % 7), 64.0 - 0.01 * (k % 5)]), True)
          for k in range(n)]
    qd = np.zeros_like(q)
    clock = time.perf_counter
    t0 = clock()
    for k in range(n):
        t = k * 1e-3
        ctrl.measure(t, ms[k])
        ctrl.step(t, q, qd)
    return (clock() - t0) / n * 1e6


def _time_ctc(model, n: int) -> float:
    ctrl = ComputedTorque(SIMULATION_GAINS, model, CartesianCircle(), control_dt_s=1e-3)
    N = int(round(ctrl.desired.trajectory.params.period_s / 1e-3))
    qs = [ctrl.desired.at(k * 1e-3) for k in range(N)]      # fill the table (configure time, not timed)
    clock = time.perf_counter
    t0 = clock()
    for k in range(n):
        qr, qdr, _ = qs[k % N]
        ctrl.step(k * 1e-3, qr + 1e-3, qdr)
    return (clock() - t0) / n * 1e6


def _time_torque_map(n: int) -> float:
    rows = [[7.0, 1.0], [-3.0, 6.0], [-4.0, -6.5]]
    clock = time.perf_counter
    t0 = clock()
    for _ in range(n):
        torque_map_rows(rows, 0.3, -0.2)
    return (clock() - t0) / n * 1e6


def run(repeats: int = 5, n: int = 5000) -> dict:
    """Median µs per update over ``repeats`` runs of ``n`` updates each."""
    res: dict[str, float] = {}
    cases = {"ibvs_us_standin": lambda: _time_ibvs(_ConstS(), np.zeros(3), n),
             "ctc_us_standin": lambda: _time_ctc(_Arm2R(), n),
             "torque_map_us": lambda: _time_torque_map(n)}
    try:
        from robots.three_rrr import three_rrr
        r3 = three_rrr()
        q3 = np.asarray(r3.ik(r3.workspace_center()), dtype=float)
        cases["ibvs_us_three_rrr"] = lambda: _time_ibvs(r3, q3, n)
    except ImportError:  # pragma: no cover - robots not installed
        pass
    try:
        from robots.five_bar import five_bar
        fb = five_bar()
        cases["ctc_us_five_bar"] = lambda: _time_ctc(fb, n)
    except ImportError:  # pragma: no cover
        pass
    for name, fn in cases.items():
        res[name] = statistics.median(fn() for _ in range(repeats))
    res["target_ibvs_us"] = TARGET_IBVS_US
    res["target_ctc_us"] = TARGET_CTC_US
    return res


def main() -> None:
    res = run()
    for k, v in res.items():
        print(f"{k:22s} {v:8.2f}")
    ok_i = res.get("ibvs_us_three_rrr", res["ibvs_us_standin"]) <= TARGET_IBVS_US
    ok_c = res.get("ctc_us_five_bar", res["ctc_us_standin"]) <= TARGET_CTC_US
    print(f"IBVS target {'met' if ok_i else 'MISSED'}, CTC target {'met' if ok_c else 'MISSED'}")


if __name__ == "__main__":
    main()
