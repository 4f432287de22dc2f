"""pymunk plants against the analytic models (same held torques), protocol, options."""

from __future__ import annotations

import math

import numpy as np
import pytest

import robots
from robots.params import FiveBarParams
from robots.reference import simulate_five_bar, simulate_three_rrr
from vsbase.errors import ParameterError
from vservo.contracts import Plant

HOLD_S = 0.01     # torque hold of the comparisons: 100 ticks of 1e-4 s, 30 substeps of 1/3 ms
GAP_MAX_M = 1e-5  # loop-closure gap limit: 0.01 mm (issue 3)


@pytest.fixture(scope="module")
def fb_plant(fb):
    return fb.plant()


@pytest.fixture(scope="module")
def rrr_plant(rrr):
    return rrr.plant()


def _run(plant, taus, per_hold):
    """Step the plant through the held torques; return positions and the largest gap."""
    qs, ps, gap = [plant.q], [plant.p_WE], 0.0
    for tau in taus:
        plant.step(tau, per_hold)
        qs.append(plant.q)
        ps.append(plant.p_WE)
        gap = max(gap, plant.loop_gap_m())
    return np.array(qs), np.array(ps), gap


def test_plants_satisfy_the_protocol(fb_plant, rrr_plant):
    for plant, n in ((fb_plant, 2), (rrr_plant, 3)):
        assert isinstance(plant, Plant)
        assert plant.n_active == n and plant.physics_dt_s == 1e-4
        assert plant.tau_max_Nm.shape == (n,) and plant.encoder_resolution_rad.shape == (n,)
        plant.reset()
        assert plant.t_s == 0.0 and plant.q.shape == (n,) and plant.qd.shape == (n,)
        assert plant.p_WE.shape == (2,) and plant.loop_gap_m() < 1e-15
        plant.step(np.zeros(n), 10)
        assert plant.t_s == pytest.approx(1e-3)
    np.testing.assert_allclose(fb_plant.tau_max_Nm, 1.7)
    np.testing.assert_allclose(fb_plant.encoder_resolution_rad, 2 * math.pi / 132000)
    np.testing.assert_allclose(rrr_plant.encoder_resolution_rad, 2 * math.pi / 4096)


def test_gravity_torque_holds_the_five_bar_still(fb):
    plant = fb.plant()
    for p in ((0.0775, 0.35), (0.02, 0.3), (0.15, 0.4)):
        q0 = fb.ik(p)
        plant.reset(q0)
        plant.step(fb.gravity(q0), 10000)         # 1 s
        # the working mode is an unstable equilibrium (growth ≈ 7.5/s, ×1800 in 1 s), so
        # round-off grows to ~1e-9 rad; 1e-6 rad is still 1e4 below what a 0.1 % torque error gives
        assert np.max(np.abs(plant.q - q0)) < 1e-6
        np.testing.assert_allclose(plant.p_WE, p, atol=1e-6)
    plant.reset(q0)
    plant.step(1.001 * fb.gravity(q0), 10000)
    assert np.max(np.abs(plant.q - q0)) > 1e-2


def test_five_bar_hanging_swing_matches_the_analytic_model(fb_hanging):
    plant = fb_hanging.plant()
    q0 = np.array([-1.2, -1.9])
    t = np.arange(200) * HOLD_S                  # 2 s
    taus = np.column_stack([0.02 * np.sin(2 * np.pi * 0.8 * t), -0.015 * np.cos(2 * np.pi * 1.3 * t)])
    _, q_ref, _ = simulate_five_bar(fb_hanging, q0, (0.3, -0.2), taus, HOLD_S)
    plant.reset(q0, (0.3, -0.2))
    q, _, gap = _run(plant, taus, 100)
    assert np.ptp(q_ref[:, 0]) > 0.5             # a real swing
    # issue 3 asked ≤ 1e-3 rad over 2 s; with the synchronised readout and 1/3 ms substeps it is
    # 4.0e-5 rad (it was 3e-4 rad with pymunk's raw positions, half a substep behind)
    assert np.max(np.abs(q - q_ref)) < 1e-4
    assert gap < GAP_MAX_M
    # zero torque, from rest at q0: the swing's own energy scale is max(E) − min(V) ≈ 0.08 J (E0 ≈ −1.06 J
    # is measured from the arbitrary datum y = 0). The plant drifts by 1.3e-6 J at most over the 2 s (5.2e-5 J
    # with pymunk's raw positions); 1e-5 J is 0.01 % of the swing, checked at every 20 ms
    plant.reset(q0, (0.3, -0.2))
    E0 = plant.energy()
    drift = []
    for _ in range(100):
        _run(plant, np.zeros((1, 2)), 200)
        drift.append(plant.energy() - E0)
    assert np.max(np.abs(drift)) < 1e-5


def test_five_bar_working_mode_short_horizon_matches(fb):
    # the working mode diverges exponentially without feedback: compare over 0.3 s only
    plant = fb.plant()
    q0 = fb.home()
    taus = fb.gravity(q0) + np.array([0.02, -0.01]) * np.ones((30, 2))
    _, q_ref, _ = simulate_five_bar(fb, q0, (0.0, 0.0), taus, HOLD_S)
    plant.reset(q0)
    q, _, gap = _run(plant, taus, 100)
    assert np.ptp(q_ref[:, 0]) > 0.05
    # measured 4.4e-7 rad
    assert np.max(np.abs(q - q_ref)) < 5e-6 and gap < GAP_MAX_M


def test_three_rrr_matches_the_analytic_model(rrr, rrr_plant):
    x0, v0 = np.array([0.01, -0.005]), np.array([0.002, -0.001])
    q0, a0 = rrr.ik_arms(x0)
    S0 = rrr.S(q0, a0)
    t = np.arange(200) * HOLD_S                  # 2 s
    F = np.column_stack([0.05 * np.cos(2 * np.pi * t), -0.04 * np.cos(2 * np.pi * 0.7 * t)])
    taus = F @ (S0 @ np.linalg.inv(S0.T @ S0)).T  # minimum-norm torques of a ±0.05 N force
    _, x_ref, _ = simulate_three_rrr(rrr, x0, v0, taus, HOLD_S)
    rrr_plant.reset(q0, S0 @ v0)
    np.testing.assert_allclose(rrr_plant.v_WE, v0, atol=1e-12)
    _, p, gap = _run(rrr_plant, taus, 100)
    assert np.ptp(x_ref[:, 0]) > 0.01            # it moves over a centimetre
    # issue 13: ≤ 1e-3 mm over 2 s; measured 1.6e-6 mm (0.002 mm with the raw positions)
    assert np.max(np.linalg.norm(p - x_ref, axis=1)) < 1e-6
    assert gap < GAP_MAX_M
    np.testing.assert_allclose(rrr_plant.q_passive, rrr.ik_arms(rrr_plant.p_WE)[1], atol=1e-6)


def test_disturbance_and_friction_match_the_model():
    # a constant force at X and joint friction, same in both simulations
    rrr = robots.three_rrr(robots.ThreeRRRParams(viscous_Nms=0.002, coulomb_Nm=0.001))
    plant = rrr.plant(disturbance_N=(0.02, 0.0))
    plant.set_disturbance((0.02, -0.01))
    np.testing.assert_allclose(plant.disturbance_N, (0.02, -0.01))
    x0 = np.zeros(2)
    taus = np.zeros((50, 3))
    _, x_ref, _ = simulate_three_rrr(rrr, x0, (0.0, 0.0), taus, HOLD_S, f_WE=(0.02, -0.01))
    plant.reset()
    _, p, gap = _run(plant, taus, 100)
    assert np.linalg.norm(x_ref[-1]) > 5e-3
    # measured 1.6e-8 m: friction at the mid-substep rate, the force's lever arm where Chipmunk applies it
    assert np.max(np.linalg.norm(p - x_ref, axis=1)) < 2e-7 and gap < GAP_MAX_M
    fb = robots.five_bar(FiveBarParams(assembly_mode=-1, viscous_Nms=0.01, coulomb_Nm=0.005))
    plant = fb.plant(disturbance_N=(0.1, -0.2))
    q0 = np.array([-1.2, -1.9])
    _, q_ref, _ = simulate_five_bar(fb, q0, (0.0, 0.0), np.zeros((50, 2)), HOLD_S, f_WE=(0.1, -0.2))
    plant.reset(q0)
    q, _, gap = _run(plant, np.zeros((50, 2)), 100)
    assert np.ptp(q_ref[:, 0]) > 0.5
    # measured 2.4e-5 rad (3.6e-4 rad with the friction taken at the substep's start rate)
    assert np.max(np.abs(q - q_ref)) < 1e-4 and gap < GAP_MAX_M


def test_reset_and_readouts(fb, rrr):
    plant = rrr.plant()
    q, a = rrr.ik_arms((0.02, 0.03))
    plant.reset(q)
    np.testing.assert_allclose(plant.q, q, atol=1e-15)
    np.testing.assert_allclose(plant.q_passive, a, atol=1e-12)
    np.testing.assert_allclose(plant.p_WE, (0.02, 0.03), atol=1e-15)
    res = 2 * math.pi / 4096
    enc = plant.read_encoders()
    assert np.all(np.abs(enc - q) <= res / 2 + 1e-15) and np.allclose(enc / res, np.round(enc / res))
    assert np.all(np.abs(plant.read_passive_encoders() - a) <= res / 2 + 1e-15)
    assert plant.link_segments().shape == (6, 2, 2)
    with pytest.raises(ParameterError, match="not loop-consistent"):
        plant.reset(q + np.array([0.0, 0.0, 1e-3]))
    with pytest.raises(ParameterError, match="not loop-consistent"):
        plant.reset(q, qd=(1.0, 0.0, 0.0))
    fplant = fb.plant()
    segs = fplant.link_segments()
    assert segs.shape == (4, 2, 2)
    np.testing.assert_allclose(segs[1, 1], fb.fk(fb.home()), atol=1e-15)   # coupler 3 ends at P
    np.testing.assert_allclose(fplant.passive_angles, fb.passive_angles(fb.home()), atol=1e-15)
    with pytest.raises(ParameterError):
        fplant.step([0.0, 0.0, 0.0])
    with pytest.raises(ParameterError):
        fb.plant(physics_dt_s=-1.0)


def test_torque_saturation(fb):
    plant = fb.plant()
    q0 = fb.home()
    plant.reset(q0)
    plant.step(np.array([100.0, -100.0]), 10)
    clipped = fb.plant()
    clipped.reset(q0)
    clipped.step(np.array([1.7, -1.7]), 10)
    np.testing.assert_array_equal(plant.q, clipped.q)
