"""The pymunk plants against the analytic models integrated by scipy (DOP853, rtol 1e-10), at the settings used.

Tolerances (issue 13): the five-bar's free swing within 5e-5 rad over 2 s, the
gravity-compensated closed loop within 2e-4 rad over 1 s, the 3-RRR within 1e-3 mm
over 2 s, and every loop gap far inside the runner's ``max_loop_gap_m`` = 1 mm.
The scenarios are :mod:`robots.plant_accuracy`'s; the measured values at the
default 1/3 ms substep are in the comments.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import robots
from robots import plant_accuracy as pa
from robots.params import FiveBarParams
from robots.pymunk_common import PlantOptions
from robots.reference import simulate_five_bar

H = PlantOptions().max_substep_s


def test_the_default_substep_is_a_third_of_the_control_period():
    plant = robots.five_bar().plant()
    assert plant.physics_dt_s == 1e-4 and H == pytest.approx(1e-3 / 3)
    assert plant.substeps_for(10) == (3, pytest.approx(1e-3 / 3))      # one control period
    assert plant.substeps_for(1) == (1, pytest.approx(1e-4))           # one event tick
    assert plant.substeps_for(4) == (2, pytest.approx(2e-4))
    assert plant.substeps_for(100) == (30, pytest.approx(1e-3 / 3))
    plant.step([0.0, 0.0], 10)
    plant.step([0.0, 0.0], 4)
    assert plant.substeps_taken == 5 and plant.t_s == pytest.approx(1.4e-3)


def test_free_swing_within_5e_5_rad():
    a = pa.free_swing(H)
    assert a.error < 5e-5          # measured 4.1e-5 rad (0.5 ms substeps: 9.4e-5, too much)
    assert a.gap_m < 1e-6          # measured 1.6e-7 m
    assert a.substeps_per_ms == pytest.approx(3.0)


def test_gravity_compensated_closed_loop_within_2e_4_rad():
    a = pa.closed_loop(H)
    assert a.error < 2e-4          # measured 3.2e-7 rad (2.15e-3 rad reported with pymunk's raw positions)
    assert a.gap_m < 1e-6


def test_three_rrr_within_1e_3_mm():
    a = pa.three_rrr(H)
    assert a.error < 1e-6          # 1e-3 mm; measured 1.6e-6 mm
    assert a.gap_m < 1e-6


def test_the_readout_is_second_order_in_the_substep():
    # halving the substep divides the error by ≈ 4 (a half-substep lag would only halve it)
    e1, e2 = pa.free_swing(2e-4).error, pa.free_swing(1e-4).error
    assert 3.5 < e1 / e2 < 4.5


def test_a_substep_that_changes_from_call_to_call():
    # the runner's event intervals are irregular: 1, 3, 4, 7 ... ticks. The synchronised state
    # (drift −h/2, substeps, drift +h/2) keeps the leapfrog consistent at every change of h, but
    # Chipmunk's warm start (the last impulses scaled by the ratio of the substeps) leaves the 20
    # solver iterations less converged after a large change: measured 1.1e-4 rad here against
    # 4.1e-5 rad with the same substeps at regular intervals (3e-4 rad alternating 1 and 99 ticks)
    fb = robots.five_bar(FiveBarParams(assembly_mode=-1))
    q0 = np.array(pa.SWING_Q0)
    _, q_ref, _ = simulate_five_bar(fb, q0, (0.0, 0.0), np.zeros((200, 2)), 0.01)
    plant = fb.plant()
    plant.reset(q0)
    split = [1, 3, 4, 2, 7, 10, 5, 1, 17, 50]   # 100 ticks = 10 ms
    err = 0.0
    for k in range(200):
        for n in split:
            plant.step([0.0, 0.0], n)
        err = max(err, float(np.max(np.abs(plant.q - q_ref[k + 1]))))
    assert err < 2e-4


def test_a_reset_with_velocity_starts_synchronised():
    # from a moving start the first drift must not shift the state: compare after one tick
    fb = robots.five_bar(FiveBarParams(assembly_mode=-1))
    q0, w0 = np.array(pa.SWING_Q0), np.array([0.8, -0.5])
    plant = fb.plant()
    plant.reset(q0, w0)
    plant.step([0.0, 0.0], 1)
    _, q_ref, w_ref = simulate_five_bar(fb, q0, w0, np.zeros((1, 2)), 1e-4)
    # one 0.1 ms leapfrog step: local error O(h³) ≈ 1e-12 rad; a half-step lag would be 4e-5 rad
    np.testing.assert_allclose(plant.q, q_ref[-1], atol=1e-10)
    # the rates: 1.1e-5 rad/s (the first solve has no warm start); a lag would not show here
    np.testing.assert_allclose(plant.qd, w_ref[-1], atol=5e-5)


def test_friction_and_disturbance_against_the_model_in_a_swing():
    # viscous + Coulomb joint friction and a force at P, 2 s of free swing in the hanging mode
    fb = robots.five_bar(FiveBarParams(assembly_mode=-1, viscous_Nms=0.01, coulomb_Nm=0.02))
    q0 = np.array(pa.SWING_Q0)
    f = (0.1, -0.2)
    _, q_ref, _ = simulate_five_bar(fb, q0, (0.0, 0.0), np.zeros((200, 2)), 0.01, f_WE=f)
    plant = fb.plant(disturbance_N=f)
    plant.reset(q0)
    err = 0.0
    for k in range(200):
        plant.step([0.0, 0.0], 100)
        err = max(err, float(np.max(np.abs(plant.q - q_ref[k + 1]))))
    assert np.ptp(q_ref[:, 0]) > 0.3
    # measured 7.9e-5 rad; the Coulomb term (tanh with ω_s = 0.01 rad/s) is stiff near the stops
    assert err < 2e-4


def test_energy_of_the_synchronised_state_is_conserved():
    fb = robots.five_bar(FiveBarParams(assembly_mode=-1))
    plant = fb.plant()
    plant.reset(pa.SWING_Q0, (0.3, -0.2))
    E0 = fb.energy(plant.q, plant.qd)
    assert plant.energy() == pytest.approx(E0, abs=1e-12)   # the plant's own sum over its bodies
    worst = 0.0
    for _ in range(100):
        plant.step([0.0, 0.0], 200)
        worst = max(worst, abs(fb.energy(plant.q, plant.qd) - E0))
    assert worst < 1e-5 and math.isfinite(worst)   # measured ≈ 1e-6 J of a ≈ 0.08 J swing


def test_the_command_line_has_help_and_refuses_a_bad_size(capsys):
    with pytest.raises(SystemExit) as ex:
        pa.main(["--help"])
    assert ex.value.code == 0 and "substep sizes [ms]" in capsys.readouterr().out
    for bad in ("-1", "nan", "fast"):
        with pytest.raises(SystemExit) as ex:
            pa.main([bad])
        assert ex.value.code == 2 and f"{bad!r} is not allowed" in capsys.readouterr().err
