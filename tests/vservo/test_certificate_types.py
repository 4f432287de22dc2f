"""The certificate's results as data: every key and value of ``to_dict``, the JSON form, the refusal, and
:func:`certify_controller` passing the controller's own settings on.

The reference for each value is the input it comes from (the cameras, the schedule, the options given here)
or the attribute it reports; the key sets are written out, so a renamed or lost key fails.
"""

import dataclasses
import json
import math

import numpy as np
import pytest

from tests.vservo.certificate_models import ConstMass
from vsbase.errors import ConfigurationRefused
from vsbase.planar import PlanarCamera
from vservo.certificate import certify, certify_controller
from vservo.certificate_lyapunov import RegionOfAttraction
from vservo.ibvs import IBVSPID, IBVSPIDGains, IBVSPIDOptions
from vservo.references import ConstantReference

PAPER = IBVSPIDGains()
M0 = np.diag([0.21, 0.25])
KG = np.array([[30.0, 5.0], [5.0, -20.0]])   # ∂N/∂X of the model below [N/m]


class GravityMass(ConstMass):
    """Constant M and an affine task gravity ``N(X) = N0 + KG X`` (stiffness KG everywhere)."""

    gravity_floats = (0.0, 0.0, 0.0)

    def task_gravity(self, p):
        return np.array([1.0, -2.0]) + KG @ np.asarray(p, float)


CAM = PlanarCamera(1500.0, theta_rad=0.4)
EST = PlanarCamera(1400.0, theta_rad=0.4 + math.radians(10.0))
POINT = np.array([[0.002, -0.001]])


@pytest.fixture(scope="module")
def failed():
    """One region point, tustin filter, uncompensated gravity, a required error: the sampled check fails at 250
    frames/s with 2 frames of latency, and the search runs."""
    c = certify(PAPER, GravityMass(M0), POINT, CAM, EST, frame_period_s=4e-3, latency_s=8e-3, exposure_s=1e-3,
                blur_samples=3, discretization="tustin", required_error_px=2.5)
    assert not c.certified and "sampled_data_stable" in c.failures()
    return c


CONTEXT_KEYS = {
    "region_points_m", "n_points", "region_halfwidth_px", "lambda_min_M_kg", "lambda_max_M_kg", "coriolis_bound_kc",
    "h_true_px_per_m", "h_estimate_px_per_m", "scale_ratio_estimate_over_true", "theta_true_rad",
    "theta_estimate_rad", "rotation_error_deg", "handedness_true", "handedness_estimate", "R_hat_estimate",
    "R_true", "physics_dt_s", "control_dt_s", "frame_period_s", "frame_rate_hz", "exposure_s", "blur_samples",
    "latency_s", "latency_frames", "latency_ticks", "discretization", "gravity_compensation",
    "gravity_stiffness_in_loop", "required_error_px", "lambda_max_over_h"}
ANALYSIS_KEYS = {"h_min_lyapunov_px_per_m", "h_min_paper_worst_case_px_per_m", "h_min_continuous_px_per_m",
                 "k3_max_continuous", "lyapunov_share_of_stable_plane"}
CONDITION_KEYS = {"kind", "value", "threshold", "relation", "pass", "units", "gating", "description"}
SAMPLED_KEYS = {"margin", "radii", "worst_point_m", "worst_point_px", "hyperperiod_s", "slowest_time_constant_s",
                "radius_without_integral"}
SEARCH_KEYS = {"smallest_a", "largest_a", "a_pass_intervals", "a_note"}


def test_the_context_dict_is_the_inputs(failed):
    d = failed.context.to_dict()
    assert set(d) == CONTEXT_KEYS
    assert d["region_points_m"] == POINT.tolist() and d["n_points"] == 1
    assert d["theta_true_rad"] == 0.4 and d["theta_estimate_rad"] == 0.4 + math.radians(10.0)
    assert d["handedness_true"] == CAM.handedness and d["handedness_estimate"] == EST.handedness
    assert d["R_true"] == CAM.R_hat.tolist() and d["R_hat_estimate"] == EST.R_hat.tolist()
    assert d["R_true"] != d["R_hat_estimate"]
    assert (d["physics_dt_s"], d["control_dt_s"], d["frame_period_s"], d["latency_s"]) == pytest.approx(
        (1e-3, 1e-3, 4e-3, 8e-3), rel=1e-12)
    assert d["exposure_s"] == 1e-3 and d["blur_samples"] == 3
    assert d["discretization"] == "tustin" and d["gravity_compensation"] is False
    assert d["gravity_stiffness_in_loop"] is True and d["required_error_px"] == 2.5
    np.testing.assert_allclose(failed.context.Kgs[0], KG, rtol=1e-6)
    # without gravity in the loop (compensated, or a model without task_gravity) the flag is False
    for model, comp in ((GravityMass(M0), True), (ConstMass(M0), False)):
        c = certify(PAPER, model, POINT, CAM, frame_period_s=1e-3, gravity_compensation=comp, search_a=False)
        assert c.context.to_dict()["gravity_stiffness_in_loop"] is False and c.context.Kgs == (None,)
        assert c.context.to_dict()["gravity_compensation"] is comp and c.context.to_dict()["required_error_px"] is None


def test_every_condition_dict_is_its_attributes(failed):
    for c in failed.conditions:
        d = c.to_dict()
        keys = set(CONDITION_KEYS)
        if c.details is not None:
            keys |= SAMPLED_KEYS if c.name == "sampled_data_stable" else {f.name for f in dataclasses.fields(
                RegionOfAttraction)}
        if not c.passed:
            keys.add("shortfall")
        if c.search is not None:
            keys |= SEARCH_KEYS
        assert set(d) == keys, c.name
        assert (d["kind"], d["value"], d["threshold"], d["relation"], d["pass"], d["units"], d["gating"],
                d["description"]) == (c.kind, c.value, c.threshold, c.relation, c.passed, c.units, c.gating,
                                      c.description)
    s = failed.condition("sampled_data_stable")
    det, d = s.details, s.to_dict()
    assert d["margin"] == 1.0 - max(det.radii) and d["radii"] == list(det.radii)
    assert d["worst_point_m"] == POINT[0].tolist()
    assert d["worst_point_px"] == pytest.approx(CAM.to_image(POINT[0]).tolist(), rel=1e-12)
    assert (d["hyperperiod_s"], d["slowest_time_constant_s"], d["radius_without_integral"]) == (
        det.hyperperiod_s, det.slowest_time_constant_s, det.radius_without_integral)
    assert d["hyperperiod_s"] == pytest.approx(4e-3) and d["slowest_time_constant_s"] == math.inf
    assert d["shortfall"] == s.value - 1.0
    srch = s.search
    assert (d["smallest_a"], d["largest_a"], d["a_pass_intervals"], d["a_note"]) == (
        srch.smallest_a, srch.largest_a, [list(i) for i in srch.intervals], srch.note)
    assert d["a_pass_intervals"] and d["a_note"]
    r = failed.condition("region_of_attraction")
    assert {f.name: r.to_dict()[f.name] for f in dataclasses.fields(r.details)} == dataclasses.asdict(r.details)


def test_the_analysis_dict_and_the_certificate_json(failed):
    an = failed.analysis
    d = an.to_dict()
    assert set(d) == ANALYSIS_KEYS | {"smallest_a_certified", "a_certified_intervals"}
    assert d["h_min_paper_worst_case_px_per_m"] == an.h_min_paper_worst_case_px_per_m
    assert d["lyapunov_share_of_stable_plane"] == an.lyapunov_share_of_stable_plane
    assert d["smallest_a_certified"] == an.smallest_a_certified is not None
    assert d["a_certified_intervals"] == [list(i) for i in an.a_certified_intervals] != []
    assert set(dataclasses.replace(an, search_ran=False).to_dict()) == ANALYSIS_KEYS
    # the JSON form: its three parts, the conditions by name, the info; the infinite time constant as "inf"
    full = failed.to_dict()
    assert set(full) == {"certified", "conditions", "info"} and full["certified"] is False
    assert list(full["conditions"]) == [c.name for c in failed.conditions]
    assert set(full["info"]) == CONTEXT_KEYS | set(d) | {"gains"}
    assert full["info"]["gains"] == {"a": PAPER.a, "k1": PAPER.k1, "k2": PAPER.k2, "k3": PAPER.k3}
    assert full["conditions"]["sampled_data_stable"]["slowest_time_constant_s"] == "inf"
    text = failed.to_json()
    assert json.loads(text) == full and "\n" not in text
    assert failed.to_json(indent=1) == json.dumps(full, indent=1)


def test_the_refusal_names_the_failures_and_shows_the_certificate():
    c = certify(PAPER, ConstMass(M0), POINT, PlanarCamera(1000.0), frame_period_s=1e-3, search_a=False)
    assert c.failures() == ["V_positive_definite", "Vdot_negative_definite"]
    with pytest.raises(ConfigurationRefused) as ei:
        c.raise_if_uncertified()
    assert ei.value.certificate is c
    assert str(ei.value).startswith("configuration not certified: failed V_positive_definite, "
                                    "Vdot_negative_definite\n" + str(c))
    with pytest.raises(KeyError, match=r"no condition 'nope': the certificate has \['positivity', "):
        c.condition("nope")
    # nothing certified: the region of attraction is empty
    roa = c.condition("region_of_attraction")
    assert roa.value == 0.0 and roa.details == RegionOfAttraction(0.0, 0.0, 0.0, 0.0, ())
    assert (roa.details.level, roa.details.max_initial_error_px, roa.details.max_initial_error_unbounded_px,
            roa.details.excursion_bound_px, roa.details.scales) == (0.0, 0.0, 0.0, 0.0, ())


def test_certify_controller_passes_the_controllers_settings_on():
    """The controller's filter discretisation, gravity compensation and periods, and the given latency,
    exposure, blur samples, physics tick, required error and search flag reach the certificate; the defaults
    are no latency, no exposure, one blur sample, and the search on."""
    opts = IBVSPIDOptions(discretization="tustin", gravity_compensation=True)
    ctrl = IBVSPID(PAPER, GravityMass(M0), EST, ConstantReference((0.0, 0.0)), frame_period_s=4e-3, options=opts)
    c = certify_controller(ctrl, POINT, CAM, latency_s=8e-3, exposure_s=1e-3, blur_samples=3, physics_dt_s=1e-4,
                           required_error_px=2.5, search_a=False)
    ctx = c.context
    assert ctx.discretization == "tustin" and ctx.gravity_compensation is True and ctx.Kgs == (None,)
    assert ctx.required_error_px == 2.5 and ctx.estimate_camera is EST
    s = ctx.schedule
    assert (s.physics_dt_s, s.control_dt_s, s.frame_period_s, s.latency_s, s.exposure_s, s.blur_samples) == (
        1e-4, 1e-3, 4e-3, 8e-3, 1e-3, 3)
    assert not c.certified and not c.analysis.search_ran
    ref = certify(PAPER, GravityMass(M0), POINT, CAM, EST, schedule=s, discretization="tustin",
                  gravity_compensation=True, required_error_px=2.5, search_a=False)
    assert c.condition("sampled_data_stable").value == ref.condition("sampled_data_stable").value
    d = certify_controller(ctrl, POINT, CAM, search_a=False)
    s = d.context.schedule
    assert (s.latency_s, s.exposure_s, s.blur_samples, s.physics_dt_s) == (0.0, 0.0, 1, 1e-3)
    assert d.context.required_error_px is None
    assert certify_controller(ctrl, POINT, CAM, latency_s=8e-3).analysis.search_ran


def test_each_conditions_value_kind_and_units_are_its_definition(failed):
    """The value each condition reports is the quantity its relation compares (not only the verdict): the
    algebraic ones are min(a, k1, k2), k1², a²k2 against their thresholds; the Lyapunov conditions are of kind
    "lyapunov", the region of attraction is gating only with a required error ("info" without), in px."""
    g = PAPER
    c = {x.name: x for x in failed.conditions}
    assert c["positivity"].value == min(g.a, g.k1, g.k2) and c["positivity"].threshold == 0.0
    assert c["integral_gain_bound"].value == g.k1 * g.k1
    assert c["integral_gain_bound"].threshold == g.a * g.k2 * g.k3
    assert c["velocity_gain_bound"].value == g.a * g.a * g.k2 and c["velocity_gain_bound"].threshold == g.k1
    assert c["V_positive_definite"].kind == c["Vdot_negative_definite"].kind == "lyapunov"
    roa = c["region_of_attraction"]
    assert roa.kind == "lyapunov" and roa.gating and roa.units == "px" and roa.threshold == 2.5
    assert "handedness F equals" in c["handedness"].description
    free = certify(PAPER, GravityMass(M0), POINT, CAM, EST, frame_period_s=4e-3, search_a=False)
    r = free.condition("region_of_attraction")
    assert r.kind == "info" and not r.gating and r.passed and r.threshold == 0.0
    d = c["sampled_data_stable"].details                      # the worst point, in metres and in pixels
    assert d.worst_point_m == tuple(POINT[0]) and all(type(v) is float for v in d.worst_point_m)
    np.testing.assert_allclose(d.worst_point_px, CAM.to_image(POINT[0]), rtol=0, atol=1e-12)


def test_certify_without_a_schedule_or_frame_period_names_what_to_give():
    with pytest.raises(Exception) as ei:
        certify(PAPER, ConstMass(M0), POINT, CAM, EST)
    assert str(ei.value).startswith("frame_period_s = None is not allowed without a schedule")
