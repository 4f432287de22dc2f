"""`vservo replay` of a run's own recording reproduces the features the controller saw."""

import csv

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

