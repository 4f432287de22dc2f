"""The configure-time stability certificate of IBVS-PID (DESIGN.md §5, issue 5).

Given the gains, the robot model, points of the operating region, the true
camera, the controller's camera estimate and the timing of the loop, it checks

(a) the paper's algebraic conditions: positivity, ``k1² > a k2 k3`` (eq. 23),
    ``a² k2 > k1``; and that the estimate's handedness is the camera's;
(b) the strict Lyapunov function of seed 001 (eq. 24, coefficients restored in
    DESIGN.md §5) for the closed loop with constant M, state ``(Y, Ẋ, ϑ, Z)``::

        V  = xᵀ P(M) x,     V̇ = −xᵀ Q(M) x + (terms cubic in the state, from C)

    ``P`` and ``Q`` are built by :func:`lyapunov_matrices` (``Q`` checked against
    ``AᵀP + PA`` symbolically and in the tests).  Both involve M only through the
    products ``wᵀ M Ẋ``; in the eigenbasis of M the 2-D forms split into two
    scalar forms with ``M = λ_i``, and ``P(λ), Q(λ)`` are affine in λ, so the
    positive-definite matrices form a convex set: **checking the two endpoints
    ``λm, λM`` (eigenvalue bounds of M sampled over the region) proves the
    condition for every symmetric M with spectrum in ``[λm, λM]``.**  This is
    rigorous and less conservative than the paper's worst case (``λm`` on the
    diagonal, ``λM`` off it), which is also reported (``paper_worst_case_*``).
    The cubic terms are ``wᵀCᵀẊ`` with ``w = −k1/(hak2)·Y + 1/(ha)·ϑ − k3/(hak2)·Z``
    (Property 2, ``Ṁ = C + Cᵀ``); with ``‖C(X,Ẋ)‖ ≤ k_c‖Ẋ‖`` sampled over the
    region, V̇ < 0 inside the largest level set ``V ≤ c`` computed by
    :func:`region_of_attraction`, reported as the largest initial image error at
    rest (``Ẋ = 0, ϑ = 0, Z = 0``) it contains, ``√(2hc/(k1a²))`` [px];
(c) the sampled-data loop linearised at every region point
    (:mod:`vservo.certificate_sampled`): spectral radius < 1 and its margin;
(d) for every failed condition: by how much, and the smallest ``a`` (other gains
    fixed) for which it passes, searched on a log grid and refined by bisection.

The certified region of attraction assumes that the trajectory stays in the
region where ``λm, λM, k_c`` were sampled; the level set's bound on the image
excursion is reported next to it (``excursion_bound_px``).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from vsbase.errors import ConfigurationRefused, ParameterError
from vsbase.jsonable import jsonable
from vsbase.planar import PlanarCamera
from vservo.certificate_sampled import loop_monodromy, schedule, spectral_radius
from vservo.filters import DEFAULT_METHOD, check_method
from vservo.ibvs import IBVSPIDGains

# ----------------------------------------------------------------------------- Lyapunov forms


def lyapunov_matrices(a: float, k1: float, k2: float, k3: float, h: float, lam: float):
    """Scalar (per eigen-direction of M = λ) forms ``P``, ``Q`` of V and −V̇'s quadratic part.

    State order ``(Y [px], Ẋ [m/s], ϑ [px/s²], Z [px·s])``; ``Z`` is dropped when
    ``k3 = 0`` (3×3).  ``V = xᵀPx``, ``V̇_quad = −xᵀQx`` along
    ``Ẏ = −hẊ, λẌ = k1a²Y + k2a²ϑ + k3a²Z, ϑ̇ = −2aϑ − a²hẊ, Ż = Y``.
    """
    P = np.zeros((4, 4))
    Q = np.zeros((4, 4))
    P[0, 0] = k1 * a * a / (2 * h)
    P[1, 1] = lam / 2
    P[2, 2] = k2 / (2 * h)
    P[3, 3] = k1 * k3 * a / (h * k2)
    P[0, 1] = P[1, 0] = -k1 * lam / (2 * h * a * k2)
    P[2, 1] = P[1, 2] = lam / (2 * h * a)
    P[3, 1] = P[1, 3] = -k3 * lam / (2 * h * a * k2)
    P[0, 3] = P[3, 0] = k3 * a * a / (2 * h)
    Q[0, 0] = (a / h) * (k1 * k1 / k2 - a * k3)
    Q[1, 1] = lam * (a - k1 / (a * k2))
    Q[2, 2] = a * k2 / h
    Q[3, 3] = a * k3 * k3 / (h * k2)
    Q[0, 1] = Q[1, 0] = k3 * lam / (2 * a * h * k2)
    Q[2, 1] = Q[1, 2] = lam / h
    if k3 == 0.0:
        return P[:3, :3], Q[:3, :3]
    return P, Q


def lyapunov_value(gains: IBVSPIDGains, h: float, M, Y, Xd, vt, Z) -> float:
    """``V`` of seed 001 eq. (24) (DESIGN.md §5) for 2-vectors and a 2×2 M."""
    a, k1, k2, k3 = gains.a, gains.k1, gains.k2, gains.k3
    M = np.asarray(M, dtype=float)
    Y, Xd, vt, Z = (np.asarray(v, dtype=float) for v in (Y, Xd, vt, Z))
    MX = M @ Xd
    return float(k1 * a * a / (2 * h) * Y @ Y + 0.5 * Xd @ MX + k2 / (2 * h) * vt @ vt
                 + k1 * k3 * a / (h * k2) * Z @ Z - k1 / (h * a * k2) * Y @ MX + 1 / (h * a) * vt @ MX
                 - k3 / (h * a * k2) * Z @ MX + k3 * a * a / h * Y @ Z)


def lyapunov_rate(gains: IBVSPIDGains, h: float, M, Y, Xd, vt, Z, C=None) -> float:
    """``V̇`` along the closed loop: the quadratic part (DESIGN.md §5) plus, given ``C(X, Ẋ)``,
    the cubic Coriolis terms ``wᵀCᵀẊ``, ``w = −k1/(hak2)·Y + 1/(ha)·ϑ − k3/(hak2)·Z``."""
    a, k1, k2, k3 = gains.a, gains.k1, gains.k2, gains.k3
    M = np.asarray(M, dtype=float)
    Y, Xd, vt, Z = (np.asarray(v, dtype=float) for v in (Y, Xd, vt, Z))
    MX = M @ Xd
    out = (-(a / h) * (k1 * k1 / k2 - a * k3) * Y @ Y - k3 / (a * h * k2) * Y @ MX
           - (a - k1 / (a * k2)) * Xd @ MX - (2 / h) * vt @ MX - (a * k2 / h) * vt @ vt
           - a * k3 * k3 / (h * k2) * Z @ Z)
    if C is not None:
        w = -k1 / (h * a * k2) * Y + vt / (h * a) - k3 / (h * a * k2) * Z
        out += w @ (np.asarray(C, dtype=float).T @ Xd)
    return float(out)


def closed_loop_matrix(a: float, k1: float, k2: float, k3: float, h: float, lam: float) -> np.ndarray:
    """``A`` of the scalar linear closed loop (state as :func:`lyapunov_matrices`)."""
    A = np.array([[0.0, -h, 0.0, 0.0],
                  [k1 * a * a / lam, 0.0, k2 * a * a / lam, k3 * a * a / lam],
                  [0.0, -a * a * h, -2 * a, 0.0],
                  [1.0, 0.0, 0.0, 0.0]])
    return A[:3, :3] if k3 == 0.0 else A


def _normalised_min_eig(S: np.ndarray) -> float:
    d = np.sqrt(np.abs(np.diag(S)))
    d[d == 0.0] = 1.0
    return float(np.linalg.eigvalsh(S / np.outer(d, d))[0])


def lyapunov_margins(gains: IBVSPIDGains, h: float, lam_m: float, lam_M: float) -> tuple[float, float]:
    """Smallest eigenvalue of the unit-diagonal-normalised P and Q over ``λ ∈ {λm, λM}`` (> 0 ⇔ PD)."""
    vp, vq = math.inf, math.inf
    for lam in (lam_m, lam_M):
        P, Q = lyapunov_matrices(gains.a, gains.k1, gains.k2, gains.k3, h, lam)
        vp = min(vp, _normalised_min_eig(P))
        vq = min(vq, _normalised_min_eig(Q))
    return vp, vq


def paper_worst_case_Q(gains: IBVSPIDGains, h: float, lam_m: float, lam_M: float) -> np.ndarray:
    """The paper's style of bound: ``λm`` in the diagonal M-terms, ``λM`` in the cross terms."""
    _, Qm = lyapunov_matrices(gains.a, gains.k1, gains.k2, gains.k3, h, lam_m)
    _, QM = lyapunov_matrices(gains.a, gains.k1, gains.k2, gains.k3, h, lam_M)
    Q = QM.copy()
    Q[1, 1] = Qm[1, 1]
    return Q


def lyapunov_h_threshold(gains: IBVSPIDGains, lam_m: float, lam_M: float, *, paper_style: bool = False,
                         h_lo: float = 1.0, h_hi: float = 1e7) -> float | None:
    """Smallest camera scale h [px/m] at which V and −V̇_quad are PD (bisection on log h), or None."""
    def ok(h):
        vp, vq = lyapunov_margins(gains, h, lam_m, lam_M)
        if paper_style:
            vq = _normalised_min_eig(paper_worst_case_Q(gains, h, lam_m, lam_M))
        return vp > 0 and vq > 0
    if not ok(h_hi):
        return None
    if ok(h_lo):
        return h_lo
    lo, hi = math.log(h_lo), math.log(h_hi)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(math.exp(mid)) else (mid, hi)
    return math.exp(hi)


def region_of_attraction(gains: IBVSPIDGains, h: float, lam_m: float, lam_M: float, k_c: float,
                         halfwidth_px: float | None = None) -> dict:
    """Largest certified level ``c`` of V and the initial image error at rest it covers.

    In scaled coordinates ``x̃ = D x`` (``D`` optimised, ``d_Y = 1``):
    ``V ≥ p|x̃|²``, ``V̇ ≤ −q|x̃|² + (k_c β/d_Ẋ²)·(2/(3√3))·|x̃|³`` with
    ``β = ‖(w_Y/d_Y, w_ϑ/d_ϑ, w_Z/d_Z)‖``, so V̇ < 0 for ``0 < |x̃| < r`` and
    ``c = p r²``.  Inside ``V ≤ c``, ``|Y|² ≤ c · max_λ (P(λ)⁻¹)_YY`` (the excursion
    bound; ``λ ↦ eᵀP(λ)⁻¹e`` is convex, so the endpoints suffice).  With
    ``halfwidth_px`` the level is capped so that this excursion stays within it.
    Returns ``{"level", "max_initial_error_px", "max_initial_error_unbounded_px",
    "excursion_bound_px", "scales"}``.
    """
    a, k1, k2, k3 = gains.a, gains.k1, gains.k2, gains.k3
    mats = [lyapunov_matrices(a, k1, k2, k3, h, lam) for lam in (lam_m, lam_M)]
    n = mats[0][0].shape[0]
    w = np.array([k1 / (h * a * k2), 0.0, 1.0 / (h * a), k3 / (h * a * k2)])[:n]
    cst = 2.0 / (3.0 * math.sqrt(3.0))

    def level(logd):
        d = np.concatenate([[1.0], np.exp(logd)])
        Dinv = 1.0 / d
        S = np.outer(Dinv, Dinv)
        p = min(np.linalg.eigvalsh(P * S)[0] for P, _ in mats)
        q = min(np.linalg.eigvalsh(Q * S)[0] for _, Q in mats)
        if p <= 0 or q <= 0:
            return 0.0, p
        if k_c == 0.0:
            return math.inf, p
        wd = w / d
        wd[1] = 0.0
        beta = float(np.linalg.norm(wd))
        r = q * d[1] ** 2 / (k_c * beta * cst)
        return p * r * r, p

    P0 = mats[1][0]
    d0 = np.sqrt(np.diag(P0) / P0[0, 0])[1:]
    c0, _ = level(np.log(d0))
    if c0 == 0.0 or math.isinf(c0):
        best, logd = c0, np.log(d0)
    else:
        res = minimize(lambda x: -math.log(max(level(x)[0], 1e-300)), np.log(d0), method="Nelder-Mead",
                       options={"maxiter": 600, "xatol": 1e-4, "fatol": 1e-6})
        logd = res.x if level(res.x)[0] > c0 else np.log(d0)
        best = max(c0, level(res.x)[0])
    pyy = max(float(np.linalg.inv(P)[0, 0]) for P, _ in mats) if best > 0 else 0.0

    def e0(c):
        return math.sqrt(2.0 * h * c / (k1 * a * a)) if math.isfinite(c) else math.inf

    unbounded = e0(best)
    if halfwidth_px is not None and halfwidth_px > 0 and best > 0:
        best = min(best, halfwidth_px ** 2 / pyy)
    exc = math.sqrt(best * pyy) if math.isfinite(best) else math.inf
    return {"level": best, "max_initial_error_px": e0(best), "max_initial_error_unbounded_px": unbounded,
            "excursion_bound_px": exc,
            "scales": np.concatenate([[1.0], np.exp(logd)]).tolist()}


# ----------------------------------------------------------------------------- model sampling


def _points(region_points) -> np.ndarray:
    pts = np.asarray(region_points, dtype=float)
    if pts.ndim == 1 and pts.shape == (2,):
        pts = pts[None, :]
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) == 0 or not np.all(np.isfinite(pts)):
        raise ParameterError(f"region_points of shape {pts.shape} is not allowed: expected finite (N, 2) [m]")
    return pts


def mass_bounds(model, region_points) -> tuple[float, float, list[np.ndarray]]:
    """``(λm, λM, [M(p)])``: eigenvalue bounds [kg] of ``model.task_mass_matrix`` over the points."""
    Ms = [np.asarray(model.task_mass_matrix(p), dtype=float) for p in _points(region_points)]
    eig = np.array([np.linalg.eigvalsh(0.5 * (M + M.T)) for M in Ms])
    if np.any(eig <= 0) or not np.all(np.isfinite(eig)):
        raise ParameterError("the task mass matrix is not positive definite at some region point")
    return float(eig.min()), float(eig.max()), Ms


def coriolis_bound(model, region_points, n_directions: int = 32) -> float:
    """``k_c = max ‖C(p, v)‖₂`` over the points and unit velocities v [kg/m]."""
    if not hasattr(model, "task_coriolis_matrix"):
        return 0.0
    kc = 0.0
    for p in _points(region_points):
        for th in np.linspace(0.0, math.pi, n_directions, endpoint=False):  # C linear in v: ±v same norm
            v = np.array([math.cos(th), math.sin(th)])
            C = np.asarray(model.task_coriolis_matrix(p, v), dtype=float)
            kc = max(kc, float(np.linalg.norm(C, 2)))
    return kc


def gravity_stiffness(model, p, delta: float = 1e-6) -> np.ndarray:
    """``∂N/∂X`` [N/m] of ``model.task_gravity`` by central differences."""
    K = np.zeros((2, 2))
    for j in range(2):
        e = np.zeros(2)
        e[j] = delta
        K[:, j] = (np.asarray(model.task_gravity(p + e)) - np.asarray(model.task_gravity(p - e))) / (2 * delta)
    return K


# ----------------------------------------------------------------------------- certificate


@dataclass
class Certificate:
    """Result of :func:`certify`.

    Attributes
    ----------
    certified : bool
        Every condition passes.
    conditions : dict
        ``name → {"value", "threshold", "pass", "kind", "description", ...}``;
        a failed one also carries ``"shortfall"`` and the ``a`` search result.
    info : dict
        Inputs and derived quantities (λm, λM, k_c, h, R̂, timing, ...).
    """

    certified: bool
    conditions: dict[str, dict]
    info: dict = field(default_factory=dict)

    def failures(self) -> list[str]:
        return [k for k, c in self.conditions.items() if not c["pass"]]

    def to_dict(self) -> dict:
        """JSON-serialisable dict (non-finite numbers as the strings "inf"/"nan")."""
        return jsonable({"certified": self.certified, "conditions": self.conditions, "info": self.info},
                        nonfinite="string")

    def to_json(self, **kw) -> str:
        return json.dumps(self.to_dict(), allow_nan=False, **kw)

    def raise_if_uncertified(self) -> None:
        """Raise :class:`ConfigurationRefused` (carrying this certificate) unless certified."""
        if not self.certified:
            raise ConfigurationRefused("configuration not certified: failed " + ", ".join(self.failures())
                                       + "\n" + str(self), certificate=self)

    def __str__(self) -> str:
        from vservo.certificate_report import format_certificate
        return format_certificate(self)


def certify(gains: IBVSPIDGains, model, region_points, true_camera: PlanarCamera,
            estimate_camera: PlanarCamera | None = None, *, frame_period_s: float, latency_s: float = 0.0,
            control_dt_s: float = 1e-3, discretization: str = DEFAULT_METHOD, gravity_compensation: bool = False,
            required_error_px: float | None = None, search_a: bool = True,
            a_range: tuple[float, float] = (1.0, 1e5)) -> Certificate:
    """Compute the certificate of an IBVS-PID configuration (see the module docstring).

    Parameters
    ----------
    gains : IBVSPIDGains
    model
        Robot model with ``task_mass_matrix(p)`` and, optionally,
        ``task_coriolis_matrix(p, v)`` and ``task_gravity(p)``.
    region_points : (N, 2) array
        Points of the operating region [m].
    true_camera, estimate_camera : PlanarCamera
        The camera and the controller's estimate of it (default: exact).
    frame_period_s, latency_s, control_dt_s : float
        Camera period, capture-to-controller latency, control period [s].
    discretization : {"zoh_mean", "zoh", "tustin"}
        The lead filter's discretisation (:mod:`vservo.filters`).
    gravity_compensation : bool
        Whether the controller cancels gravity (otherwise ``∂N/∂X`` enters (c)).
    required_error_px : float, optional
        If given, the region of attraction must cover this initial image error [px].
    search_a : bool
        Run the search (d) for failed conditions.
    """
    from vservo.certificate_search import evaluate
    from vservo.certificate_search import search_a as _search

    check_method(discretization)
    est = true_camera if estimate_camera is None else estimate_camera
    ctx = _context(model, region_points, true_camera, est, frame_period_s, latency_s, control_dt_s,
                   discretization, gravity_compensation, required_error_px)
    conditions = evaluate(gains, ctx)
    certified = all(c["pass"] for c in conditions.values())
    if not certified and search_a:
        _search(gains, ctx, conditions, a_range)
    info = {k: v for k, v in ctx.items() if not k.startswith("_")}
    info["gains"] = {"a": gains.a, "k1": gains.k1, "k2": gains.k2, "k3": gains.k3}
    return Certificate(certified, conditions, info)


def _context(model, region_points, true_cam, est, frame_period_s, latency_s, control_dt_s, discretization,
             gravity_compensation, required_error_px) -> dict:
    pts = _points(region_points)
    n_c, n_f, n_L, base = schedule(control_dt_s, frame_period_s, latency_s)
    lam_m, lam_M, Ms = mass_bounds(model, pts)
    kc = coriolis_bound(model, pts)
    Kgs = [None] * len(pts)
    if not gravity_compensation and hasattr(model, "task_gravity"):
        Kgs = [gravity_stiffness(model, p) for p in pts]
        if all(np.allclose(K, 0.0) for K in Kgs):
            Kgs = [None] * len(pts)
    img = true_cam.to_image(pts)  # the region's extent as the camera sees it (rotation-free)
    ext = img.max(axis=0) - img.min(axis=0)
    halfwidth_px = 0.5 * float(ext.min())
    rot_err = math.remainder(est.theta_rad - true_cam.theta_rad, 2 * math.pi)
    return {
        "region_points_m": pts.tolist(), "n_points": len(pts), "region_halfwidth_px": halfwidth_px,
        "lambda_min_M_kg": lam_m, "lambda_max_M_kg": lam_M, "coriolis_bound_kc": kc,
        "h_true_px_per_m": true_cam.h_px_per_m, "h_estimate_px_per_m": est.h_px_per_m,
        "scale_ratio_estimate_over_true": est.h_px_per_m / true_cam.h_px_per_m,
        "theta_true_rad": true_cam.theta_rad, "theta_estimate_rad": est.theta_rad,
        "rotation_error_deg": math.degrees(rot_err),
        "handedness_true": true_cam.handedness, "handedness_estimate": est.handedness,
        "R_hat_estimate": est.R_hat.tolist(), "R_true": true_cam.R_hat.tolist(),
        "frame_period_s": frame_period_s, "frame_rate_hz": 1.0 / frame_period_s, "latency_s": latency_s,
        "latency_frames": latency_s / frame_period_s, "latency_ticks": latency_s / control_dt_s,
        "control_dt_s": control_dt_s, "discretization": discretization,
        "gravity_compensation": gravity_compensation, "gravity_stiffness_in_loop": Kgs[0] is not None,
        "required_error_px": required_error_px,
        "lambda_max_over_h": lam_M / true_cam.h_px_per_m,
        "_Ms": Ms, "_Kgs": Kgs, "_A_cam": true_cam.h_px_per_m * true_cam.R_hat, "_R_hat": est.R_hat,
    }


def sampled_radii(gains: IBVSPIDGains, ctx: dict, idx=None) -> list[float]:
    """Spectral radius of the linearised sampled loop at each (selected) region point."""
    idx = range(len(ctx["_Ms"])) if idx is None else idx
    out = []
    for i in idx:
        Phi = loop_monodromy(a=gains.a, k1=gains.k1, k2=gains.k2, k3=gains.k3, M=ctx["_Ms"][i],
                             A_cam=ctx["_A_cam"], R_hat=ctx["_R_hat"], control_dt_s=ctx["control_dt_s"],
                             frame_period_s=ctx["frame_period_s"], latency_s=ctx["latency_s"],
                             discretization=ctx["discretization"], K_g=ctx["_Kgs"][i])
        out.append(spectral_radius(Phi))
    return out


def certify_controller(controller, region_points, true_camera: PlanarCamera, *, latency_s: float = 0.0,
                       required_error_px: float | None = None, search_a: bool = True) -> Certificate:
    """:func:`certify` with the gains, model, estimate, periods and options of an :class:`IBVSPID`."""
    return certify(controller.gains, controller.model, region_points, true_camera, controller.camera_estimate,
                   frame_period_s=controller.frame_period_s, latency_s=latency_s,
                   control_dt_s=controller.control_dt_s, discretization=controller.options.discretization,
                   gravity_compensation=controller.options.gravity_compensation,
                   required_error_px=required_error_px, search_a=search_a)
