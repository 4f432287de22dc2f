"""Human-readable text of a certificate (:class:`vservo.certificate_types.Certificate`).

Every number carries its unit and a rounding suited to it; a condition reads
as what was found against what is needed (``ρ = 1.0388 ≥ 1 (need < 1)`` when
it fails, ``ρ = 0.99997 < 1`` when it holds); a failed condition says by how
much, where ``a`` alone would make it pass (an interval when it is one), or
"none" and what else would help.
"""

from __future__ import annotations

import math

__all__ = ["format_certificate", "fmt", "fmt_rho"]

_RELATION = {">": ">", "<": "<", ">=": "≥", "==": "="}
#: the relation that holds when ``value <relation> threshold`` does not
_NEGATION = {">": "≤", "<": "≥", ">=": "<", "==": "≠"}


def fmt(v, units: str = "", digits: int = 4) -> str:
    """``v`` rounded to ``digits`` significant digits with its units; "none" for None, "∞" for inf."""
    if v is None:
        return "none"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        s = f"{v:+d}" if units == "±" else str(v)
        return s if units in ("", "±") else f"{s} {units}"
    if isinstance(v, float):
        if math.isnan(v):
            return "–"
        if math.isinf(v):
            s = "∞" if v > 0 else "−∞"
        elif 10 ** digits <= abs(v) < 1e7:
            s = f"{v:.0f}".replace("-", "−")
        else:
            s = f"{v:.{digits}g}".replace("-", "−").replace("e+0", "e+").replace("e−0", "e−")
        return f"{s} {units}" if units else s
    return str(v)


def _interval(lo: float, hi: float, units: str = "1/s") -> str:
    if hi == math.inf:
        return f"a > {fmt(lo, units, 4)}"
    if lo <= 0.0:
        return f"a < {fmt(hi, units, 4)}"
    if hi / lo < 1.0005:
        return f"a ≈ {fmt(lo, units, 4)}"
    return f"{fmt(lo, '', 4)}–{fmt(hi, units, 4)}"


def _a_text(search) -> str:
    if not search.intervals:
        return f"passing a: none ({search.note})"
    parts = ", ".join(_interval(lo, hi) for lo, hi in search.intervals)
    return f"passing a: {parts}, {search.note}"


def _hint(c, cert) -> str:
    """What else would help a failed condition."""
    an = cert.analysis
    if c.name in ("V_positive_definite", "Vdot_negative_definite", "region_of_attraction"):
        h_min = an.h_min_lyapunov_px_per_m
        return ("a larger camera scale would help: the Lyapunov conditions need h ≥ " + fmt(h_min, "px/m", 4)
                + " over this region (smaller in metres at a larger h)"
                if h_min is not None else "no camera scale up to 1e7 px/m satisfies them: change k1, k2 or k3")
    if c.name == "sampled_data_stable":
        return "a higher frame rate, less latency or a shorter exposure would help, or smaller k1, k2"
    if c.name == "handedness":
        return "give the controller an estimate with the camera's handedness"
    if c.name == "integral_gain_bound":
        return "lower k3 or raise k1"
    if c.name == "velocity_gain_bound":
        return "raise k2 or lower k1"
    if c.name == "positivity":
        return "a, k1, k2 must be positive and k3 non-negative"
    return ""


def fmt_rho(rho: float) -> str:
    """A spectral radius with the decimals that show its distance from 1 (2 significant digits of it, ≥ 4).

    ``1.038807`` → ``1.0388``, ``0.99997`` → ``0.999970``, ``0.989185`` → ``0.9892``.
    """
    if not math.isfinite(rho):
        return fmt(rho)
    gap = abs(1.0 - rho)
    decimals = 4 if gap == 0.0 else min(12, max(4, 1 - math.floor(math.log10(gap))))
    return f"{rho:.{decimals}f}"


def _compare(c, value: str, threshold: str) -> str:
    """``value <relation> threshold`` when ``c`` holds, else what was found and what is needed."""
    if c.passed:
        return f"{value} {_RELATION[c.relation]} {threshold}"
    return f"{value} {_NEGATION[c.relation]} {threshold} (need {_RELATION[c.relation]} {threshold})"


def _value_text(c) -> str:
    if c.name == "sampled_data_stable":
        return _compare(c, f"ρ = {fmt_rho(c.value)}", "1")
    if c.name == "positivity":
        return "a, k1, k2 > 0 and k3 ≥ 0" if c.passed else "some of a, k1, k2 ≤ 0 or k3 < 0"
    if c.kind == "lyapunov" and c.units == "":
        text = _compare(c, f"smallest eigenvalue {fmt(c.value)}", "0")
        return f"{text[:-1]}; unit-diagonal form)" if not c.passed else f"{text} (unit-diagonal form)"
    if c.name == "handedness":
        return f"estimate {fmt(c.value, '±')} {'=' if c.passed else '≠'} camera {fmt(c.threshold, '±')}"
    if c.name == "region_of_attraction":
        if c.details is not None and c.details.level == 0.0 and not c.gating:
            return "no certified level set (the Lyapunov conditions fail)"
        if c.gating:
            return "initial error up to " + _compare(c, fmt(c.value, 'px', 3), fmt(c.threshold, 'px', 3))
        return f"initial error up to {fmt(c.value, 'px', 3)}"
    if c.name == "continuous_loop_stable":
        if math.isinf(c.threshold):
            return f"unstable for every h: k3 ≥ 2a³k2 (h = {fmt(c.value, 'px/m', 4)})"
        return _compare(c, f"h = {fmt(c.value, 'px/m', 4)}", fmt(c.threshold, 'px/m', 4))
    return _compare(c, fmt(c.value, c.units), fmt(c.threshold, c.units))


def _slowest_mode(d, rho: float) -> str:
    """The slowest mode's time constant, or that it grows when the loop is unstable (ρ ≥ 1)."""
    if rho >= 1.0 or not math.isfinite(d.slowest_time_constant_s):
        return f"slowest mode unstable: grows ×{fmt_rho(rho)} every {fmt(1e3 * d.hyperperiod_s, 'ms', 3)}"
    return f"slowest mode τ = {fmt(d.slowest_time_constant_s, 's', 3)}"


def _excursion(roa, halfwidth_px: float) -> list[str]:
    """The image excursion inside the certified level set, and whether the region's cap bound it."""
    first = f"image excursion inside the level set ≤ {fmt(roa.excursion_bound_px, 'px', 3)}"
    if math.isinf(roa.max_initial_error_unbounded_px):
        return [f"{first}: the level capped at the region's half-width {halfwidth_px:.1f} px",
                "(without the cap the level set is unbounded)"]
    if roa.max_initial_error_unbounded_px > roa.max_initial_error_px * (1 + 1e-9):
        return [f"{first}: the level capped at the region's half-width {halfwidth_px:.1f} px",
                f"(without the cap: initial errors up to {fmt(roa.max_initial_error_unbounded_px, 'px', 3)})"]
    return [f"{first} (< the region's half-width {halfwidth_px:.1f} px: the cap does not bind)"]


def _mm(p) -> str:
    return "(" + ", ".join(fmt(1e3 * float(x), "", 4) for x in p) + ") mm"


def _px(p) -> str:
    return "(" + ", ".join(f"{float(x):.1f}".replace("-", "−") for x in p) + ") px"


def format_certificate(cert) -> str:
    """The certificate as aligned text with units (what ``vservo check`` prints)."""
    ctx, an, g, s = cert.context, cert.analysis, cert.gains, cert.context.schedule
    t, e = ctx.true_camera, ctx.estimate_camera
    ms = 1e3
    lines = [
        f"IBVS-PID stability certificate: {'CERTIFIED' if cert.certified else 'NOT CERTIFIED'}",
        f"  gains        a = {fmt(g.a, '1/s')}, k1 = {fmt(g.k1, 'N·s²/px')}, k2 = {fmt(g.k2, 'N·s⁴/px')}, "
        f"k3 = {fmt(g.k3, 'N·s/px')}",
        f"  region       {len(ctx.region_points_m)} points; M eigenvalues {ctx.lambda_min_M_kg:.4f}–"
        f"{ctx.lambda_max_M_kg:.4f} kg; Coriolis bound k_c = {fmt(ctx.coriolis_bound_kc, 'kg/m', 3)}; "
        f"half-width {ctx.region_halfwidth_px:.1f} px",
        f"  camera       h = {fmt(t.h_px_per_m, 'px/m')} (estimate {fmt(e.h_px_per_m, 'px/m')}); rotation error "
        f"{ctx.rotation_error_deg:.1f}°; handedness {t.handedness:+d} (estimate {e.handedness:+d})",
        f"  timing       control {fmt(ms * s.control_dt_s, 'ms', 3)}; {fmt(1 / s.frame_period_s, 'frames/s', 4)} "
        f"({fmt(ms * s.frame_period_s, 'ms', 3)}); exposure {fmt(ms * s.exposure_s, 'ms', 3)} "
        f"({s.blur_samples} samples);\n               latency {fmt(ms * s.latency_s, 'ms', 3)} "
        f"({fmt(s.latency_s / s.frame_period_s, '', 3)} frame periods); tick {fmt(ms * s.physics_dt_s, 'ms', 3)}; "
        f"lead filter {ctx.discretization}",
        "  conditions (the verdict)",
    ]
    width = max(len(c.name) for c in cert.conditions)
    beside = [c for c in cert.conditions if not c.gating]
    for c in [c for c in cert.conditions if c.gating] + beside:
        if c is beside[0] if beside else False:
            lines.append("  beside the verdict")
        mark = ("PASS" if c.passed else "FAIL") if c.gating else "INFO"
        lines.append(f"    [{mark}] {c.name:<{width}}  {_value_text(c)}")
        pad = " " * (13 + width)
        if c.name == "sampled_data_stable":
            d = c.details
            lines.append(f"{pad}worst at {_mm(d.worst_point_m)}, {_px(d.worst_point_px)} in the image; over "
                         f"{fmt(ms * d.hyperperiod_s, 'ms', 3)}")
            lines.append(f"{pad}{_slowest_mode(d, c.value)}; ρ with k3 = 0: {fmt_rho(d.radius_without_integral)}")
        if c.name == "region_of_attraction" and c.details is not None and c.details.level > 0.0:
            lines += [f"{pad}{x}" for x in _excursion(c.details, ctx.region_halfwidth_px)]
        if c.name == "continuous_loop_stable":
            lines.append(f"{pad}and k3 < 2a³k2 = {fmt(an.k3_max_continuous, 'N·s/px', 3)}; the Lyapunov conditions "
                         f"need h ≥ {fmt(an.h_min_lyapunov_px_per_m, 'px/m', 4)} over this region")
            lines.append(f"{pad}(the paper's worst-case form: {fmt(an.h_min_paper_worst_case_px_per_m, 'px/m', 4)})")
            lines.append(f"{pad}the paper's conditions are sufficient, not necessary, and stricter: they certify "
                         f"{100 * an.lyapunov_share_of_stable_plane:.0f} %")
            lines.append(f"{pad}of the stable k1 × k2 plane (k1, k2 ÷/× 100 around these gains); runs are gated on")
            lines.append(f"{pad}them and on the sampled loop")
        if c.gating and not c.passed:
            sh = c.shortfall
            if sh is not None and c.kind != "camera":
                lines.append(f"{pad}short by {fmt(sh, c.units, 3)}")
            if c.search is not None:
                lines.append(f"{pad}{_a_text(c.search)}")
            if _hint(c, cert):
                lines.append(f"{pad}{_hint(c, cert)}")
    if not cert.certified and an.search_ran:
        if an.a_certified_intervals:
            iv = ", ".join(_interval(lo, hi) for lo, hi in an.a_certified_intervals)
            lines.append(f"  a certifying everything (other gains fixed): {iv}")
        else:
            hints = [h for h in dict.fromkeys(_hint(c, cert) for c in cert.conditions if c.gating and not c.passed)
                     if h]
            lines.append("  a certifying everything (other gains fixed): none — what else would help:")
            lines += [f"    - {h}" for h in hints]
    return "\n".join(lines)
