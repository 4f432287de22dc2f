"""Typed results of the IBVS-PID certificate: conditions, the loop it was computed for, the certificate.

Every result is a frozen dataclass; ``to_dict()`` gives the JSON form stored in
``summary.json`` (conditions keyed by their name, ``"pass"`` for the verdict).
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass

import numpy as np

from vsbase.errors import ConfigurationRefused
from vsbase.jsonable import jsonable
from vsbase.planar import PlanarCamera
from vservo.certificate_report import format_certificate
from vservo.timing import Schedule

__all__ = ["ASearch", "SampledDetails", "Condition", "LoopContext", "Analysis", "Certificate"]


@dataclass(frozen=True)
class ASearch:
    """Where a failed condition passes when only ``a`` changes (the other gains fixed).

    Attributes
    ----------
    smallest_a, largest_a : float or None
        The smallest passing ``a`` [1/s] / the bound below which it passes (None: none found / no bound).
    intervals : tuple of (float, float)
        The passing intervals of ``a`` [1/s] found on the search grid, edges refined by bisection.
    note : str
        How it was found, or why changing ``a`` cannot help.
    """

    smallest_a: float | None
    largest_a: float | None = None
    intervals: tuple[tuple[float, float], ...] = ()
    note: str = ""

    def to_dict(self) -> dict:
        return {"smallest_a": self.smallest_a, "largest_a": self.largest_a,
                "a_pass_intervals": [list(i) for i in self.intervals], "a_note": self.note}


@dataclass(frozen=True)
class SampledDetails:
    """The sampled-data check over the region points.

    Attributes
    ----------
    radii : tuple of float
        Spectral radius ρ of the monodromy at each region point.
    worst_point_m : tuple of float
        The region point [m] with the largest ρ.
    worst_point_px : tuple of float
        The same point in the image of the true camera [px].
    hyperperiod_s : float
        The period [s] the monodromy maps over.
    slowest_time_constant_s : float
        ``−T_H / ln ρ`` [s] (inf when ρ ≥ 1).
    radius_without_integral : float
        ρ with ``k3 = 0``.
    """

    radii: tuple[float, ...]
    worst_point_m: tuple[float, float]
    worst_point_px: tuple[float, float]
    hyperperiod_s: float
    slowest_time_constant_s: float
    radius_without_integral: float

    @property
    def margin(self) -> float:
        """``1 − ρ`` at the worst point."""
        return 1.0 - max(self.radii)

    def to_dict(self) -> dict:
        return {"margin": self.margin, "radii": list(self.radii), "worst_point_m": list(self.worst_point_m),
                "worst_point_px": list(self.worst_point_px), "hyperperiod_s": self.hyperperiod_s,
                "slowest_time_constant_s": self.slowest_time_constant_s,
                "radius_without_integral": self.radius_without_integral}


@dataclass(frozen=True)
class Condition:
    """One condition of the certificate.

    Attributes
    ----------
    name : str
        Identifier (``"sampled_data_stable"`` ...).
    kind : str
        ``"algebraic"``, ``"camera"``, ``"lyapunov"``, ``"sampled"`` (these decide the verdict),
        ``"exact"`` or ``"info"`` (reported beside it).
    value, threshold : float or int
        The quantity and the bound it is compared with, in ``units``.
    relation : str
        ``">"``, ``"<"``, ``">="`` or ``"=="``: ``passed`` is ``value <relation> threshold``.
    passed : bool
    units : str
        Units of ``value`` and ``threshold`` (``""`` for a pure number).
    description : str
    gating : bool
        Whether the verdict depends on it.
    details : SampledDetails or RegionOfAttraction or None
    search : ASearch or None
        For a failed gating condition: what ``a`` would pass.
    """

    name: str
    kind: str
    value: float | int
    threshold: float | int
    relation: str
    passed: bool
    units: str
    description: str
    gating: bool = True
    details: object | None = None
    search: ASearch | None = None

    @property
    def shortfall(self) -> float | None:
        """How far a failed condition is from passing, in ``units`` (None when it passes)."""
        if self.passed:
            return None
        return float(self.value - self.threshold) if self.relation == "<" else float(self.threshold - self.value)

    def to_dict(self) -> dict:
        d = {"kind": self.kind, "value": self.value, "threshold": self.threshold, "relation": self.relation,
             "pass": self.passed, "units": self.units, "gating": self.gating, "description": self.description}
        if self.details is not None:
            det = self.details.to_dict() if hasattr(self.details, "to_dict") else dataclasses.asdict(self.details)
            d.update(det)
        if not self.passed:
            d["shortfall"] = self.shortfall
        if self.search is not None:
            d.update(self.search.to_dict())
        return d


@dataclass(frozen=True)
class LoopContext:
    """The loop a certificate is computed for: the model sampled over the region, the cameras, the timing.

    Attributes
    ----------
    region_points_m : ndarray (N, 2)
        Points of the operating region [m].
    Ms : tuple of ndarray (2, 2)
        Task mass matrix at each point [kg].
    Kgs : tuple of (ndarray (2, 2) or None)
        Uncompensated task-gravity stiffness ``∂N/∂X`` at each point [N/m] (None: none in the loop).
    lambda_min_M_kg, lambda_max_M_kg : float
        Eigenvalue bounds of M over the points [kg].
    coriolis_bound_kc : float
        ``max ‖C(p, v)‖₂`` over the points and unit velocities [kg/m].
    true_camera, estimate_camera : PlanarCamera
    schedule : Schedule
        The runner's timing (physics tick, control period, frame period, exposure, latency, blur samples).
    discretization : str
        The lead filter's discretisation.
    gravity_compensation : bool
    required_error_px : float or None
        Initial image error [px] the region of attraction must cover.
    region_halfwidth_px : float
        Half the smaller image extent of the region [px].
    """

    region_points_m: np.ndarray
    Ms: tuple[np.ndarray, ...]
    Kgs: tuple[np.ndarray | None, ...]
    lambda_min_M_kg: float
    lambda_max_M_kg: float
    coriolis_bound_kc: float
    true_camera: PlanarCamera
    estimate_camera: PlanarCamera
    schedule: Schedule
    discretization: str
    gravity_compensation: bool
    required_error_px: float | None
    region_halfwidth_px: float

    @property
    def h_px_per_m(self) -> float:
        """The true camera's scale [px/m]."""
        return self.true_camera.h_px_per_m

    @property
    def A_cam(self) -> np.ndarray:
        """True camera map ``h R(θ) F`` [px/m]."""
        return self.true_camera.h_px_per_m * self.true_camera.R_hat

    @property
    def rotation_error_deg(self) -> float:
        """``θ̂ − θ`` wrapped to (−180, 180] [deg]."""
        return math.degrees(math.remainder(self.estimate_camera.theta_rad - self.true_camera.theta_rad,
                                           2 * math.pi))

    def to_dict(self) -> dict:
        s, t, e = self.schedule, self.true_camera, self.estimate_camera
        return {
            "region_points_m": np.asarray(self.region_points_m).tolist(), "n_points": len(self.region_points_m),
            "region_halfwidth_px": self.region_halfwidth_px,
            "lambda_min_M_kg": self.lambda_min_M_kg, "lambda_max_M_kg": self.lambda_max_M_kg,
            "coriolis_bound_kc": self.coriolis_bound_kc,
            "h_true_px_per_m": t.h_px_per_m, "h_estimate_px_per_m": e.h_px_per_m,
            "scale_ratio_estimate_over_true": e.h_px_per_m / t.h_px_per_m,
            "theta_true_rad": t.theta_rad, "theta_estimate_rad": e.theta_rad,
            "rotation_error_deg": self.rotation_error_deg,
            "handedness_true": t.handedness, "handedness_estimate": e.handedness,
            "R_hat_estimate": e.R_hat.tolist(), "R_true": t.R_hat.tolist(),
            "physics_dt_s": s.physics_dt_s, "control_dt_s": s.control_dt_s,
            "frame_period_s": s.frame_period_s, "frame_rate_hz": 1.0 / s.frame_period_s,
            "exposure_s": s.exposure_s, "blur_samples": s.blur_samples, "latency_s": s.latency_s,
            "latency_frames": s.latency_s / s.frame_period_s, "latency_ticks": s.latency_s / s.control_dt_s,
            "discretization": self.discretization, "gravity_compensation": self.gravity_compensation,
            "gravity_stiffness_in_loop": self.Kgs[0] is not None, "required_error_px": self.required_error_px,
            "lambda_max_over_h": self.lambda_max_M_kg / t.h_px_per_m,
        }


@dataclass(frozen=True)
class Analysis:
    """Numbers reported beside the conditions.

    Attributes
    ----------
    h_min_lyapunov_px_per_m, h_min_paper_worst_case_px_per_m : float or None
        Smallest h [px/m] at which the Lyapunov conditions hold (endpoint check / the paper's worst-case
        form), None when no h up to 1e7 px/m does.
    h_min_continuous_px_per_m : float or None
        Exact (Routh–Hurwitz) bound on h [px/m] for the continuous loop over the λ range (None: no h helps).
    k3_max_continuous : float
        ``2a³k2`` [N·s/px]: the continuous loop needs ``k3`` below it.
    lyapunov_share_of_stable_plane : float
        Share of the continuous-stable ``k1 × k2`` plane (each ÷/× 100 around the gains, log grid) that
        the Lyapunov conditions certify.
    smallest_a_certified : float or None
        Smallest ``a`` [1/s] certifying everything, the other gains fixed (only when not certified and
        the search ran; None: none found or some failure does not depend on ``a``).
    a_certified_intervals : tuple of (float, float)
        Intervals of ``a`` [1/s] that certify everything.
    search_ran : bool
    """

    h_min_lyapunov_px_per_m: float | None
    h_min_paper_worst_case_px_per_m: float | None
    h_min_continuous_px_per_m: float | None
    k3_max_continuous: float
    lyapunov_share_of_stable_plane: float
    smallest_a_certified: float | None = None
    a_certified_intervals: tuple[tuple[float, float], ...] = ()
    search_ran: bool = False

    def to_dict(self) -> dict:
        d = {"h_min_lyapunov_px_per_m": self.h_min_lyapunov_px_per_m,
             "h_min_paper_worst_case_px_per_m": self.h_min_paper_worst_case_px_per_m,
             "h_min_continuous_px_per_m": self.h_min_continuous_px_per_m,
             "k3_max_continuous": self.k3_max_continuous,
             "lyapunov_share_of_stable_plane": self.lyapunov_share_of_stable_plane}
        if self.search_ran:
            d["smallest_a_certified"] = self.smallest_a_certified
            d["a_certified_intervals"] = [list(i) for i in self.a_certified_intervals]
        return d


@dataclass(frozen=True)
class Certificate:
    """Result of :func:`vservo.certificate.certify`.

    Attributes
    ----------
    certified : bool
        Every gating condition passes.
    conditions : tuple of Condition
    gains : IBVSPIDGains
    context : LoopContext
    analysis : Analysis
    """

    certified: bool
    conditions: tuple[Condition, ...]
    gains: object
    context: LoopContext
    analysis: Analysis

    def condition(self, name: str) -> Condition:
        """The condition called ``name`` (KeyError naming the known ones otherwise)."""
        for c in self.conditions:
            if c.name == name:
                return c
        raise KeyError(f"no condition {name!r}: the certificate has {[c.name for c in self.conditions]}")

    def failures(self) -> list[str]:
        """Names of the failed gating conditions."""
        return [c.name for c in self.conditions if c.gating and not c.passed]

    @property
    def info(self) -> dict:
        """Inputs and derived numbers as a JSON-ready dict (the ``"info"`` of :meth:`to_dict`)."""
        g = self.gains
        d = self.context.to_dict()
        d.update(self.analysis.to_dict())
        d["gains"] = {"a": g.a, "k1": g.k1, "k2": g.k2, "k3": g.k3}
        return d

    def to_dict(self) -> dict:
        """JSON-serialisable dict (non-finite numbers as the strings "inf"/"nan")."""
        return jsonable({"certified": self.certified, "conditions": {c.name: c.to_dict() for c in self.conditions},
                         "info": self.info}, nonfinite="string")

    def to_json(self, **kw) -> str:
        return json.dumps(self.to_dict(), allow_nan=False, **kw)

    def raise_if_uncertified(self) -> None:
        """Raise :class:`ConfigurationRefused` (carrying this certificate) unless certified."""
        if not self.certified:
            raise ConfigurationRefused("configuration not certified: failed " + ", ".join(self.failures())
                                       + "\n" + str(self), certificate=self)

    def __str__(self) -> str:
        return format_certificate(self)
