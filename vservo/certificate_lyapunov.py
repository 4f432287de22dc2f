"""The continuous-time analysis of IBVS-PID: the strict Lyapunov function, its region of attraction and the
exact (Routh–Hurwitz) stability boundary of the continuous loop.

Paper: M. A. Trujano, R. Garrido, A. Soria, *Control visual tipo PID para un robot
paralelo plano redundante* ("seed 001"); its Lyapunov function (eq. 24) with the
coefficients restored so that ``V̇`` is exactly the derivative of ``V``.

Continuous closed loop with constant M (per eigen-direction of M, ``M = λ``),
state ``(Y [px], Ẋ [m/s], ϑ [px/s²], Z [px·s])``::

    Ẏ = −h Ẋ,   λ Ẍ = a²(k1 Y + k2 ϑ + k3 Z),   ϑ̇ = −2aϑ − a²h Ẋ,   Ż = Y.

Its characteristic polynomial, with ``g = h a²/λ`` [1/s²]::

    s⁴ + 2a s³ + g(k1 + a²k2) s² + g(2a k1 + k3) s + 2a g k3

(``k3 = 0``: the cubic ``s³ + 2a s² + g(k1 + a²k2) s + 2a g k1``).  Routh–Hurwitz
(all coefficients positive, ``b1 b2 > b3``, ``b3(b1 b2 − b3) > b1² b4``) gives the
exact boundary: with ``k3 = 0`` the loop is stable for **all** positive gains;
with ``k3 > 0`` iff ``k3 < 2a³k2`` and ``(h/λ)(2a k1 + k3)(2a³k2 − k3) > 8a k3``.
The paper's Lyapunov conditions are sufficient, not necessary: they are stricter
(:func:`lyapunov_share_of_stable_plane` measures by how much).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from vservo.ibvs import IBVSPIDGains

__all__ = ["lyapunov_matrices", "lyapunov_value", "lyapunov_rate", "closed_loop_matrix", "lyapunov_margins",
           "paper_worst_case_Q", "lyapunov_h_threshold", "RegionOfAttraction", "region_of_attraction",
           "characteristic_polynomial", "routh_hurwitz_margins", "continuous_stable", "continuous_h_threshold",
           "lyapunov_certifies", "lyapunov_share_of_stable_plane"]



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
    """``V`` of seed 001 eq. (24) (coefficients restored) for 2-vectors and a 2×2 M."""
    a, k1, k2, k3 = gains.a, gains.k1, gains.k2, gains.k3
    M = np.asarray(M, dtype=float)
    Y, Xd, vt, Z = (np.asarray(v, dtype=float) for v in (Y, Xd, vt, Z))
    MX = M @ Xd
    return float(k1 * a * a / (2 * h) * Y @ Y + 0.5 * Xd @ MX + k2 / (2 * h) * vt @ vt
                 + k1 * k3 * a / (h * k2) * Z @ Z - k1 / (h * a * k2) * Y @ MX + 1 / (h * a) * vt @ MX
                 - k3 / (h * a * k2) * Z @ MX + k3 * a * a / h * Y @ Z)


def lyapunov_rate(gains: IBVSPIDGains, h: float, M, Y, Xd, vt, Z, C=None) -> float:
    """``V̇`` along the closed loop: the quadratic part plus, given ``C(X, Ẋ)``,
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


@dataclass(frozen=True)
class RegionOfAttraction:
    """The certified level set ``V ≤ level`` and what it covers.

    Attributes
    ----------
    level : float
        Level ``c`` of V [N·m] (0: nothing certified; inf: no Coriolis term, no cubic bound).
    max_initial_error_px : float
        Largest initial image error at rest inside the (capped) level set, ``√(2hc/(k1a²))`` [px].
    max_initial_error_unbounded_px : float
        The same without the cap on the image excursion [px].
    excursion_bound_px : float
        Bound on ``|Y|`` inside the level set [px].
    scales : tuple of float
        The state scaling ``D`` used (``d_Y = 1``), or empty when nothing is certified.
    """

    level: float
    max_initial_error_px: float
    max_initial_error_unbounded_px: float
    excursion_bound_px: float
    scales: tuple[float, ...] = ()

    @classmethod
    def none(cls) -> RegionOfAttraction:
        return cls(0.0, 0.0, 0.0, 0.0, ())


def region_of_attraction(gains: IBVSPIDGains, h: float, lam_m: float, lam_M: float, k_c: float,
                         halfwidth_px: float | None = None) -> RegionOfAttraction:
    """Largest certified level ``c`` of V and the initial image error at rest it covers.

    In scaled coordinates ``x̃ = D x`` (``D`` optimised, ``d_Y = 1``):
    ``V ≥ p|x̃|²``, ``V̇ ≤ −q|x̃|² + (k_c β/d_Ẋ²)·(2/(3√3))·|x̃|³`` with
    ``β = ‖(w_Y/d_Y, w_ϑ/d_ϑ, w_Z/d_Z)‖``, so V̇ < 0 for ``0 < |x̃| < r`` and
    ``c = p r²``.  Inside ``V ≤ c``, ``|Y|² ≤ c · max_λ (P(λ)⁻¹)_YY`` (the excursion
    bound; ``λ ↦ eᵀP(λ)⁻¹e`` is convex, so the endpoints suffice).  With
    ``halfwidth_px`` the level is capped so that this excursion stays within it.
    Returns a :class:`RegionOfAttraction`.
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
    return RegionOfAttraction(best, e0(best), unbounded, exc, tuple(np.concatenate([[1.0], np.exp(logd)]).tolist()))




# ----------------------------------------------------------------------------- the exact continuous boundary


def characteristic_polynomial(a: float, k1: float, k2: float, k3: float, h: float, lam: float) -> np.ndarray:
    """Coefficients (highest power first) of ``det(sI − A)`` of :func:`closed_loop_matrix`.

    ``s⁴ + 2a s³ + g(k1 + a²k2) s² + g(2a k1 + k3) s + 2a g k3`` with ``g = h a²/λ`` [1/s²];
    for ``k3 = 0`` the cubic ``s³ + 2a s² + g(k1 + a²k2) s + 2a g k1``.
    """
    g = h * a * a / lam
    if k3 == 0.0:
        return np.array([1.0, 2 * a, g * (k1 + a * a * k2), 2 * a * g * k1])
    return np.array([1.0, 2 * a, g * (k1 + a * a * k2), g * (2 * a * k1 + k3), 2 * a * g * k3])


def routh_hurwitz_margins(a: float, k1: float, k2: float, k3: float, h: float, lam: float) -> tuple[float, float]:
    """The two Routh–Hurwitz conditions of the continuous loop for ``k3 > 0``, as margins (> 0 ⇔ holds).

    Returns ``(2a³k2 − k3 [N·s/px], (h/λ)(2a k1 + k3)(2a³k2 − k3) − 8a k3 [N/px])``;
    both are ``+inf`` when ``k3 = 0`` (stable for every positive ``a, k1, k2``).  From
    ``b1 b2 − b3 = g(2a³k2 − k3)`` and ``b3(b1 b2 − b3) − b1² b4 = g a²·[(h/λ)(2ak1 + k3)(2a³k2 − k3) − 8a k3]``.
    """
    if k3 == 0.0:
        return math.inf, math.inf
    m1 = 2 * a ** 3 * k2 - k3
    return m1, (h / lam) * (2 * a * k1 + k3) * m1 - 8 * a * k3


def continuous_stable(a: float, k1: float, k2: float, k3: float, h: float, lam: float) -> bool:
    """Exact: the continuous loop (exact camera estimate, constant M = λ) is asymptotically stable."""
    if min(a, k1, k2, h, lam) <= 0 or k3 < 0:
        return False
    m1, m2 = routh_hurwitz_margins(a, k1, k2, k3, h, lam)
    return m1 > 0 and m2 > 0


def continuous_h_threshold(gains: IBVSPIDGains, lam_M: float) -> float | None:
    """Smallest camera scale h [px/m] above which the continuous loop is stable for every ``λ ≤ λM``.

    ``8a k3 λM / ((2a k1 + k3)(2a³k2 − k3))`` (0 when ``k3 = 0``); None when ``k3 ≥ 2a³k2`` (no h helps).
    """
    a, k1, k2, k3 = gains.a, gains.k1, gains.k2, gains.k3
    if k3 == 0.0:
        return 0.0
    m1 = 2 * a ** 3 * k2 - k3
    if m1 <= 0:
        return None
    return 8 * a * k3 * lam_M / ((2 * a * k1 + k3) * m1)


def lyapunov_certifies(gains: IBVSPIDGains, h: float, lam_m: float, lam_M: float) -> bool:
    """The paper's sufficient conditions: V positive definite and V̇'s quadratic part negative definite."""
    vp, vq = lyapunov_margins(gains, h, lam_m, lam_M)
    return vp > 0 and vq > 0


def lyapunov_share_of_stable_plane(gains: IBVSPIDGains, h: float, lam_m: float, lam_M: float, *,
                                   span: float = 100.0, n: int = 41) -> tuple[float, int]:
    """Share of the continuous-stable ``k1 × k2`` plane that the Lyapunov conditions certify.

    ``k1`` and ``k2`` each on a log grid of ``n`` values over ``[x/span, x·span]`` around the
    given gains (``a``, ``k3``, ``h`` and the λ range fixed).  Returns ``(share, n_stable)``:
    certified and stable points over the stable points (every certified point is stable).
    """
    k1s = np.geomspace(gains.k1 / span, gains.k1 * span, n)
    k2s = np.geomspace(gains.k2 / span, gains.k2 * span, n)
    stable = certified = 0
    for k1 in k1s:
        for k2 in k2s:
            g = IBVSPIDGains(a=gains.a, k1=float(k1), k2=float(k2), k3=gains.k3)
            if not all(continuous_stable(g.a, g.k1, g.k2, g.k3, h, lam) for lam in (lam_m, lam_M)):
                continue
            stable += 1
            certified += lyapunov_certifies(g, h, lam_m, lam_M)
    return (certified / stable if stable else 0.0), stable
