"""The conditions of the IBVS-PID certificate and the search (d) for the smallest passing ``a``.

Split from :mod:`vservo.certificate`; see there for the mathematics.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from vservo.certificate_sampled import decay_time_s, hyperperiod_s
from vservo.ibvs import IBVSPIDGains

N_GRID = 41          #: log-spaced grid of a for the search
N_BISECT = 14        #: bisection steps refining the first passing grid point
MAX_SEARCH_POINTS = 5


def _cond(kind, value, threshold, ok, description, **extra) -> dict:
    d = {"kind": kind, "value": value, "threshold": threshold, "pass": bool(ok), "description": description}
    d.update(extra)
    return d


def _margins(gains: IBVSPIDGains, ctx: dict) -> tuple[float, float]:
    from vservo.certificate import lyapunov_margins
    return lyapunov_margins(gains, ctx["h_true_px_per_m"], ctx["lambda_min_M_kg"], ctx["lambda_max_M_kg"])


def _lyapunov(gains: IBVSPIDGains, ctx: dict) -> dict:
    from vservo.certificate import region_of_attraction
    vp, vq = _margins(gains, ctx)
    out = {"vp": vp, "vq": vq}
    if vp > 0 and vq > 0:
        out["roa"] = region_of_attraction(gains, ctx["h_true_px_per_m"], ctx["lambda_min_M_kg"],
                                          ctx["lambda_max_M_kg"], ctx["coriolis_bound_kc"],
                                          halfwidth_px=ctx["region_halfwidth_px"])
    else:
        out["roa"] = {"level": 0.0, "max_initial_error_px": 0.0, "max_initial_error_unbounded_px": 0.0,
                      "excursion_bound_px": 0.0, "scales": None}
    return out


def evaluate(gains: IBVSPIDGains, ctx: dict) -> dict:
    """All conditions for ``gains`` in the context built by ``certificate._context``."""
    from vservo.certificate import lyapunov_h_threshold, sampled_radii
    a, k1, k2, k3 = gains.a, gains.k1, gains.k2, gains.k3
    c: dict[str, dict] = {}
    c["positivity"] = _cond("algebraic", min(a, k1, k2), 0.0, a > 0 and k1 > 0 and k2 > 0 and k3 >= 0,
                            "a, k1, k2 > 0 and k3 >= 0")
    c["k1^2 > a*k2*k3"] = _cond("algebraic", k1 * k1, a * k2 * k3, k1 * k1 > a * k2 * k3,
                                "seed 001 eq. (23): the Y-block of -dV/dt is positive")
    c["a^2*k2 > k1"] = _cond("algebraic", a * a * k2, k1, a * a * k2 > k1,
                             "the velocity block of -dV/dt is positive")
    c["handedness"] = _cond("camera", ctx["handedness_estimate"], ctx["handedness_true"],
                            ctx["handedness_estimate"] == ctx["handedness_true"],
                            "the estimate's image handedness F equals the camera's (else the loop diverges "
                            "for every rotation estimate)")
    ly = _lyapunov(gains, ctx)
    lam_txt = f"M with eigenvalues in [{ctx['lambda_min_M_kg']:.4g}, {ctx['lambda_max_M_kg']:.4g}] kg"
    c["V_positive_definite"] = _cond("lyapunov", ly["vp"], 0.0, ly["vp"] > 0,
                                     f"V (seed 001 eq. 24) positive definite for every {lam_txt} "
                                     "(smallest eigenvalue of the unit-diagonal form)")
    c["Vdot_negative_definite"] = _cond("lyapunov", ly["vq"], 0.0, ly["vq"] > 0,
                                        f"the quadratic part of dV/dt negative definite for every {lam_txt}")
    roa = ly["roa"]
    req = ctx["required_error_px"]
    c["region_of_attraction"] = _cond(
        "lyapunov" if req is not None else "info", roa["max_initial_error_px"],
        0.0 if req is None else float(req),
        True if req is None else roa["max_initial_error_px"] >= float(req),
        f"largest initial image error at rest [px] inside the certified level set (k_c = "
        f"{ctx['coriolis_bound_kc']:.4g}), the level capped so that the image excursion stays within the "
        f"region's half-width {ctx['region_halfwidth_px']:.4g} px around a target at its centre",
        excursion_bound_px=roa["excursion_bound_px"], level=roa["level"],
        max_initial_error_unbounded_px=roa["max_initial_error_unbounded_px"])
    radii = sampled_radii(gains, ctx)
    worst = int(np.argmax(radii))
    T_H = hyperperiod_s(ctx["control_dt_s"], ctx["frame_period_s"], ctx["latency_s"])
    c["sampled_data_stable"] = _cond(
        "sampled", max(radii), 1.0, max(radii) < 1.0,
        "spectral radius of the sampled loop linearised at the region points (camera period, latency, "
        "control period, discretisation, estimated R̂ against the true camera)",
        margin=1.0 - max(radii), worst_point_m=ctx["region_points_m"][worst], radii=radii,
        hyperperiod_s=T_H, slowest_time_constant_s=decay_time_s(max(radii), T_H),
        radius_without_integral=(max(sampled_radii(dataclasses.replace(gains, k3=0.0), ctx)) if k3 > 0
                                 else max(radii)))
    ctx["h_min_lyapunov_px_per_m"] = lyapunov_h_threshold(gains, ctx["lambda_min_M_kg"], ctx["lambda_max_M_kg"])
    ctx["h_min_paper_worst_case_px_per_m"] = lyapunov_h_threshold(
        gains, ctx["lambda_min_M_kg"], ctx["lambda_max_M_kg"], paper_style=True)
    for _name, cond in c.items():
        if not cond["pass"] and isinstance(cond["value"], (int, float)) and isinstance(
                cond["threshold"], (int, float)):
            cond["shortfall"] = (cond["threshold"] - cond["value"]) if cond["kind"] != "sampled" else (
                cond["value"] - cond["threshold"])
    return c


def _search_points(ctx: dict) -> list[int]:
    """≤ MAX_SEARCH_POINTS region points: extreme eigenvalues of M, the worst ρ, the first."""
    Ms = ctx["_Ms"]
    lo = [np.linalg.eigvalsh(M)[0] for M in Ms]
    hi = [np.linalg.eigvalsh(M)[-1] for M in Ms]
    idx = {0, int(np.argmin(lo)), int(np.argmax(hi)), int(np.argmax(np.array(hi) / np.array(lo)))}
    if len(Ms) > 1:
        idx.add(len(Ms) // 2)
    return sorted(idx)[:MAX_SEARCH_POINTS]


def _first_pass(ok, grid) -> tuple[float | None, list[list[float]]]:
    flags = [ok(a) for a in grid]
    intervals: list[list[float]] = []
    run: list[float] | None = None
    for a, f in zip(grid, flags):
        if f:
            run = [a, a] if run is None else [run[0], a]
        elif run is not None:
            intervals.append(run)
            run = None
    if run is not None:
        intervals.append(run)
    if not any(flags):
        return None, []
    i = flags.index(True)
    if i == 0:
        smallest = grid[0]
    else:
        lo, hi = math.log(grid[i - 1]), math.log(grid[i])
        for _ in range(N_BISECT):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if ok(math.exp(mid)) else (mid, hi)
        smallest = math.exp(hi)
    return smallest, intervals


def search_a(gains: IBVSPIDGains, ctx: dict, conditions: dict, a_range: tuple[float, float]) -> None:
    """(d): annotate every failed condition with the smallest passing ``a`` (others fixed), in place."""
    from vservo.certificate import sampled_radii
    k1, k2, k3 = gains.k1, gains.k2, gains.k3
    grid = list(np.geomspace(a_range[0], a_range[1], N_GRID))
    pts = _search_points(ctx)

    def with_a(a):
        return dataclasses.replace(gains, a=float(a))

    def lyap(a):
        return _lyapunov(with_a(a), ctx)

    req = ctx["required_error_px"]
    tests = {
        "V_positive_definite": lambda a: _margins(with_a(a), ctx)[0] > 0,
        "Vdot_negative_definite": lambda a: _margins(with_a(a), ctx)[1] > 0,
        "region_of_attraction": lambda a: req is None or lyap(a)["roa"]["max_initial_error_px"] >= req,
        "sampled_data_stable": lambda a: max(sampled_radii(with_a(a), ctx, pts)) < 1.0,
        "k1^2 > a*k2*k3": lambda a: k1 * k1 > a * k2 * k3,
        "a^2*k2 > k1": lambda a: a * a * k2 > k1,
    }
    for name, cond in conditions.items():
        if cond["pass"]:
            continue
        if name == "a^2*k2 > k1":
            cond["smallest_a"] = math.sqrt(k1 / k2)
            cond["a_note"] = "passes for every a > sqrt(k1/k2)"
        elif name == "k1^2 > a*k2*k3":
            cond["smallest_a"] = None
            cond["largest_a"] = k1 * k1 / (k2 * k3)
            cond["a_note"] = "passes only for a < k1²/(k2 k3): increasing a cannot help"
        elif name in tests:
            smallest, intervals = _first_pass(tests[name], grid)
            cond["smallest_a"] = smallest
            cond["a_pass_intervals"] = intervals
            cond["a_note"] = (f"no a in [{a_range[0]:g}, {a_range[1]:g}] passes" if smallest is None else
                              "searched on a log grid, refined by bisection; sampled-data search at "
                              f"{len(pts)} of the region points" if name == "sampled_data_stable" else
                              "searched on a log grid, refined by bisection")
        else:
            cond["smallest_a"] = None
            cond["a_note"] = "does not depend on a"
    if any(not c["pass"] and c.get("a_note") == "does not depend on a" for c in conditions.values()):
        ctx["smallest_a_certified"] = None
        return
    relevant = [tests[n] for n, c in conditions.items() if n in tests]

    def all_ok(a):
        return all(t(a) for t in relevant)

    smallest, intervals = _first_pass(all_ok, grid)
    if smallest is not None and max(sampled_radii(with_a(smallest), ctx)) >= 1.0:
        smallest = None  # the subset of points was not representative
    ctx["smallest_a_certified"] = smallest
    ctx["a_certified_intervals"] = intervals
