"""The certificate's text: a failed condition reads as what was found against what is needed."""

import math

import numpy as np

from tests.vservo.test_certificate import ConstMass  # the constant-mass model the certificate tests use
from vsbase.planar import PlanarCamera
from vservo.certificate import certify
from vservo.certificate_lyapunov import RegionOfAttraction
from vservo.certificate_report import _excursion, fmt_rho
from vservo.ibvs import IBVSPIDGains


def grid(half=0.01, n=3):
    return np.array([[x, y] for x in np.linspace(-half, half, n) for y in np.linspace(-half, half, n)])


def _line(text: str, name: str) -> str:
    return next(line for line in text.splitlines() if f"] {name} " in line)


def test_rho_shows_its_distance_from_one():
    assert fmt_rho(1.038807) == "1.0388"
    assert fmt_rho(0.99997) == "0.999970"
    assert fmt_rho(0.989185) == "0.9892"


def test_a_failed_sampled_check_reads_as_found_against_needed():
    c = certify(IBVSPIDGains(), ConstMass(np.diag([0.21, 0.25])), grid(), PlanarCamera(1800.0),
                frame_period_s=20e-3, search_a=False)
    assert not c.condition("sampled_data_stable").passed
    text = str(c)
    rho = c.condition("sampled_data_stable").value
    assert _line(text, "sampled_data_stable").split("sampled_data_stable")[1].strip() == \
        f"ρ = {fmt_rho(rho)} ≥ 1 (need < 1)"
    assert "τ = ∞" not in text and "slowest mode unstable" in text


def test_a_failed_lyapunov_condition_reads_as_found_against_needed():
    c = certify(IBVSPIDGains(), ConstMass(np.diag([0.21, 0.25])), grid(0.016), PlanarCamera(1000.0),
                frame_period_s=1e-3, search_a=False)
    cond = c.condition("Vdot_negative_definite")
    assert not cond.passed
    line = _line(str(c), "Vdot_negative_definite")
    assert "≤ 0 (need > 0; unit-diagonal form)" in line and "> 0 (unit" not in line
    passed = certify(IBVSPIDGains(), ConstMass(np.diag([0.21, 0.25])), grid(), PlanarCamera(1800.0),
                     frame_period_s=1e-3, search_a=False)
    assert _line(str(passed), "sampled_data_stable").endswith("< 1") and "(need" not in str(passed)


def test_the_excursion_line_says_whether_the_region_cap_binds():
    # capped: the level was lowered to keep the excursion within the half-width; the uncapped error is larger
    capped = _excursion(RegionOfAttraction(1.0, 17.7, 1103.0, 18.0), 18.0)
    assert "capped at the region's half-width 18.0 px" in capped[0] and "1103 px" in capped[1]
    # not capped: the excursion bound (larger than the initial error at rest) is within the half-width
    free = _excursion(RegionOfAttraction(1.0, 2.21, 2.21, 3.93), 18.0)
    assert free == ["image excursion inside the level set ≤ 3.93 px (< the region's half-width 18.0 px: "
                    "the cap does not bind)"]
    assert "unbounded" in " ".join(_excursion(RegionOfAttraction(math.inf, 17.7, math.inf, 18.0), 18.0))


def test_every_failed_comparison_reads_as_found_against_needed():
    from vservo.certificate_report import _value_text
    from vservo.certificate_types import Condition

    bad = Condition("integral_gain_bound", "algebraic", 1e-14, 8.303e-14, ">", False, "N²·s⁴/px²", "")
    assert _value_text(bad) == "1e−14 N²·s⁴/px² ≤ 8.303e−14 N²·s⁴/px² (need > 8.303e−14 N²·s⁴/px²)"
    roa = Condition("region_of_attraction", "lyapunov", 3.0, 5.0, ">=", False, "px", "")
    assert _value_text(roa) == "initial error up to 3 px < 5 px (need ≥ 5 px)"
    never = Condition("continuous_loop_stable", "exact", 1800.0, math.inf, ">", False, "px/m", "", gating=False)
    assert _value_text(never).startswith("unstable for every h") and "∞" not in _value_text(never)
