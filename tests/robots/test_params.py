"""Parameter sets: seed values in SI, derived constants, refusal of bad input."""

from __future__ import annotations

import math

import pytest

from robots.params import FiveBarParams, ThreeRRRParams
from vsbase.errors import ParameterError
from vsbase.params import from_mapping


def test_five_bar_defaults_are_seed_tables_in_si():
    p = FiveBarParams()
    assert (p.L1_m, p.L2_m, p.L3_m, p.L4_m, p.L5_m) == (0.2, 0.15, 0.3, 0.3, 0.15)
    assert p.I3_kgm2 == pytest.approx(1589.29e-6, rel=1e-12)
    assert p.r4_cg_m == pytest.approx(0.12284)
    assert p.tau_max_Nm == 1.7
    # 500 ppr x4 quadrature x66 gear = 132000 counts per joint turn
    assert p.encoder_counts_per_rev == 132000
    assert p.encoder_resolution_rad == pytest.approx(2 * math.pi / 132000, rel=1e-12)


def test_three_rrr_defaults_and_reflected_rotor_inertia():
    p = ThreeRRRParams()
    assert p.rotor_inertia_joint_kgm2 == pytest.approx(1e-5 * 3.6 ** 2, rel=1e-12)   # 1.296e-4 kg m²
    assert p.encoder_resolution_rad == pytest.approx(2 * math.pi / 4096)
    B = p.bases_W_m
    for i in range(3):   # equilateral triangle, circumradius 0.18 m
        assert math.hypot(*B[i]) == pytest.approx(0.18, abs=1e-15)
        j = (i + 1) % 3
        assert math.dist(B[i], B[j]) == pytest.approx(0.18 * math.sqrt(3), rel=1e-12)
    l, b, g = p.arm_constants
    assert b == pytest.approx(0.08 * 0.15 * 0.075)
    assert g == pytest.approx(0.08 * 0.075 ** 2 + 0.08 * 0.15 ** 2 / 12)


@pytest.mark.parametrize("cls, field, value", [
    (FiveBarParams, "L3_m", 0.0), (FiveBarParams, "L2_m", -0.1), (FiveBarParams, "m4_kg", 0.0),
    (FiveBarParams, "I2_kgm2", -1e-6), (FiveBarParams, "tau_max_Nm", 0.0),
    (ThreeRRRParams, "L_m", -0.15), (ThreeRRRParams, "m_distal_kg", 0.0),
    (ThreeRRRParams, "base_circumradius_m", 0.0), (ThreeRRRParams, "belt_ratio", float("nan")),
])
def test_non_positive_values_are_refused_naming_the_field(cls, field, value):
    with pytest.raises(ParameterError, match=field):
        cls(**{field: value})


def test_five_bar_geometry_that_cannot_close_is_refused():
    # couplers of 0.1 m cannot bridge crank tips at least 1.0 - 0.15 - 0.15 = 0.7 m apart
    with pytest.raises(ParameterError, match="cannot close"):
        FiveBarParams(L1_m=1.0, L3_m=0.1, L4_m=0.1)


def test_three_rrr_geometry_that_cannot_close_is_refused():
    with pytest.raises(ParameterError, match="cannot close"):
        ThreeRRRParams(base_circumradius_m=0.31)


def test_branch_choices_must_be_signs():
    with pytest.raises(ParameterError, match="working_mode"):
        FiveBarParams(working_mode=(1, 0))
    with pytest.raises(ParameterError, match="assembly_mode"):
        FiveBarParams(assembly_mode=2)
    with pytest.raises(ParameterError, match="branches"):
        ThreeRRRParams(branches=(1, 1))


def test_from_toml_mapping_overrides_and_rejects_unknown_keys():
    p = from_mapping(ThreeRRRParams, {"L_m": 0.16, "branches": [1, -1, 1]})
    assert p.L_m == 0.16 and p.branches == (1, -1, 1)
    with pytest.raises(ParameterError, match="did you mean 'L_m'"):
        from_mapping(ThreeRRRParams, {"L_mm": 0.16})


def test_gravity_is_a_magnitude_and_says_so():
    with pytest.raises(ParameterError, match=r"gravity_m_s2 = -9.8 .* magnitude .* along −y"):
        FiveBarParams(gravity_m_s2=-9.8)
