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


def _refused(args, capsys) -> str:
    capsys.readouterr()
    assert cli.main(["calibrate", *args]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err


def test_calibrate_with_no_frame_tracked_says_so_and_why(pair, tmp_path, capsys):
    from tests.camera import footage as fg

    feats, log = pair
    out = ["--out", str(tmp_path / "cam.toml")]
    none = tmp_path / "none.csv"
    none.write_text("frame,t_s,u_px,v_px,valid,reason\n" + "".join(
        f"{k},{k / 50:.3f},nan,nan,0,no blob (darkest 12)\n" for k in range(20)))
    err = _refused([str(none), str(log), *out], capsys)
    assert "no frame of" in err and "was tracked" in err and '"no blob"' in err and "--time-offset-s" not in err
    header = tmp_path / "header.csv"
    header.write_text("frame,t_s,u_px,v_px,valid\n")
    assert "has no frames" in _refused([str(header), str(log), *out], capsys)
    rng = np.random.default_rng(1)                                  # a dark marker on a bright table
    dark = [fg.frame(fg.flat(220.0), [(u, v, fg.R_PX)], marker=30.0, rng=rng) for u, v in fg.path(15)]
    video = fg.write_video(tmp_path / "dark.avi", dark, "MJPG")
    err = _refused([str(video), str(log), *out], capsys)
    assert "was tracked" in err and "tracker.polarity=dark" in err and "time span" not in err
    assert not (tmp_path / "cam.toml").exists()


def test_calibrate_refuses_unreadable_files_and_bad_options_naming_them(pair, tmp_path, capsys):
    feats, log = pair
    out = ["--out", str(tmp_path / "cam.toml")]
    binary = tmp_path / "bin.csv"
    binary.write_bytes(bytes(range(256)) * 8)
    assert "is not a CSV text file" in _refused([str(feats), str(binary), *out], capsys)
    assert "is not a CSV text file" in _refused([str(binary), str(log), *out], capsys)
    for option, value in (("--threshold-px", "-1"), ("--threshold-px", "nan"), ("--time-offset-s", "nan"),
                          ("--fps", "nan"), ("--fps", "0")):
        err = _refused([str(feats), str(log), option, value, *out], capsys)
        assert f"{option} = {float(value)}" in err and "not allowed" in err
    rows = log.read_text().splitlines()
    backwards = tmp_path / "backwards.csv"
    backwards.write_text("\n".join([rows[0], *reversed(rows[1:])]) + "\n")
    err = _refused([str(feats), str(backwards), *out], capsys)
    assert "t_s does not increase" in err and "time span" not in err
    short = tmp_path / "short.csv"
    short.write_text("\n".join([*rows[:5], "0.2,0.001", *rows[6:]]) + "\n")
    assert "line 6 has 2 values" in _refused([str(feats), str(short), *out], capsys)
    assert not (tmp_path / "cam.toml").exists()


def test_calibrate_set_takes_tracker_keys_and_names_them_in_full(tmp_path, capsys):
    """``--set`` of calibrate configures the tracker: a bad value is named by its dotted key, as in replay,
    and a key outside ``tracker.`` is refused (it used to be read as a tracker key without its prefix)."""
    from tests.camera import footage as fg

    rng = np.random.default_rng(2)
    video = fg.write_video(tmp_path / "c.avi", [fg.frame(fg.flat(), [(u, v, fg.R_PX)], rng=rng)
                                                for u, v in fg.path(4)], "MJPG")
    log = tmp_path / "log.csv"
    log.write_text("t_s,x_m,y_m\n0,0,0\n1,0,0\n")
    out = ["--out", str(tmp_path / "cam.toml")]
    err = _refused([str(video), str(log), "--set", "tracker.polarity=foo", *out], capsys)
    assert "tracker.polarity = 'foo' is not allowed" in err
    err = _refused([str(video), str(log), "--set", "tracker.polarty=dark", *out], capsys)
    assert "tracker.polarty" in err and "tracker.polarity" in err
    err = _refused([str(video), str(log), "--set", "polarity=dark", *out], capsys)
    assert "--set polarity is not allowed" in err and "tracker." in err
