"""The square-reference experiments end to end in short runs, checked against physics."""

import csv
import json

import numpy as np
import pytest


def test_square_converges_before_each_switch(run_exp):
    # 4 s: switches of v at 1.25 and 3.75 s and of u at 2.5 s; the v step at 1.25 s is a complete
    # segment (rise, overshoot, settling). Rendered, tracked, 1 frame of latency.
    o = run_exp("square", ["duration_s=4"])
    s = o.summary
    assert o.exit_code == 0 and s["status"] == "ok" and s["certified"] is True
    assert s["max_error_before_switch_px"] < 0.5  # the criterion
    assert s["invalid_frames"] == 0 and s["frames"] == 2001
    assert 0.0 < s["rise_time_s"] < 0.5  # the prefilter alone gives ln(9)/20 = 0.11 s
    # well inside the 3-RRR's 1 N·m limit, never clipped (the runner clips at the limit itself)
    assert s["saturated_fraction"] == 0.0 and max(s["max_abs_torque_Nm"]) < 0.95
    files = {p.name for p in o.out_dir.iterdir()}
    assert {"config.toml", "summary.json", "log.csv", "events.csv", "features.png", "image_error.png",
            "image_trajectory.png", "torques.png"} <= files
    with (o.out_dir / "log.csv").open() as fh:
        header = next(csv.reader(fh))
    for col in ("t_s", "q1", "q2", "q3", "qd1", "qd3", "tau1", "tau3", "x_m", "y_m", "u_px", "v_px",
                "u_ref_px", "v_ref_px", "valid"):
        assert col in header
    back = json.loads((o.out_dir / "summary.json").read_text())
    for key in ("experiment", "robot", "controller", "certificate", "duration_s", "wall_s", "realtime_factor",
                "rise_time_s", "overshoot_pct", "settling_time_s", "steady_state_error_px", "max_abs_torque_Nm",
                "saturated_fraction", "frames", "invalid_frames"):
        assert key in back
    assert back["certificate"]["certified"] is True


def test_no_plots_leaves_out_the_figures_only(tmp_path):
    from vservo import cli
    out = tmp_path / "np"
    assert cli.main(["run", "square", "--quiet", "--no-plots", "--set", "duration_s=0.3", "--out", str(out)]) == 0
    files = {p.name for p in out.iterdir()}
    assert files == {"config.toml", "summary.json", "log.csv", "events.csv"}
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "ok" and s["files"] == [] and len(s["max_abs_torque_Nm"]) == 3   # metrics still in


def test_measured_feature_matches_planar_projection_of_true_position(run_exp):
    # the tracker's centroid against the camera model applied to the plant's true position, at the
    # frames' capture times: sub-pixel (blur over a 1 ms exposure and the 2 ms latency are accounted)
    o = run_exp("square", ["duration_s=1.0", "camera.exposure_s=0"])
    log = o.result.log
    planar = o.summary["camera_planar"]
    from vsbase.planar import PlanarCamera
    cam = PlanarCamera(h_px_per_m=planar["h_px_per_m"], theta_rad=np.radians(planar["theta_deg"]),
                       handedness=planar["handedness"], c_px=tuple(planar["c_px"]))
    t, ft = log["t_s"], log["frame_t_s"]
    ok = np.isfinite(ft)
    idx = np.searchsorted(t, ft[ok] - 1e-9)  # row of the capture time
    true_px = cam.to_image(np.stack([log["x_m"][idx], log["y_m"][idx]], axis=1))
    meas = np.stack([log["u_px"][ok], log["v_px"][ok]], axis=1)
    err = np.linalg.norm(meas - true_px, axis=1)
    assert np.sqrt(np.mean(err ** 2)) < 0.05 and err.max() < 0.15  # the tracker's own accuracy


def test_integral_lowers_steady_state_error_under_disturbance(run_exp):
    # a constant 0.58 N disturbance; k3 = 1e-6 (k1/k3 = 3.9 s, the paper's gives 67 s)
    base = ["duration_s=3", "camera.render=false", "robot.disturbance=true"]
    p = run_exp("square", base + ["controller.integral=false"], sub="p").summary
    pi = run_exp("square", base + ["controller.k3=1e-6"], sub="pi").summary
    assert p["certified"] and pi["certified"]
    assert p["steady_state_error_px"] > 2.0  # the disturbance is felt
    assert pi["steady_state_error_px"] < 0.85 * p["steady_state_error_px"]


def test_fivebar_gravity_compensation_removes_gravity_offset(run_exp):
    with_g = run_exp("square-fivebar", ["duration_s=2.6", "camera.render=false"], sub="g").summary
    # (the sag is about 19 mm: past the default 18 mm safety region, so this run gets a 30 mm one)
    without = run_exp("square-fivebar", ["duration_s=2.6", "camera.render=false", "safety.radius_m=0.03",
                                         "controller.gravity_compensation=false", "controller.integral=false"],
                      sub="n").summary
    assert with_g["robot"] == "five_bar" and with_g["certified"]
    assert with_g["max_error_before_switch_px"] < 0.5
    # without compensation, 3.05 N of task-space gravity against the image stiffness k1·a² = 0.0869 N/px
    # leaves |Y| ≈ 35 px, split by the 30° camera rotation into ≈ 17.5 and 30.3 px (mean ≈ 24 px)
    assert 18.0 < without["steady_state_error_px"] < 30.0


def test_certificate_agrees_with_the_runner(run_exp):
    # the sampled-data check refuses 100 frames/s with 2 frames of latency at h = 1800 px/m
    # (it needs about 333 frames/s); run anyway, the loop diverges; the default converges
    bad = run_exp("square", ["duration_s=2", "camera.render=false", "camera.fps=100",
                             "camera.latency_frames=2"], uncertified=True, sub="bad")
    cert = bad.summary["certificate"]
    assert cert["certified"] is False and cert["conditions"]["sampled_data_stable"]["pass"] is False
    assert bad.summary["uncertified_run"] is True
    log = bad.result.log
    err = np.hypot(log["u_ref_px"] - log["u_px"], log["v_ref_px"] - log["v_px"])
    assert bad.exit_code == 4 or np.nanmax(err[-200:]) > 20.0  # diverged: fault, or error grown large
    good = run_exp("square", ["duration_s=1.3", "camera.render=false"], sub="good")
    assert good.summary["certified"] is True and good.summary["max_error_before_switch_px"] < 0.5


def test_refused_configuration_writes_no_log(run_exp):
    o = run_exp("square", ["duration_s=1", "camera.fps=100", "camera.latency_frames=2"], sub="ref")
    assert o.exit_code == 3 and o.summary["status"] == "refused"
    assert not (o.out_dir / "log.csv").exists()
    assert (o.out_dir / "config.toml").exists()


def test_handedness_mismatch_is_refused_with_its_reason_on_disk(run_exp):
    o = run_exp("square", ["duration_s=0.5", "camera.handedness_error=true"], uncertified=True)
    assert o.exit_code == 3  # refused even with --uncertified: a mirrored R̂ always diverges
    s = json.loads((o.out_dir / "summary.json").read_text())
    assert s["status"] == "refused" and "camera.handedness_error" in s["error"]
    assert s["certificate"]["conditions"]["handedness"]["pass"] is False
    assert not (o.out_dir / "log.csv").exists()


def test_robot_parameters_are_configurable_and_reach_the_certificate(run_exp):
    # heavier distal links (0.2 kg instead of 0.08) raise λM(M) past what h = 1800 px/m certifies
    heavy = run_exp("square", ["duration_s=0.2", "model.m_distal_kg=0.2"], sub="heavy")
    assert heavy.exit_code == 3
    info = heavy.summary["certificate"]["info"]
    assert "m_distal_kg = 0.2" in (heavy.out_dir / "config.toml").read_text()
    base = run_exp("square", ["duration_s=0.2"], sub="base").summary["certificate"]["info"]
    assert info["lambda_max_M_kg"] > 1.5 * base["lambda_max_M_kg"]
    assert info["h_min_lyapunov_px_per_m"] > 1800.0 > base["h_min_lyapunov_px_per_m"]


@pytest.mark.parametrize("rotation_deg", [0.0, 30.0, 45.0])
def test_region_of_attraction_cap_is_measured_in_image_pixels(rotation_deg):
    # the region is the image square ±(16 + 2) px around the centre, whatever the camera's rotation
    from vservo import experiment
    exp = experiment.get("square")
    cert = exp.certificate(exp.resolve_config(None, [f"camera.rotation_deg={rotation_deg}"]))
    assert cert.info["region_halfwidth_px"] == pytest.approx(18.0, abs=1e-9)
