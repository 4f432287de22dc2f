"""The CTC circle of seed 000, end to end."""

import numpy as np

import robots


def test_circle_tracks_within_actuator_limit_and_gravity_envelope(run_exp):
    o = run_exp("circle", ["duration_s=4"])
    s = o.summary
    assert o.exit_code == 0 and s["controller"] == "ctc" and s["robot"] == "five_bar"
    assert len(s["max_joint_error_rad"]) == 2
    # inside the 1.7 N·m continuous limit and never clipped (the runner clips at the limit itself)
    assert s["saturated_fraction"] == 0.0 and max(s["max_abs_torque_Nm"]) < 0.5
    # matching start: errors stay at the encoder-quantisation level (one count = 4.8e-5 rad), far below
    # the seed's simulated 0.014 rad
    assert max(s["max_joint_error_rad"]) < 2e-3
    assert s["max_path_error_m"] < 5e-4
    assert s["paper"]["max_joint_error_rad"] == 0.014
    # a 4 s circle is slow: torques stay within ±0.05 N·m of the gravity torque g(q) (the inertial part
    # M·α ≈ 0.01 kg·m² × 0.8 rad/s² ≈ 0.008 N·m)
    log = o.result.log
    fb = robots.five_bar()
    q = np.stack([log["q1"], log["q2"]], axis=1)
    tau = np.stack([log["tau1"], log["tau2"]], axis=1)
    g = np.array([fb.gravity(qi) for qi in q])
    assert np.max(np.abs(tau - g)) < 0.05
    assert {"path.png", "joint_errors.png", "velocity_errors.png", "torques.png"} <= set(s["files"])
    for col in ("q1_ref", "q2_ref", "qd1_ref", "qd2_ref"):
        assert col in log


def test_circle_from_rest_with_experimental_gains_is_resolved(run_exp):
    o = run_exp("circle", ["duration_s=0.5", "start=rest"])
    text = (o.out_dir / "config.toml").read_text()
    assert "kp = 100.0" in text and "kv = 500.0" in text and "ki = 10.0" in text
    assert "friction = true" in text
    assert o.exit_code == 0


def test_gain_reading_swaps_the_printed_gains_only(run_exp):
    from experiments.circle import CircleConfig, CircleExperiment
    from vsbase.params import override
    exp = CircleExperiment()
    c = exp.finalize(override(CircleConfig(), {"start": "rest", "controller.gain_reading": "swapped"}))
    assert (c.controller.kp, c.controller.kv, c.controller.ki) == (500.0, 100.0, 10.0)
    c = exp.finalize(override(CircleConfig(), {"start": "rest"}))
    assert (c.controller.kp, c.controller.kv) == (100.0, 500.0)
    # gains given explicitly are taken as given
    c = exp.finalize(override(CircleConfig(), {"start": "rest", "controller.gain_reading": "swapped",
                                               "controller.kp": "50"}))
    assert (c.controller.kp, c.controller.kv) == (50.0, 100.0)


def test_friction_is_configured_in_one_place(run_exp):
    import pytest

    from experiments.circle import CircleConfig, CircleExperiment
    from vsbase.errors import ParameterError
    from vsbase.params import override
    o = run_exp("circle", ["duration_s=0.01", "start=rest", "robot.viscous_Nms=0.03"])
    text = (o.out_dir / "config.toml").read_text()
    # one value in the resolved file; [model] only notes the unset key as a comment
    lines = [ln for ln in text.splitlines() if "viscous_Nms" in ln and not ln.startswith("#")]
    assert lines == ["viscous_Nms = 0.03"]
    setup = CircleExperiment().build(override(CircleConfig(), {"start": "rest", "robot.viscous_Nms": "0.03"}))
    p = setup.plant.params
    assert (p.viscous_Nms, p.coulomb_Nm, p.coulomb_velocity_scale_rad_s) == (0.03, 0.02, 0.01)
    assert CircleExperiment().build(CircleConfig()).plant.params.viscous_Nms == 0.0   # trajectory start: off
    for key in ("model.viscous_Nms", "model.coulomb_Nm", "model.coulomb_velocity_scale_rad_s"):
        with pytest.raises(ParameterError, match=rf"{key} = 0.1 is not allowed: .* robot\.{key[6:]}"):
            override(CircleConfig(), {key: "0.1"})
