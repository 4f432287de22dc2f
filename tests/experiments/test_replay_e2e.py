"""`vservo replay` of a run's own recording reproduces the features the controller saw."""

import csv
import json

import numpy as np

from vservo import cli


def test_replay_reproduces_run_features(run_exp, tmp_path):
    o = run_exp("square", ["duration_s=0.6"], video=True)
    assert {"camera.mp4", "camera_raw.avi", "camera_raw.frames.csv"} <= {p.name for p in o.out_dir.iterdir()}
    out = tmp_path / "replay"
    rc = cli.main(["replay", str(o.out_dir / "camera_raw.avi"), "--out", str(out),
                   "--set", "controller.robot=three_rrr"])
    assert rc == 0
    with (out / "features.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0])[:5] == ["frame", "t_s", "u_px", "v_px", "valid"]
    assert len(rows) == o.summary["frames"]
    t_f = np.array([float(r["t_s"]) for r in rows])
    uv = np.array([[float(r["u_px"]), float(r["v_px"])] for r in rows])
    # the run held each frame's measurement from its arrival (capture + 2 ms latency)
    log = o.result.log
    latency = 1 / 500.0
    idx = np.searchsorted(log["t_s"], t_f + latency - 1e-9)
    keep = idx < log.n_rows
    run_uv = np.stack([log["u_px"][idx[keep]], log["v_px"][idx[keep]]], axis=1)
    # lossless FFV1: the same frames through the same tracker (issue 4 allows 0.05 px)
    assert np.max(np.abs(uv[keep] - run_uv)) < 0.05
    assert (out / "controller_log.csv").exists() and (out / "torques.png").exists()


def test_replay_with_the_runs_latency_reproduces_the_force_the_law_commanded(run_exp, tmp_path):
    # the Cartesian force u = k1a²Y + k2a²ϑ + k3a²∫Y depends only on the features, the reference and
    # the timing: replaying the run's own frames with its 2 ms latency gives the run's u
    o = run_exp("square", ["duration_s=0.6"], video=True)
    out = tmp_path / "replay"
    assert cli.main(["replay", str(o.out_dir / "camera_raw.avi"), "--out", str(out),
                     "--set", "controller.robot=three_rrr", "--set", "controller.latency_s=0.002"]) == 0
    with (out / "controller_log.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    t = np.array([float(r["t_s"]) for r in rows])
    u = np.array([[float(r["ux_N"]), float(r["uy_N"])] for r in rows])
    log = o.result.log
    n = min(len(t), log.n_rows)
    np.testing.assert_allclose(t[:n], log["t_s"][:n], atol=1e-12)
    run_u = np.stack([log["ux_N"][:n], log["uy_N"][:n]], axis=1)
    # lossless video, the same tracker: equal to the last digits the CSV keeps (%.10g)
    np.testing.assert_allclose(u[:n], run_u, rtol=1e-8, atol=1e-12)
    assert np.max(np.abs(run_u)) > 0.1  # the law was working hard (the reference steps at t = 0)


def test_replay_max_frames(run_exp, tmp_path):
    o = run_exp("square", ["duration_s=0.2", "camera.render=true"], video=True)
    out = tmp_path / "r"
    assert cli.main(["replay", str(o.out_dir / "camera_raw.avi"), "--out", str(out), "--max-frames", "25"]) == 0
    with (out / "features.csv").open() as fh:
        assert len(list(csv.DictReader(fh))) == 25
    assert cli.main(["replay", str(o.out_dir / "camera_raw.avi"), "--max-frames", "0"]) == 2



# ----------------------------------------------------------------------------- issue 12
def _calibration_run(run_exp):
    # 3 s of the square: the marker visits three corners of the 32 px square
    return run_exp("square", ["duration_s=3"], video=True, sub="cal")


def test_calibrate_recovers_the_camera_of_a_run_and_its_toml_drives_check_and_replay(run_exp, tmp_path, capsys):
    import math
    import tomllib

    o = _calibration_run(run_exp)
    true = o.summary["camera_planar"]
    toml = tmp_path / "cam.toml"
    rc = cli.main(["calibrate", str(o.out_dir / "camera_raw.avi"), str(o.out_dir / "log.csv"), "--out", str(toml)])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "residual" in printed and "px RMS" in printed
    cam = tomllib.loads(toml.read_text())["camera"]
    # measured: h 0.005 % off, θ 0.02° off, 0.05 px RMS
    assert abs(cam["scale_px_per_m"] / true["h_px_per_m"] - 1.0) < 0.005
    assert abs(cam["rotation_deg"] - true["theta_deg"]) < 0.1
    assert "handedness" not in cam and true["handedness"] == -1            # the looking-down camera's
    assert "handedness = -1" in toml.read_text()
    assert cli.main(["check", "square", "--config", str(toml)]) in (0, 3)  # accepted (exit 2 would be a bad key)
    out = tmp_path / "replay"
    assert cli.main(["replay", str(o.out_dir / "camera_raw.avi"), "--out", str(out), "--config", str(toml),
                     "--set", "controller.robot=three_rrr", "--max-frames", "200"]) == 0
    assert (out / "controller_log.csv").exists()
    assert math.isfinite(json.loads((out / "summary.json").read_text())["max_abs_torque_Nm"][0])


def test_calibrate_with_20_percent_outlier_frames_and_a_poor_fit_refused(run_exp, tmp_path, capsys):
    import tomllib

    from camera import read_features_csv, write_features_csv

    o = _calibration_run(run_exp)
    true = o.summary["camera_planar"]
    out = tmp_path / "replay"
    assert cli.main(["replay", str(o.out_dir / "camera_raw.avi"), "--out", str(out)]) == 0
    table = read_features_csv(out / "features.csv")
    rng = np.random.default_rng(0)
    bad = rng.random(len(table)) < 0.2                    # a fifth of the frames followed something else
    table.u_px[bad] = rng.uniform(0, 128, bad.sum())
    table.v_px[bad] = rng.uniform(0, 128, bad.sum())
    write_features_csv(tmp_path / "features_bad.csv", table)
    toml = tmp_path / "cam.toml"
    assert cli.main(["calibrate", str(tmp_path / "features_bad.csv"), str(o.out_dir / "log.csv"),
                     "--out", str(toml)]) == 0
    cam = tomllib.loads(toml.read_text())["camera"]
    assert abs(cam["scale_px_per_m"] / true["h_px_per_m"] - 1.0) < 0.005
    assert abs(cam["rotation_deg"] - true["theta_deg"]) < 0.1
    # the joint log of another time: refused with exit 2, saying what is missing
    capsys.readouterr()
    rc = cli.main(["calibrate", str(tmp_path / "features_bad.csv"), str(o.out_dir / "log.csv"),
                   "--time-offset-s", "0.7", "--out", str(tmp_path / "no.toml")])
    assert rc == 2 and not (tmp_path / "no.toml").exists()
    assert "calibration refused" in capsys.readouterr().err


def test_replay_of_a_video_with_a_glint_keeps_its_frames_and_a_dark_marker_gets_a_hint(tmp_path, capsys):
    from tests.camera import footage as fg

    rng = np.random.default_rng(9)
    truth = fg.path(200)
    frames = [fg.frame(fg.flat(), [(u, v, fg.R_PX)], glints=[(20.0, 110.0)], rng=rng) for u, v in truth]
    video = fg.write_video(tmp_path / "glint.avi", frames, "MJPG")
    out = tmp_path / "r"
    assert cli.main(["replay", str(video), "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["valid"] >= 0.99 * s["frames"] and not any("invalid" in w for w in s["warnings"])
    dark = [fg.frame(fg.flat(220.0), [(u, v, fg.R_PX)], marker=30.0, rng=rng) for u, v in truth]
    video = fg.write_video(tmp_path / "dark.avi", dark, "MJPG")
    capsys.readouterr()
    assert cli.main(["replay", str(video), "--out", str(tmp_path / "d")]) == 0
    s = json.loads((tmp_path / "d" / "summary.json").read_text())
    assert s["valid"] == 0 and any("tracker.polarity=dark" in w for w in s["warnings"])
    assert "tracker.polarity=dark" in capsys.readouterr().err                # on the console too
    assert cli.main(["replay", str(video), "--out", str(tmp_path / "d2"), "--set", "tracker.polarity=dark"]) == 0
    s = json.loads((tmp_path / "d2" / "summary.json").read_text())
    assert s["valid"] >= 0.99 * s["frames"]


def test_replay_writes_undistorted_coordinates_with_lens_intrinsics(tmp_path):
    import cv2

    from tests.camera import footage as fg

    rng = np.random.default_rng(10)
    truth = fg.path(30)
    frames = [fg.frame(fg.flat(), [(u, v, fg.R_PX)], rng=rng) for u, v in truth]
    video = fg.write_video(tmp_path / "clip.avi", frames, "MJPG")
    K = [150.0, 0.0, 63.5, 0.0, 150.0, 63.5, 0.0, 0.0, 1.0]
    dist = [-0.2, 0.05, 0.001, -0.001, 0.0]
    out = tmp_path / "lens"
    assert cli.main(["replay", str(video), "--out", str(out), "--set", f"lens.K={K}",
                     "--set", f"lens.dist={dist}"]) == 0
    with (out / "features.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    uv = np.array([[float(r["u_px"]), float(r["v_px"])] for r in rows])
    und = np.array([[float(r["u_undist_px"]), float(r["v_undist_px"])] for r in rows])
    # against the forward model: distorting the undistorted points gives back the tracked ones
    Km = np.array(K).reshape(3, 3)
    norm = (und - Km[:2, 2]) / (Km[0, 0], Km[1, 1])
    back, _ = cv2.projectPoints(np.column_stack([norm, np.ones(len(norm))]), np.zeros(3), np.zeros(3), Km,
                                np.array(dist))
    np.testing.assert_allclose(back.reshape(-1, 2), uv, atol=1e-3)
    # an OpenCV calibration file gives the same
    fs = cv2.FileStorage(str(tmp_path / "calib.yml"), cv2.FILE_STORAGE_WRITE)
    fs.write("camera_matrix", Km)
    fs.write("distortion_coefficients", np.array(dist).reshape(1, -1))
    fs.release()
    out2 = tmp_path / "lens2"
    assert cli.main(["replay", str(video), "--out", str(out2), "--set",
                     f"lens.calibration_file={tmp_path / 'calib.yml'}"]) == 0
    with (out2 / "features.csv").open() as fh:
        rows2 = list(csv.DictReader(fh))
    assert [r["u_undist_px"] for r in rows2] == [r["u_undist_px"] for r in rows]


def test_replay_without_the_sidecar_maps_the_force_at_the_robots_home_configuration(run_exp, tmp_path):
    """README (Replay): without the lab's ``*.frames.csv`` every tick uses the robot's home configuration,
    so the torques are one fixed linear map of the force; with it they follow the recorded positions."""
    import shutil

    o = run_exp("square", ["duration_s=0.3"], video=True)
    bare = tmp_path / "bare.avi"
    shutil.copy(o.out_dir / "camera_raw.avi", bare)             # no bare.frames.csv beside it

    def residual(video, out):
        assert cli.main(["replay", str(video), "--out", str(out), "--set", "controller.robot=three_rrr"]) == 0
        with (out / "controller_log.csv").open() as fh:
            rows = [r for r in csv.DictReader(fh)]
        u = np.array([[float(r["ux_N"]), float(r["uy_N"])] for r in rows])
        tau = np.array([[float(r[f"tau{i}"]) for i in (1, 2, 3)] for r in rows])
        A, *_ = np.linalg.lstsq(u, tau, rcond=None)
        return np.max(np.abs(tau - u @ A)) / np.max(np.abs(tau))

    assert residual(bare, tmp_path / "bare") < 1e-6                      # one map: the home configuration
    assert residual(o.out_dir / "camera_raw.avi", tmp_path / "side") > 1e-4   # the map moves with the robot


# ----------------------------------------------------------------------------- review: nothing is lost
def _clip(tmp_path, n=12):
    from tests.camera import footage as fg

    rng = np.random.default_rng(3)
    frames = [fg.frame(fg.flat(), [(u, v, fg.R_PX)], rng=rng) for u, v in fg.path(n)]
    return fg.write_video(tmp_path / "clip.avi", frames, "MJPG")


def test_replay_into_an_earlier_run_or_replay_is_refused_unless_force(tmp_path, capsys):
    video = _clip(tmp_path)
    run_dir = tmp_path / "recorded"                      # what an earlier `vservo run` left
    run_dir.mkdir()
    (run_dir / "summary.json").write_text('{"experiment": "square", "status": "ok"}\n')
    (run_dir / "log.csv").write_text("t_s\n0\n")
    assert cli.main(["replay", str(video), "--out", str(run_dir)]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "earlier run" in err and "--force" in err and "Traceback" not in err
    assert json.loads((run_dir / "summary.json").read_text())["experiment"] == "square"   # untouched
    assert not (run_dir / "features.csv").exists()
    # an earlier replay with the controller: its controller_log.csv / torques.png are not left beside new files
    out = tmp_path / "r"
    assert cli.main(["replay", str(video), "--out", str(out), "--set", "controller.robot=three_rrr"]) == 0
    assert (out / "controller_log.csv").exists() and (out / "torques.png").exists()
    before = (out / "features.csv").read_text()
    assert cli.main(["replay", str(video), "--out", str(out)]) == 2
    assert (out / "features.csv").read_text() == before and (out / "controller_log.csv").exists()
    # a --force that fails in the tracking keeps the earlier results
    assert cli.main(["replay", str(tmp_path / "missing.avi"), "--out", str(out), "--force"]) == 2
    assert (out / "controller_log.csv").exists()
    assert cli.main(["replay", str(video), "--out", str(out), "--force"]) == 0
    assert not (out / "controller_log.csv").exists() and not (out / "torques.png").exists()
    assert json.loads((out / "summary.json").read_text())["files"] == ["features.csv"]
    assert cli.main(["replay", str(video), "--out", str(run_dir), "--force"]) == 0
    assert not (run_dir / "log.csv").exists() and (run_dir / "features.csv").exists()


def test_replay_refuses_bad_options_naming_them(tmp_path, capsys):
    video = _clip(tmp_path)
    for args, said in ((["--max-frames", "0"], "--max-frames = 0 is not allowed"),
                       (["--fps", "nan"], "--fps = nan is not allowed"),
                       (["--set", "tracker.init_px=[500,500]"], "tracker.init_px = [500, 500] is not allowed")):
        capsys.readouterr()
        assert cli.main(["replay", str(video), "--out", str(tmp_path / "r"), *args]) == 2
        err = capsys.readouterr().err
        assert said in err and "Traceback" not in err
    assert "128×128 px frame" in err                                  # the frame size the start must lie in
    assert not (tmp_path / "r").exists()
    assert cli.main(["replay", str(video), "--out", str(tmp_path / "ok"), "--set", "tracker.init_px=[100,34]"]) == 0


def test_replay_force_into_the_recordings_own_directory_keeps_the_recording(tmp_path, capsys):
    import cv2

    run_dir = tmp_path / "recorded"
    run_dir.mkdir()
    video = _clip(tmp_path).rename(run_dir / "camera_raw.avi")       # `vservo run --video` left it there
    (run_dir / "summary.json").write_text('{"experiment": "square", "status": "ok"}\n')
    assert cli.main(["replay", str(video), "--out", str(run_dir)]) == 2
    assert cli.main(["replay", str(video), "--out", str(run_dir), "--force"]) == 0
    assert video.exists() and (run_dir / "features.csv").exists()
    assert json.loads((run_dir / "summary.json").read_text())["experiment"] == "replay"
    assert cli.main(["replay", str(video), "--out", str(run_dir), "--force"]) == 0       # and again
    assert video.exists()
    frames = tmp_path / "frames"                                      # an image folder is not its own --out
    frames.mkdir()
    for k in range(3):
        cv2.imwrite(str(frames / f"f{k}.png"), np.zeros((32, 32), np.uint8))
    capsys.readouterr()
    assert cli.main(["replay", str(frames), "--out", str(frames), "--fps", "10"]) == 2
    assert "image folder being replayed" in capsys.readouterr().err
    assert sorted(p.name for p in frames.iterdir()) == ["f0.png", "f1.png", "f2.png"]
