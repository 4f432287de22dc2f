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
