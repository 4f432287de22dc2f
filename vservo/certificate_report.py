"""Human-readable text of a :class:`vservo.certificate.Certificate`."""

from __future__ import annotations

import math


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if math.isinf(v):
            return "inf"
        return f"{v:.4g}"
    if v is None:
        return "-"
    return str(v)


def format_certificate(cert) -> str:
    i = cert.info
    g = i.get("gains", {})
    lines = [
        f"IBVS-PID stability certificate: {'CERTIFIED' if cert.certified else 'NOT CERTIFIED'}",
        f"  gains: a = {_fmt(g.get('a'))} 1/s, k1 = {_fmt(g.get('k1'))} N·s²/px, "
        f"k2 = {_fmt(g.get('k2'))} N·s⁴/px, k3 = {_fmt(g.get('k3'))} N·s/px",
        f"  region: {i.get('n_points')} points; M eigenvalues in [{_fmt(i.get('lambda_min_M_kg'))}, "
        f"{_fmt(i.get('lambda_max_M_kg'))}] kg; Coriolis bound k_c = {_fmt(i.get('coriolis_bound_kc'))}",
        f"  camera: h = {_fmt(i.get('h_true_px_per_m'))} px/m (estimate {_fmt(i.get('h_estimate_px_per_m'))}, "
        f"ratio {_fmt(i.get('scale_ratio_estimate_over_true'))}); rotation error "
        f"{_fmt(i.get('rotation_error_deg'))}°; handedness true {i.get('handedness_true')}, "
        f"estimate {i.get('handedness_estimate')}",
        f"  timing: control {_fmt(1e3 * i.get('control_dt_s', math.nan))} ms, frames "
        f"{_fmt(i.get('frame_rate_hz'))} Hz, latency {_fmt(1e3 * i.get('latency_s', math.nan))} ms "
        f"({_fmt(i.get('latency_frames'))} frames), lead filter '{i.get('discretization')}'",
        f"  λM/h = {_fmt(i.get('lambda_max_over_h'))} kg·m/px; Lyapunov conditions need h ≥ "
        f"{_fmt(i.get('h_min_lyapunov_px_per_m'))} px/m (paper's worst-case form: "
        f"{_fmt(i.get('h_min_paper_worst_case_px_per_m'))})",
        "  conditions:",
    ]
    for name, c in cert.conditions.items():
        mark = "PASS" if c["pass"] else "FAIL"
        rel = "<" if c["kind"] == "sampled" else ">"
        if c["kind"] == "camera":
            rel = "=="
        if c["kind"] == "info":  # reported, not required (no error to cover was asked for)
            lines.append(f"    [INFO] {name}: {_fmt(c['value'])}  — {c['description']}")
        else:
            lines.append(f"    [{mark}] {name}: {_fmt(c['value'])} {rel} {_fmt(c['threshold'])}  — "
                         f"{c['description']}")
        if name == "sampled_data_stable":
            lines[-1] = lines[-1].replace(f"{_fmt(c['value'])} <", f"{c['value']:.8g} <", 1)
            lines.append(f"           margin 1 − ρ = {_fmt(c.get('margin'))} over {_fmt(c.get('hyperperiod_s'))} s; "
                         f"slowest mode τ = {_fmt(c.get('slowest_time_constant_s'))} s; "
                         f"ρ with k3 = 0: {c.get('radius_without_integral', float('nan')):.6g} "
                         f"(worst at {c.get('worst_point_m')})")
        if name == "region_of_attraction":
            lines.append(f"           image excursion inside the level set ≤ {_fmt(c.get('excursion_bound_px'))} px; "
                         f"without the region cap {_fmt(c.get('max_initial_error_unbounded_px'))} px")
        if not c["pass"]:
            extra = f"           short by {_fmt(c.get('shortfall'))}"
            if "smallest_a" in c or "largest_a" in c:
                if c.get("smallest_a") is not None:
                    extra += f"; smallest passing a ≈ {_fmt(c['smallest_a'])} 1/s"
                if c.get("largest_a") is not None:
                    extra += f"; passes for a < {_fmt(c['largest_a'])} 1/s"
                extra += f" ({c.get('a_note', '')})"
            lines.append(extra)
    if not cert.certified and "smallest_a_certified" in i:
        lines.append(f"  smallest a certifying everything (other gains fixed): {_fmt(i['smallest_a_certified'])}")
    return "\n".join(lines)
