"""The conditions of the IBVS-PID certificate for given gains, and the search for the ``a`` that passes.

See :mod:`vservo.certificate` for the mathematics; this module evaluates the
conditions on a :class:`~vservo.certificate_types.LoopContext` and returns typed
results.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from vservo.certificate_lyapunov import (
    RegionOfAttraction,
    continuous_h_threshold,
    lyapunov_h_threshold,
    lyapunov_margins,
    lyapunov_share_of_stable_plane,
    region_of_attraction,
)
from vservo.certificate_sampled import decay_time_s, hyperperiod_s, loop_monodromy, spectral_radius
from vservo.certificate_types import Analysis, ASearch, Condition, LoopContext, SampledDetails
from vservo.ibvs import IBVSPIDGains, same_handedness

__all__ = ["N_GRID", "N_BISECT", "MAX_SEARCH_POINTS", "sampled_radii", "evaluate", "analysis", "search_a"]

N_GRID = 97          #: log-spaced grid of a for the search (ratio 1.1 per step over 1–1e4 1/s)
N_BISECT = 14        #: bisection steps refining each edge of a passing interval
MAX_SEARCH_POINTS = 5


def sampled_radii(gains: IBVSPIDGains, ctx: LoopContext, idx=None) -> list[float]:
    """Spectral radius of the linearised sampled loop at each (selected) region point."""
    idx = range(len(ctx.Ms)) if idx is None else idx
    A_cam, R_hat = ctx.A_cam, ctx.estimate_camera.R_hat
    return [spectral_radius(loop_monodromy(a=gains.a, k1=gains.k1, k2=gains.k2, k3=gains.k3, M=ctx.Ms[i],
                                           A_cam=A_cam, R_hat=R_hat, schedule=ctx.schedule,
                                           discretization=ctx.discretization, K_g=ctx.Kgs[i]))
            for i in idx]


def _roa(gains: IBVSPIDGains, ctx: LoopContext, vp: float, vq: float) -> RegionOfAttraction:
    if vp > 0 and vq > 0:
        return region_of_attraction(gains, ctx.h_px_per_m, ctx.lambda_min_M_kg, ctx.lambda_max_M_kg,
                                    ctx.coriolis_bound_kc, halfwidth_px=ctx.region_halfwidth_px)
    return RegionOfAttraction.none()


def evaluate(gains: IBVSPIDGains, ctx: LoopContext) -> tuple[Condition, ...]:
    """Every condition for ``gains`` on the loop ``ctx``."""
    a, k1, k2, k3 = gains.a, gains.k1, gains.k2, gains.k3
    h, lm, lM = ctx.h_px_per_m, ctx.lambda_min_M_kg, ctx.lambda_max_M_kg
    lam_txt = f"M with eigenvalues in [{lm:.3f}, {lM:.3f}] kg"
    out = [
        Condition("positivity", "algebraic", min(a, k1, k2), 0.0, ">", a > 0 and k1 > 0 and k2 > 0 and k3 >= 0,
                  "", "a, k1, k2 > 0 and k3 >= 0"),
        Condition("integral_gain_bound", "algebraic", k1 * k1, a * k2 * k3, ">", k1 * k1 > a * k2 * k3,
                  "N²·s⁴/px²", "k1² > a·k2·k3 (seed 001 eq. 23): the Y-block of −dV/dt is positive"),
        Condition("velocity_gain_bound", "algebraic", a * a * k2, k1, ">", a * a * k2 > k1, "N·s²/px",
                  "a²·k2 > k1: the velocity block of −dV/dt is positive"),
        Condition("handedness", "camera", ctx.estimate_camera.handedness, ctx.true_camera.handedness, "==",
                  same_handedness(ctx.estimate_camera, ctx.true_camera), "",
                  "the estimate's image handedness F equals the camera's (else the loop diverges for every "
                  "rotation estimate)"),
    ]
    vp, vq = lyapunov_margins(gains, h, lm, lM)
    out.append(Condition("V_positive_definite", "lyapunov", vp, 0.0, ">", vp > 0, "",
                         f"V (seed 001 eq. 24) positive definite for every {lam_txt} (smallest eigenvalue of "
                         "the unit-diagonal form)"))
    out.append(Condition("Vdot_negative_definite", "lyapunov", vq, 0.0, ">", vq > 0, "",
                         f"the quadratic part of dV/dt negative definite for every {lam_txt}"))
    roa = _roa(gains, ctx, vp, vq)
    req = ctx.required_error_px
    out.append(Condition(
        "region_of_attraction", "lyapunov" if req is not None else "info", roa.max_initial_error_px,
        0.0 if req is None else float(req), ">=", True if req is None else roa.max_initial_error_px >= float(req),
        "px", f"largest initial image error at rest inside the certified level set (Coriolis bound k_c = "
        f"{ctx.coriolis_bound_kc:.3g} kg/m), the level capped so that the image excursion stays within the "
        f"region's half-width {ctx.region_halfwidth_px:.1f} px", gating=req is not None, details=roa))
    h_c = continuous_h_threshold(gains, lM)
    out.append(Condition(
        "continuous_loop_stable", "exact", h, math.inf if h_c is None else h_c, ">",
        h_c is not None and h > h_c, "px/m",
        "exact boundary of the continuous loop (Routh–Hurwitz per eigenvalue λ of M, exact camera estimate): "
        "stable for all positive gains if k3 = 0, else iff k3 < 2a³k2 and (h/λ)(2a·k1 + k3)(2a³k2 − k3) > 8a·k3",
        gating=False))
    radii = sampled_radii(gains, ctx)
    worst = int(np.argmax(radii))
    T_H = hyperperiod_s(ctx.schedule)
    rho = max(radii)
    p_w = np.asarray(ctx.region_points_m[worst], dtype=float)
    details = SampledDetails(
        tuple(radii), tuple(p_w.tolist()), tuple(np.asarray(ctx.true_camera.to_image(p_w), float).tolist()), T_H,
        decay_time_s(rho, T_H),
        max(sampled_radii(dataclasses.replace(gains, k3=0.0), ctx)) if k3 > 0 else rho)
    out.append(Condition(
        "sampled_data_stable", "sampled", rho, 1.0, "<", rho < 1.0, "",
        "spectral radius of the sampled loop linearised at the region points (the runner's schedule: frames "
        "= the mean of the exposure samples, delivered at capture + latency; control period, filter "
        "discretisation, estimated R̂ against the true camera)", details=details))
    return tuple(out)


def analysis(gains: IBVSPIDGains, ctx: LoopContext) -> Analysis:
    """The numbers reported beside the conditions (thresholds on h, the exact boundary, the share)."""
    lm, lM = ctx.lambda_min_M_kg, ctx.lambda_max_M_kg
    share, _ = lyapunov_share_of_stable_plane(gains, ctx.h_px_per_m, lm, lM, n=21)
    return Analysis(lyapunov_h_threshold(gains, lm, lM), lyapunov_h_threshold(gains, lm, lM, paper_style=True),
                    continuous_h_threshold(gains, lM), 2 * gains.a ** 3 * gains.k2, share)


def _search_points(ctx: LoopContext) -> list[int]:
    """≤ MAX_SEARCH_POINTS region points: extreme eigenvalues of M, the most anisotropic M, the first."""
    lo = [np.linalg.eigvalsh(M)[0] for M in ctx.Ms]
    hi = [np.linalg.eigvalsh(M)[-1] for M in ctx.Ms]
    idx = {0, int(np.argmin(lo)), int(np.argmax(hi)), int(np.argmax(np.array(hi) / np.array(lo)))}
    if len(ctx.Ms) > 1:
        idx.add(len(ctx.Ms) // 2)
    return sorted(idx)[:MAX_SEARCH_POINTS]


def _edge(ok, lo: float, hi: float, want_lo: bool) -> float:
    """Bisect on log a between a failing and a passing grid point; the passing end."""
    llo, lhi = math.log(lo), math.log(hi)
    for _ in range(N_BISECT):
        mid = 0.5 * (llo + lhi)
        if ok(math.exp(mid)) == want_lo:   # want_lo: lo fails, hi passes
            lhi = mid
        else:
            llo = mid
    return math.exp(lhi) if want_lo else math.exp(llo)


def passing_intervals(ok, grid) -> tuple[tuple[float, float], ...]:
    """Intervals of ``a`` where ``ok`` holds on the grid, both edges refined by bisection."""
    flags = [ok(a) for a in grid]
    out = []
    i = 0
    while i < len(grid):
        if not flags[i]:
            i += 1
            continue
        j = i
        while j + 1 < len(grid) and flags[j + 1]:
            j += 1
        lo = grid[i] if i == 0 else _edge(ok, grid[i - 1], grid[i], True)
        hi = grid[j] if j == len(grid) - 1 else _edge(ok, grid[j], grid[j + 1], False)
        out.append((lo, hi))
        i = j + 1
    return tuple(out)


def search_a(gains: IBVSPIDGains, ctx: LoopContext, conditions: tuple[Condition, ...],
             a_range: tuple[float, float]) -> tuple[tuple[Condition, ...], float | None, tuple]:
    """For every failed gating condition, where it passes in ``a`` (others fixed).

    Returns ``(conditions with their ASearch, smallest a certifying everything or None, its intervals)``.
    """
    k1, k2, k3 = gains.k1, gains.k2, gains.k3
    grid = list(np.geomspace(a_range[0], a_range[1], N_GRID))
    pts = _search_points(ctx)
    h, lm, lM, req = ctx.h_px_per_m, ctx.lambda_min_M_kg, ctx.lambda_max_M_kg, ctx.required_error_px

    def with_a(a):
        return dataclasses.replace(gains, a=float(a))

    @functools.cache
    def margins(a):
        return lyapunov_margins(with_a(a), h, lm, lM)

    @functools.cache
    def sampled_ok(a):
        return max(sampled_radii(with_a(a), ctx, pts)) < 1.0

    tests = {
        "V_positive_definite": lambda a: margins(a)[0] > 0,
        "Vdot_negative_definite": lambda a: margins(a)[1] > 0,
        "region_of_attraction": lambda a: req is None or _roa(with_a(a), ctx, *margins(a)).max_initial_error_px
        >= req,
        "sampled_data_stable": sampled_ok,
        "integral_gain_bound": lambda a: k1 * k1 > a * k2 * k3,
        "velocity_gain_bound": lambda a: a * a * k2 > k1,
    }
    out = []
    independent = False
    for c in conditions:
        if c.passed or not c.gating:
            out.append(c)
            continue
        if c.name == "velocity_gain_bound":
            s = ASearch(math.sqrt(k1 / k2), None, ((math.sqrt(k1 / k2), math.inf),), "passes for every a > √(k1/k2)")
        elif c.name == "integral_gain_bound":
            s = ASearch(None, k1 * k1 / (k2 * k3), ((0.0, k1 * k1 / (k2 * k3)),),
                        "passes only for a < k1²/(k2·k3): increasing a cannot help")
        elif c.name in tests:
            iv = passing_intervals(tests[c.name], grid)
            where = f" at {len(pts)} of the region points" if c.name == "sampled_data_stable" else ""
            s = ASearch(iv[0][0] if iv else None, None, iv,
                        f"searched {a_range[0]:g}–{a_range[1]:g} 1/s{where}" if iv else
                        f"no a in [{a_range[0]:g}, {a_range[1]:g}] 1/s passes{where}")
        else:
            independent = True
            s = ASearch(None, None, (), "does not depend on a")
        out.append(dataclasses.replace(c, search=s))
    if independent:
        return tuple(out), None, ()
    relevant = [tests[c.name] for c in conditions if c.name in tests and c.gating]
    iv = passing_intervals(lambda a: all(t(a) for t in relevant), grid)
    # the search used a subset of the region points: keep the intervals whose ends hold at every point
    iv = tuple(i for i in iv if all(max(sampled_radii(with_a(e), ctx)) < 1.0 for e in i if math.isfinite(e)))
    return tuple(out), (iv[0][0] if iv else None), iv
