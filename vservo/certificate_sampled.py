"""The sampled-data IBVS-PID loop, linearised at one point of the operating region, with the runner's timing.

The continuous Lyapunov proof (:mod:`vservo.certificate_lyapunov`) ignores the
camera period, the exposure, the latency and the discretisation.  This module
builds the exact discrete-time model of the loop *as the runner*
(:func:`vservo.loop.run_loop`) *and the controller* (:class:`vservo.ibvs.IBVSPID`)
*implement it* and returns its monodromy matrix over one hyperperiod; the
linearised loop is (locally, exponentially) stable iff its spectral radius ρ < 1.

Timing: the runner's :class:`vservo.timing.Schedule`
-----------------------------------------------------
Every instant is a whole tick of the schedule's ``physics_dt_s``.  At one tick
the order is the runner's: blur samples, capture, arrivals, control.

* **exposure**: the frame captured at tick ``c`` is the mean of the image
  positions ``A x`` at the ticks ``Schedule.sample_ticks(c)`` (``blur_samples``
  ticks spread over ``[c − exposure, c]``) — the centroid of the blurred marker;
* **arrival**: it reaches the controller at tick ``c + n_latency``;
* **control**, at every tick ``j·n_control``: ``Y = R̂ᵀ(0 − m)`` with ``m`` the
  last arrived frame and ``R̂`` from the controller's **estimate**; if a frame
  arrived since the previous control tick the lead filter runs once
  (``ϑ = Cξ + DY``, ``ξ ← Φξ + ΓY``, discretised at the frame period) and ``ϑ``
  is held otherwise; the integral is ``z ← z + T_c Y`` (state omitted when
  k3 = 0); ``u = k1a²Y + k2a²ϑ + k3a²z``, held until the next control tick.

Plant: ``M ẍ + K_g x = u`` with ``M = M(p)`` constant (the Coriolis term is
quadratic in the velocity and vanishes in the linearisation), ``K_g = ∂N/∂X``
the stiffness of uncompensated task gravity (else 0), ``u`` the task force of
the pseudo-inverse torque map (``Sᵀτ = u``), integrated exactly between events
(matrix exponential).  The camera is ``A = h R(θ) F`` of the **true** camera.

The model jumps from event to event (controls, samples, captures, arrivals),
so its cost does not grow with the number of physics ticks in a period.
"""

from __future__ import annotations

import functools
import math
from fractions import Fraction

import numpy as np
from scipy.linalg import expm

from vsbase.errors import ParameterError
from vservo.filters import DEFAULT_METHOD, lead_filter_ss
from vservo.timing import Schedule

__all__ = ["MAX_HYPERPERIOD_TICKS", "timing_schedule", "hyperperiod_ticks", "hyperperiod_s", "loop_monodromy",
           "decay_time_s", "spectral_radius"]

MAX_HYPERPERIOD_TICKS = 200000


def _common_tick_s(*periods_s: float) -> float:
    """Largest tick [s] dividing every positive period (their ratios as fractions, denominators ≤ 1000)."""
    ref = periods_s[0]
    fr = [Fraction(p / ref).limit_denominator(1000) for p in periods_s if p > 0]
    den = math.lcm(*(f.denominator for f in fr))
    num = math.gcd(*(int(f * den) for f in fr))
    tick = ref * num / den
    for p in periods_s:
        if p > 0 and abs(round(p / tick) * tick - p) > 1e-9 * p:
            raise ParameterError(f"the periods {periods_s!r} s are not allowed: they must be rational multiples "
                                 "of each other (denominators <= 1000)")
    return tick


def timing_schedule(control_dt_s: float, frame_period_s: float, latency_s: float = 0.0, exposure_s: float = 0.0,
                    blur_samples: int = 1, physics_dt_s: float | None = None) -> Schedule:
    """The runner's :class:`~vservo.timing.Schedule` for one hyperperiod of the loop.

    ``physics_dt_s = None`` takes the largest tick dividing every period (the
    runner would need its ``physics_dt_s`` to divide them too; the blur samples
    are placed on that tick, as the runner places them on its own).
    """
    if physics_dt_s is None:
        physics_dt_s = _common_tick_s(control_dt_s, frame_period_s, latency_s, exposure_s)
    return Schedule(physics_dt_s, control_dt_s, control_dt_s, frame_period_s, exposure_s, latency_s, blur_samples)


def hyperperiod_ticks(schedule: Schedule) -> int:
    """``lcm(n_control, n_frame)`` [ticks]: the period of the loop's timing pattern."""
    if schedule.n_frame is None:
        raise ParameterError("schedule.frame_period_s = None is not allowed: the sampled loop needs a camera")
    H = math.lcm(schedule.n_control, schedule.n_frame)
    if H > MAX_HYPERPERIOD_TICKS:
        raise ParameterError(f"the hyperperiod of control_dt_s = {schedule.control_dt_s!r} s and frame_period_s = "
                             f"{schedule.frame_period_s!r} s is {H} ticks of {schedule.physics_dt_s!r} s "
                             f"(> {MAX_HYPERPERIOD_TICKS})")
    return H


def hyperperiod_s(schedule: Schedule) -> float:
    """Length [s] of the period over which :func:`loop_monodromy` maps the state."""
    return hyperperiod_ticks(schedule) * schedule.physics_dt_s


def _blur_offsets(s: Schedule) -> list[int]:
    """Sample ticks minus the capture tick, away from t = 0 (no clamping)."""
    c = s.n_exposure
    return [t - c for t in s.sample_ticks(c)]


@functools.lru_cache(maxsize=4096)
def _plant_step(blk_bytes: bytes, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """``(e^{A dt}, ∫₀^dt e^{Aτ}dτ B)`` of the plant block ``[[A, B], [0, 0]]`` (6×6, as bytes)."""
    E = expm(np.frombuffer(blk_bytes).reshape(6, 6) * dt_s)
    return E[:4, :4], E[:4, 4:]


def loop_monodromy(*, a: float, k1: float, k2: float, k3: float, M: np.ndarray, A_cam: np.ndarray,
                   R_hat: np.ndarray, schedule: Schedule, discretization: str = DEFAULT_METHOD,
                   K_g: np.ndarray | None = None,
                   filter_ss: tuple[float, float, float, float] | None = None) -> np.ndarray:
    """Monodromy matrix of the linearised sampled loop over one hyperperiod.

    Parameters
    ----------
    a, k1, k2, k3 : float
        IBVS-PID gains (units as :class:`vservo.ibvs.IBVSPIDGains`).
    M : (2, 2) array
        Task mass matrix at the linearisation point [kg].
    A_cam : (2, 2) array
        True camera map ``h R(θ) F`` [px/m].
    R_hat : (2, 2) array
        The controller's estimate ``R(θ̂) F̂``.
    schedule : Schedule
        The runner's timing (:func:`timing_schedule` builds one from periods).
    discretization : {"zoh_mean", "zoh", "tustin"}
        The lead filter's discretisation (at the frame period).
    K_g : (2, 2) array, optional
        Gravity stiffness ``∂N/∂X`` [N/m] (uncompensated gravity).
    filter_ss : (Φ, Γ, C, D), optional
        Use this scalar filter realisation instead of ``lead_filter_ss(a, T_f, discretization)``.

    Returns
    -------
    ndarray, square
        State at the start of a hyperperiod (before the events of its first
        tick), in blocks of 2: x, v, ξ, ϑ, [z], m, [the blur sum of the next
        frame], then the frames captured but not yet arrived.
    """
    s = schedule
    H = hyperperiod_ticks(s)
    n_c, n_f, n_L = s.n_control, s.n_frame, s.n_latency
    offs = _blur_offsets(s)
    w = 1.0 / len(offs)
    Phi_f, Gam_f, C_f, D_f = lead_filter_ss(a, s.frame_period_s, discretization) if filter_ss is None else filter_ss
    Minv = np.linalg.inv(np.asarray(M, dtype=float))
    Kg = np.zeros((2, 2)) if K_g is None else np.asarray(K_g, dtype=float)
    blk = np.zeros((6, 6))
    blk[:2, 2:4] = np.eye(2)
    blk[2:4, :2] = -Minv @ Kg
    blk[2:4, 4:] = Minv
    key = blk.tobytes()

    def plant(d: int):
        return _plant_step(key, d * s.physics_dt_s)

    RhT = np.asarray(R_hat, dtype=float).T
    A_cam = np.asarray(A_cam, dtype=float)
    use_z = k3 > 0.0
    partial = min(offs) < 0                 # the next frame's exposure starts before its capture
    n_pend = n_L // n_f                     # captured at -k n_f (k = 1..n_pend), arriving at >= 0
    blocks = ["x", "v", "xi", "vt"] + (["z"] if use_z else []) + ["m"] + (["acc"] if partial else []) + [
        f"p{k}" for k in range(1, n_pend + 1)]
    n = 2 * len(blocks)
    eye = np.eye(n)
    st = {name: eye[2 * i:2 * i + 2].copy() for i, name in enumerate(blocks)}
    queue = [(-k * n_f + n_L, st[f"p{k}"]) for k in range(n_pend, 0, -1)]  # (arrival tick, frame), oldest first
    acc = {0: st["acc"]} if partial else {}                                # capture tick -> blur sum so far
    # a frame that arrived in (-n_c, 0) has not been consumed by a control update yet
    flag = any(-n_c < c + n_L < 0 for c in range(-n_f * ((n_L + n_c) // n_f + 2), 0, n_f))
    x, v, xi, vt, m = st["x"], st["v"], st["xi"], st["vt"], st["m"]
    z = st["z"] if use_z else None
    u = np.zeros((2, n))
    a2 = a * a
    events = set(range(0, H, n_c)) | set(range(0, H, n_f))
    events |= {c + o for c in range(0, H + n_f, n_f) for o in offs if 0 <= c + o < H}
    events |= {c + n_L for c in range(-n_pend * n_f, H, n_f) if 0 <= c + n_L < H}
    prev = 0
    for t in sorted(events):
        if t > prev:
            Pp, Gp = plant(t - prev)
            xv = Pp @ np.vstack([x, v]) + Gp @ u
            x, v = xv[:2], xv[2:]
            prev = t
        y = None
        for c in (t - o for o in offs):                   # blur samples of the captures at c = t - o
            if c % n_f == 0 and c >= 0:
                y = A_cam @ x if y is None else y
                acc[c] = w * y if c not in acc else acc[c] + w * y
        if t % n_f == 0:                                  # capture
            queue.append((t + n_L, acc.pop(t)))
        while queue and queue[0][0] == t:                 # arrivals
            m = queue.pop(0)[1]
            flag = True
        if t % n_c == 0:                                  # control
            Y = -(RhT @ m)
            if flag:
                vt = C_f * xi + D_f * Y
                xi = Phi_f * xi + Gam_f * Y
                flag = False
            u = k1 * a2 * Y + k2 * a2 * vt
            if use_z:
                z = z + s.control_dt_s * Y
                u = u + k3 * a2 * z
    Pp, Gp = plant(H - prev)
    xv = Pp @ np.vstack([x, v]) + Gp @ u
    end = {"x": xv[:2], "v": xv[2:], "xi": xi, "vt": vt, "m": m}
    if use_z:
        end["z"] = z
    if partial:
        end["acc"] = acc.pop(H)
    for arrival, frame in queue:                          # captured at H - k n_f: they map to p_k
        end[f"p{(H + n_L - arrival) // n_f}"] = frame
    return np.vstack([end[name] for name in blocks])


def decay_time_s(rho: float, period_s: float) -> float:
    """Time constant [s] of the slowest mode, ``−T_H / ln ρ`` (inf when ρ ≥ 1)."""
    if rho >= 1.0:
        return math.inf
    if rho <= 0.0:
        return 0.0
    return -period_s / math.log(rho)


def spectral_radius(Phi: np.ndarray) -> float:
    """``max |eig(Φ)|``."""
    return float(np.max(np.abs(np.linalg.eigvals(Phi))))
