"""`vservo calibrate` (experiments/calibrate.py): bad input is refused with exit 2 and a clear message."""

import math

import numpy as np
import pytest

from vservo import cli


@pytest.fixture
def pair(tmp_path):
    """A features.csv and a joint log of one planar camera (h 3000 px/m, θ 30°, looking down): they fit."""
    t = np.linspace(0.0, 2.0, 101)
    X = np.column_stack([0.012 * np.cos(2 * math.pi * t / 2), 0.01 * np.sin(2 * math.pi * t / 2)])
    th = math.radians(30.0)
    R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    uv = 63.5 + 3000.0 * (X * [1.0, -1.0]) @ R.T
    feats = tmp_path / "features.csv"
    feats.write_text("frame,t_s,u_px,v_px,valid\n" + "".join(
        f"{k},{t[k]:.6f},{uv[k, 0]:.6f},{uv[k, 1]:.6f},1\n" for k in range(len(t))))
    log = tmp_path / "log.csv"
    log.write_text("t_s,x_m,y_m\n" + "".join(f"{t[k]:.6f},{X[k, 0]:.9f},{X[k, 1]:.9f}\n" for k in range(len(t))))
    return feats, log


def test_calibrate_refuses_an_out_that_is_one_of_its_inputs(pair, tmp_path, capsys):
    feats, log = pair
    assert cli.main(["calibrate", str(feats), str(log), "--out", str(tmp_path / "cam.toml")]) == 0  # it fits
    text = log.read_text(), feats.read_text()
    for out in (str(log), str(tmp_path / "." / "log.csv"), str(feats)):
        capsys.readouterr()
        assert cli.main(["calibrate", str(feats), str(log), "--out", out]) == 2
        err = capsys.readouterr().err
        assert "--out" in err and "would overwrite" in err and "Traceback" not in err
    link = tmp_path / "log2.csv"                                   # one file under two names
    link.hardlink_to(log)
    assert cli.main(["calibrate", str(feats), str(log), "--out", str(link)]) == 2
    assert (log.read_text(), feats.read_text()) == text
