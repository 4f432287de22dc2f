"""The configure-time stability certificate of IBVS-PID.

Given the gains, the robot model, points of the operating region, the true
camera, the controller's camera estimate and the runner's timing, it checks

(a) the algebraic conditions of seed 001 (Trujano, Garrido, Soria, *Control visual
    tipo PID para un robot paralelo plano redundante*): positivity,
    ``k1² > a k2 k3`` (eq. 23), ``a² k2 > k1``; and that the estimate's
    handedness is the camera's;
(b) the strict Lyapunov function of the paper (eq. 24, coefficients restored) for
    the closed loop with constant M, state ``(Y, Ẋ, ϑ, Z)``::

        V  = xᵀ P(M) x,     V̇ = −xᵀ Q(M) x + (terms cubic in the state, from C)

    (:mod:`vservo.certificate_lyapunov`).  ``P`` and ``Q`` involve M only through
    ``wᵀ M Ẋ``; in the eigenbasis of M they split into scalar forms with
    ``M = λ_i``, affine in λ, so **checking the two endpoints ``λm, λM``
    (eigenvalue bounds of M sampled over the region) proves the condition for every
    symmetric M with spectrum in ``[λm, λM]``.**  The paper's worst case (``λm`` on
    the diagonal, ``λM`` off it) is also reported.  With ``‖C(X,Ẋ)‖ ≤ k_c‖Ẋ‖``
    sampled over the region, V̇ < 0 inside the largest level set ``V ≤ c``,
    reported as the largest initial image error at rest it contains,
    ``√(2hc/(k1a²))`` [px];
(c) the sampled-data loop linearised at every region point
    (:mod:`vservo.certificate_sampled`, with the runner's
    :class:`~vservo.timing.Schedule`): spectral radius < 1 and its margin;
(d) for every failed condition: by how much, and the intervals of ``a`` (other
    gains fixed) for which it passes, on a log grid refined by bisection.

Beside them it reports the exact (Routh–Hurwitz) stability boundary of the
continuous loop, which the Lyapunov conditions — sufficient, not necessary —
approach from inside: they certify only part of the stable gains
(``Analysis.lyapunov_share_of_stable_plane``).  The verdict is (a), (b) and (c).

The certified region of attraction assumes that the trajectory stays in the
region where ``λm, λM, k_c`` were sampled; the level set's bound on the image
excursion is reported next to it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from vsbase.errors import ParameterError
from vsbase.planar import PlanarCamera
from vservo.certificate_lyapunov import (
    RegionOfAttraction,
    closed_loop_matrix,
    lyapunov_h_threshold,
    lyapunov_margins,
    lyapunov_matrices,
    lyapunov_rate,
    lyapunov_value,
    paper_worst_case_Q,
    region_of_attraction,
)
from vservo.certificate_sampled import timing_schedule
from vservo.certificate_search import analysis, evaluate, sampled_radii
from vservo.certificate_search import search_a as _search
from vservo.certificate_types import Analysis, ASearch, Certificate, Condition, LoopContext, SampledDetails
from vservo.filters import DEFAULT_METHOD, check_method
from vservo.ibvs import IBVSPIDGains
from vservo.timing import Schedule

__all__ = ["Certificate", "Condition", "ASearch", "Analysis", "LoopContext", "SampledDetails", "RegionOfAttraction",
           "certify", "certify_controller", "loop_context", "mass_bounds", "coriolis_bound", "gravity_stiffness",
           "sampled_radii", "lyapunov_matrices", "lyapunov_value", "lyapunov_rate", "closed_loop_matrix",
           "lyapunov_margins", "paper_worst_case_Q", "lyapunov_h_threshold", "region_of_attraction"]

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


def certify(gains: IBVSPIDGains, model, region_points, true_camera: PlanarCamera,
            estimate_camera: PlanarCamera | None = None, *, schedule: Schedule | None = None,
            frame_period_s: float | None = None, latency_s: float = 0.0, control_dt_s: float = 1e-3,
            exposure_s: float = 0.0, blur_samples: int = 1, discretization: str = DEFAULT_METHOD,
            gravity_compensation: bool = False, required_error_px: float | None = None, search_a: bool = True,
            a_range: tuple[float, float] = (1.0, 1e4)) -> Certificate:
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
    schedule : Schedule, optional
        The runner's timing (:class:`vservo.timing.Schedule` with the camera's frame period, exposure,
        latency and blur samples).  Without it, one is built from the periods below
        (:func:`vservo.certificate_sampled.timing_schedule`).
    frame_period_s, latency_s, control_dt_s, exposure_s : float
        Camera period, capture-to-controller latency, control period, exposure [s] (without ``schedule``).
    blur_samples : int
        Positions averaged over the exposure (without ``schedule``).
    discretization : {"zoh_mean", "zoh", "tustin"}
        The lead filter's discretisation (:mod:`vservo.filters`).
    gravity_compensation : bool
        Whether the controller cancels gravity (otherwise ``∂N/∂X`` enters (c)).
    required_error_px : float, optional
        If given, the region of attraction must cover this initial image error [px].
    search_a : bool
        Run the search (d) when not certified.
    a_range : (float, float)
        Range of ``a`` [1/s] searched.
    """
    check_method(discretization)
    if schedule is None:
        if frame_period_s is None:
            raise ParameterError("frame_period_s = None is not allowed without a schedule: give the camera period "
                                 "[s] or the runner's Schedule")
        schedule = timing_schedule(control_dt_s, frame_period_s, latency_s, exposure_s, blur_samples)
    ctx = loop_context(model, region_points, true_camera, estimate_camera, schedule, discretization,
                       gravity_compensation, required_error_px)
    conditions = evaluate(gains, ctx)
    certified = all(c.passed for c in conditions if c.gating)
    an = analysis(gains, ctx)
    if not certified and search_a:
        conditions, smallest, intervals = _search(gains, ctx, conditions, a_range)
        an = dataclasses.replace(an, smallest_a_certified=smallest, a_certified_intervals=intervals,
                                 search_ran=True)
    return Certificate(certified, conditions, gains, ctx, an)


def loop_context(model, region_points, true_camera: PlanarCamera, estimate_camera: PlanarCamera | None,
                 schedule: Schedule, discretization: str = DEFAULT_METHOD, gravity_compensation: bool = False,
                 required_error_px: float | None = None) -> LoopContext:
    """Sample the model over the region and collect what the conditions need."""
    if schedule.frame_period_s is None:
        raise ParameterError("schedule.frame_period_s = None is not allowed: the certificate needs a camera")
    est = true_camera if estimate_camera is None else estimate_camera
    pts = _points(region_points)
    lam_m, lam_M, Ms = mass_bounds(model, pts)
    kc = coriolis_bound(model, pts)
    Kgs = [None] * len(pts)
    if not gravity_compensation and hasattr(model, "task_gravity"):
        Kgs = [gravity_stiffness(model, p) for p in pts]
        if all(np.allclose(K, 0.0) for K in Kgs):
            Kgs = [None] * len(pts)
    img = true_camera.to_image(pts)  # the region's extent as the camera sees it (rotation-free)
    ext = img.max(axis=0) - img.min(axis=0)
    return LoopContext(pts, tuple(Ms), tuple(Kgs), lam_m, lam_M, kc, true_camera, est, schedule, discretization,
                       bool(gravity_compensation), required_error_px, 0.5 * float(ext.min()))


def certify_controller(controller, region_points, true_camera: PlanarCamera, *, latency_s: float = 0.0,
                       exposure_s: float = 0.0, blur_samples: int = 1, physics_dt_s: float | None = None,
                       required_error_px: float | None = None, search_a: bool = True) -> Certificate:
    """:func:`certify` with the gains, model, estimate, periods and options of an :class:`IBVSPID`.

    The camera's latency, exposure and blur samples [s] are not the controller's: give them here
    (with the runner's ``physics_dt_s`` to place the blur samples exactly as the runner does).
    """
    sched = timing_schedule(controller.control_dt_s, controller.frame_period_s, latency_s, exposure_s,
                            blur_samples, physics_dt_s)
    return certify(controller.gains, controller.model, region_points, true_camera, controller.camera_estimate,
                   schedule=sched, discretization=controller.options.discretization,
                   gravity_compensation=controller.options.gravity_compensation,
                   required_error_px=required_error_px, search_a=search_a)
