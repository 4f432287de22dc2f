"""Bad input, table-driven: through the CLI (exit code, a message naming the cause, no traceback,
nothing written) and through the API (ParameterError / FrameSourceError naming the key or path)."""

from __future__ import annotations

import csv
import shutil

import cv2
import numpy as np
import pytest

from camera import Recorder, open_source, sidecar_path
from vsbase.errors import FrameSourceError, ParameterError
from vservo import cli, experiment

# ----------------------------------------------------------------------------- fixtures: bad sources


def _disc(k: int, size=(32, 32)) -> np.ndarray:
    img = np.zeros(size[::-1], np.uint8)
    cv2.circle(img, (10 + k % 10, 16), 3, 255, -1)
    return img


def _rewrite_sidecar_t(src, dst, edit):
    """Copy the sidecar of ``src`` to the one of ``dst`` with ``edit(list of t_s)`` applied."""
    with sidecar_path(src).open(newline="") as fh:
        rows = list(csv.reader(fh))
    t = [r[1] for r in rows[1:]]
    edit(t)
    for r, v in zip(rows[1:], t):
        r[1] = v
    with sidecar_path(dst).open("w", newline="") as fh:
        csv.writer(fh).writerows(rows)


@pytest.fixture(scope="module")
def bad(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    paths = {}
    with Recorder(d / "ok.avi", 100.0, (32, 32)) as rec:
        for k in range(12):
            rec.write(_disc(k), k / 100.0, (10 + k % 10, 16))
    paths["ok"] = d / "ok.avi"
    Recorder(d / "zero.avi", 100.0, (32, 32)).close()
    paths["zero"] = d / "zero.avi"
    for name, edit in (("dup", lambda t: t.__setitem__(4, t[3])), ("back", lambda t: t.__setitem__(6, "0.001")),
                       ("nan", lambda t: t.__setitem__(2, "nan"))):
        shutil.copy(d / "ok.avi", d / f"{name}.avi")
        _rewrite_sidecar_t(d / "ok.avi", d / f"{name}.avi", edit)
        paths[name] = d / f"{name}.avi"
    data = (d / "ok.avi").read_bytes()
    (d / "trunc.avi").write_bytes(data[: len(data) // 2])
    paths["trunc"] = d / "trunc.avi"
    (d / "empty.mp4").write_bytes(b"")
    paths["empty"] = d / "empty.mp4"
    (d / "garbage.mp4").write_bytes(np.random.default_rng(0).integers(0, 256, 4000, dtype=np.uint8).tobytes())
    paths["garbage"] = d / "garbage.mp4"
    for name, files in (("dupnum", ["f1.png", "f01.png", "f2.png"]), ("backnum", ["a2.png", "b1.png"]),
                        ("sizes", ["f0.png", "f1.png", "f2.png"]), ("noimg", [])):
        (d / name).mkdir()
        for k, f in enumerate(files):
            size = (40, 32) if (name == "sizes" and k == 2) else (32, 32)
            cv2.imwrite(str(d / name / f), _disc(k, size))
    (d / "noimg" / "readme.txt").write_text("no images here")
    for name in ("dupnum", "backnum", "sizes", "noimg"):
        paths[name] = d / name
    (d / "afile").write_text("a file, not a directory")
    paths["afile"] = d / "afile"
    (d / "bad.toml").write_text("duration_s = = 1\n")
    paths["bad_toml"] = d / "bad.toml"
    (d / "typo.toml").write_text("[camera]\nfsp = 250\n")
    paths["typo_toml"] = d / "typo.toml"
    (d / "latin1.toml").write_bytes(b"# caf\xe9\nduration_s = 1\n")
    paths["latin1_toml"] = d / "latin1.toml"
    paths["dir"] = d
    return paths


# ----------------------------------------------------------------------------- the CLI table

# (argv, exit code, fragments the message must contain); {name} is a path of the fixture, {out} a fresh
# results directory that must not be created when the input is refused
CLI_CASES = [
    # --set syntax and keys
    (["run", "square", "--set", "camera.fps"], 2, ["KEY=VALUE"]),
    (["run", "square", "--set", "=3"], 2, ["key is empty"]),
    (["run", "square", "--set", "camera.fsp=500"], 2, ["camera.fsp", "did you mean 'camera.fps'"]),
    (["run", "square", "--set", "cmaera.fps=500"], 2, ["did you mean 'camera.fps'"]),
    (["run", "square", "--set", "camera=500"], 2, ["'camera' is a table"]),
    (["run", "square", "--set", "trajectory.period_s=2"], 2, ["unknown key 'trajectory.period_s'"]),
    # types and ranges
    (["run", "square", "--set", "camera.fps=fast"], 2, ["camera.fps = 'fast'", "expected a number"]),
    (["run", "square", "--set", "camera.fps=nan"], 2, ["camera.fps", "nan"]),
    (["run", "square", "--set", "camera.fps=-5"], 2, ["camera.fps = -5.0", "(0, 100000]"]),
    (["run", "square", "--set", "camera.latency_frames=1.5"], 2, ["camera.latency_frames", "integer"]),
    (["run", "square", "--set", "camera.render=maybe"], 2, ["camera.render", "true or false"]),
    (["run", "square", "--set", "camera.height_px=8"], 2, ["camera.height_px = 8", "[16, 8192]"]),
    (["run", "square", "--set", "robot.disturbance_N=1,2,3"], 2, ["robot.disturbance_N", "expected 2 values"]),
    (["run", "square", "--set", "robot.disturbance_N=1e3,0"], 2, ["robot.disturbance_N[0]", "[-50, 50]"]),
    (["run", "square", "--set", "controller.invalid_policy=ignore"], 2,
     ["controller.invalid_policy = 'ignore'", "'hold', 'decay', 'stop'"]),
    (["run", "square", "--set", "controller.lost_timeout_s=0"], 2, ["controller.lost_timeout_s"]),
    (["run", "square", "--set", "controller.k1=-1"], 2, ["controller.k1 = -1.0"]),
    (["run", "square", "--set", "faults.drop_prob=1"], 2, ["faults.drop_prob = 1.0", "[0, 1)"]),
    (["run", "square", "--set", "faults.salt_pepper=0.9"], 2, ["faults.salt_pepper"]),
    (["run", "square", "--set", "faults.occlusion_duration_s=-1"], 2, ["faults.occlusion_duration_s"]),
    (["run", "square", "--set", "seed=-1"], 2, ["seed = -1"]),
    (["run", "square", "--set", "duration_s=1e7"], 2, ["duration_s = 10000000.0", "(0, 3600]"]),
    # timing: periods that are not multiples of physics_dt_s, named by the key the user set
    (["run", "square", "--set", "camera.fps=333"], 2,
     ["camera.fps = 333.0", "multiple of physics_dt_s", "333.333333333"]),
    (["check", "square-fivebar", "--set", "camera.fps=4000"], 2, ["camera.exposure_s = 0.001",
                                                                  "camera.fps = 4000.0", "frame period"]),
    (["check", "square-fivebar", "--set", "camera.fps=4000", "--set", "camera.exposure_s=0"], 2,
     ["camera.fps = 4000.0", "physics_dt_s"]),
    (["run", "square", "--set", "camera.exposure_s=0.01"], 2, ["camera.exposure_s = 0.01", "frame period"]),
    (["run", "square", "--set", "camera.exposure_s=0.00015"], 2, ["camera.exposure_s = 0.00015", "multiple"]),
    (["run", "square", "--set", "faults.latency_jitter_s=0.00015"], 2, ["faults.latency_jitter_s", "multiple"]),
    (["run", "square", "--set", "physics_dt_s=0.0003"], 2, ["control_dt_s", "physics_dt_s = 0.0003"]),
    (["run", "square", "--set", "duration_s=0.00005"], 2, ["duration_s = 5e-05", "physics_dt_s"]),
    (["run", "circle", "--set", "control_dt_s=0.00015"], 2, ["control_dt_s = 0.00015"]),
    # references, trajectories and the marker: refused at configure time
    (["run", "square", "--set", "reference.amplitude_px=60"], 2, ["reference.amplitude_px = 60.0", "image"]),
    (["run", "square", "--set", "camera.scale_px_per_m=100", "--set", "reference.amplitude_px=30"], 2,
     ["reference.amplitude_px = 30.0", "camera.scale_px_per_m = 100.0", "unreachable"]),
    (["run", "square-fivebar", "--set", "camera.scale_px_per_m=150", "--set", "reference.amplitude_px=40"], 2,
     ["reference.amplitude_px = 40.0", "five_bar"]),
    (["run", "square", "--set", "camera.marker_radius_m=0.05"], 2, ["camera.marker_radius_m = 0.05", "tracker"]),
    (["run", "square", "--set", "camera.marker_radius_m=0.0001"], 2, ["camera.marker_radius_m = 0.0001"]),
    (["run", "circle", "--set", "trajectory.center_m=0,0"], 2, ["trajectory.center_m = [0.0, 0.0]", "unreachable"]),
    (["run", "circle", "--set", "trajectory.diameter_m=1"], 2, ["trajectory.diameter_m = 1.0"]),
    (["run", "circle", "--set", "trajectory.period_s=0.001"], 2, ["trajectory.period_s = 0.001"]),
    (["run", "circle", "--set", "trajectory.direction=2"], 2, ["trajectory.direction = 2"]),
    (["run", "circle", "--set", "start=middle"], 2, ["start = 'middle'", "'trajectory', 'rest'"]),
    (["run", "circle", "--set", "controller.kp=-1"], 2, ["controller.kp = -1.0"]),
    # files and flags
    (["run", "square", "--config", "{dir}"], 2, ["is not a file"]),
    (["run", "square", "--config", "{dir}/nope.toml"], 2, ["nope.toml", "does not exist"]),
    (["run", "square", "--config", "{bad_toml}"], 2, ["bad.toml", "not valid TOML"]),
    (["run", "square", "--config", "{latin1_toml}"], 2, ["latin1.toml", "UTF-8"]),
    (["run", "square", "--config", "{typo_toml}"], 2, ["typo.toml", "camera.fsp", "did you mean 'camera.fps'"]),
    (["run", "square", "--out", "{afile}", "--set", "duration_s=0.01"], 2, ["afile", "not a directory"]),
    (["sweep", "square", "--grid", "seed=1,2", "--out", "{afile}/sw"], 2, ["afile", "cannot be created"]),
    (["sweep", "square", "--grid", "seed=1,2", "--out", "{afile}"], 2, ["afile", "not a directory"]),
    (["bench", "--json", "{dir}/missing_dir/x.json"], 2, ["--json", "missing_dir", "does not exist"]),
    (["bench", "--json", "{dir}"], 2, ["--json", "is a directory"]),
    # the safety region: a positive radius, inside the well-conditioned workspace, holding the reference
    (["run", "square", "--set", "safety.radius_m=0"], 2, ["safety.radius_m = 0.0", "(0, 1]"]),
    (["run", "square", "--set", "safety.radius_m=0.5"], 2, ["safety.radius_m = 0.5", "three_rrr",
                                                           "smaller radius"]),
    (["run", "square-fivebar", "--set", "safety.radius_m=0.4"], 2, ["safety.radius_m = 0.4", "five_bar"]),
    (["run", "square", "--set", "safety.radius_m=0.01"], 2, ["safety.radius_m = 0.01", "reference",
                                                            "14.1 mm from the start"]),
    (["run", "nosuch"], 2, ["experiment 'nosuch' is unknown"]),
    (["run", "replay"], 2, ["vservo replay SOURCE"]),
    (["sweep", "square", "--workers", "0"], 2, ["--workers = 0"]),
    (["run", "square", "--fps", "10"], 2, ["unrecognized arguments: --fps"]),           # argparse
    (["sweep", "square", "--workers", "many"], 2, ["--workers", "invalid int value"]),  # argparse
    # recorded video
    (["replay", "{dir}/missing.mp4"], 2, ["missing.mp4", "no such file"]),
    (["replay", "{empty}"], 2, ["empty.mp4", "empty"]),
    (["replay", "{garbage}"], 2, ["garbage.mp4", "cannot be opened as a video"]),
    (["replay", "{zero}"], 2, ["zero.avi", "no frame can be decoded"]),
    (["replay", "{trunc}"], 2, ["trunc.avi"]),
    (["replay", "{dup}"], 2, ["dup.frames.csv", "duplicated t_s", "lines 5 and 6"]),
    (["replay", "{back}"], 2, ["back.frames.csv", "backwards t_s"]),
    (["replay", "{nan}"], 2, ["nan.frames.csv", "finite"]),
    (["replay", "{dupnum}", "--fps", "10"], 2, ["dupnum", "duplicate frame number 1"]),
    (["replay", "{backnum}", "--fps", "10"], 2, ["backnum", "go backwards", "a2.png", "b1.png"]),
    (["replay", "{sizes}", "--fps", "10"], 2, ["sizes", "f2.png is 40x32", "change size"]),
    (["replay", "{noimg}", "--fps", "10"], 2, ["noimg", "no image files"]),
    (["replay", "{sizes}"], 2, ["no frame rate", "--fps"]),
    (["replay", "{ok}", "--fps", "0"], 2, ["fps = 0.0"]),
    (["replay", "{ok}", "--set", "tracker.min_area_px=50", "--set", "tracker.max_area_px=5"], 2,
     ["tracker.max_area_px = 5.0", "tracker.min_area_px = 50.0"]),
    (["replay", "{ok}", "--set", "controller.robot=scara"], 2, ["controller.robot = 'scara'"]),
    (["replay", "{ok}", "--out", "{afile}"], 2, ["afile", "not a directory"]),
]


def _call(argv, capsys):
    try:
        code = cli.main(argv)
    except SystemExit as exc:  # argparse's own errors (exit 2)
        code = exc.code
    cap = capsys.readouterr()
    return code, cap.out, cap.err


@pytest.mark.parametrize("argv, code, fragments", CLI_CASES, ids=[" ".join(c[0])[:60] for c in CLI_CASES])
def test_cli_refuses_bad_input_with_a_message_naming_the_cause(argv, code, fragments, bad, tmp_path, capsys):
    out = tmp_path / "run"
    argv = [a.format(**{k: str(v) for k, v in bad.items()}) for a in argv]
    if argv[0] in ("run", "replay") and "--out" not in argv:
        argv += ["--out", str(out)]
    got, stdout, stderr = _call(argv, capsys)
    assert got == code, (stdout, stderr)
    assert "Traceback" not in stderr
    for f in fragments:
        assert f in stderr, f"{f!r} not in {stderr!r}"
    assert not out.exists()  # refused before anything was written


def test_replay_marks_untrackable_frames_invalid(bad, tmp_path, capsys):
    # a folder of blank frames and of frames with the marker: the blank ones are invalid, with a reason
    d = tmp_path / "mixed"
    d.mkdir()
    for k in range(6):
        img = _disc(k) if k % 2 == 0 else np.zeros((32, 32), np.uint8)
        cv2.imwrite(str(d / f"frame{k:03d}.png"), img)
    code, _, err = _call(["replay", str(d), "--fps", "50", "--out", str(tmp_path / "r")], capsys)
    assert code == 0, err
    with (tmp_path / "r" / "features.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [r["valid"] for r in rows] == ["1", "0", "1", "0", "1", "0"]
    assert all(r["u_px"] == "nan" and r["reason"] for r in rows if r["valid"] == "0")
    assert [float(r["t_s"]) for r in rows] == pytest.approx([k / 50 for k in range(6)])


# ----------------------------------------------------------------------------- the API table

API_CASES = [
    ("square", ["camera.fps=333"], "camera.fps = 333.0"),
    ("square", ["faults.latency_jitter_s=0.00025"], "faults.latency_jitter_s = 0.00025"),
    ("square", ["reference.amplitude_px=70"], "reference.amplitude_px = 70.0"),
    ("square", ["camera.marker_radius_m=0.03"], "camera.marker_radius_m = 0.03"),
    ("square-fivebar", ["camera.exposure_s=0.003"], "camera.exposure_s = 0.003"),
    ("circle", ["trajectory.center_m=0.0775,0.1"], "trajectory.center_m"),
    ("circle", ["seed=1.5"], "seed = '1.5'"),
    ("replay", ["tracker.threshold=300"], "tracker.threshold = 300"),
]


@pytest.mark.parametrize("name, sets, fragment", API_CASES)
def test_api_refuses_bad_configuration_naming_the_key(name, sets, fragment):
    exp = experiment.get(name)
    with pytest.raises(ParameterError) as info:
        cfg = exp.resolve_config(None, sets)
        exp.build(cfg)  # configure-time checks that need the robot and the camera
    assert fragment in str(info.value)


@pytest.mark.parametrize("key, fragment", [("dup", "duplicated t_s"), ("back", "backwards t_s"),
                                           ("zero", "no frame can be decoded"), ("empty", "empty"),
                                           ("dupnum", "duplicate frame number"),
                                           ("backnum", "go backwards")])
def test_api_frame_sources_name_the_path(bad, key, fragment):
    with pytest.raises(FrameSourceError) as info:
        with open_source(bad[key], fps=10.0) as src:
            list(src)
    assert str(bad[key].stem) in str(info.value) and fragment in str(info.value)  # the video or its sidecar


def test_truncated_mid_stream_names_the_path(bad, tmp_path):
    # the header and some frames survive: the frames that decode are yielded, then a clear error
    data = bad["ok"].read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: int(len(data) * 0.8)])
    shutil.copy(sidecar_path(bad["ok"]), sidecar_path(cut))
    with pytest.raises(FrameSourceError) as info:
        with open_source(cut) as src:
            list(src)
    assert "cut.avi" in str(info.value)


def test_video_without_rendering_says_so_and_writes_no_empty_video(tmp_path, capsys):
    out = tmp_path / "novideo"
    code, stdout, err = _call(["run", "square", "--out", str(out), "--quiet", "--video",
                               "--set", "camera.render=false", "--set", "duration_s=0.05"], capsys)
    assert code == 0, err
    assert "--video: no camera video" in stdout
    assert not (out / "camera_raw.avi").exists() and not (out / "camera.mp4").exists()


def test_errors_carry_the_dotted_key_as_data():
    """The checkers set ``ParameterError.key`` to the name they were given; ``config_keys`` picks its entry by
    that key (not by the message text) and the re-raised error carries the dotted key."""
    from experiments.config import config_keys
    from vsbase.errors import ParameterError
    from vsbase.params import check_positive

    with pytest.raises(ParameterError) as e:
        check_positive("exposure_s", -1.0)
    assert e.value.key == "exposure_s"
    names = {"exposure_s": "camera.exposure_s", "exposure": "wrong.key"}
    with pytest.raises(ParameterError) as e, config_keys(names, "camera"):
        check_positive("exposure_s", -1.0)
    assert e.value.key == "camera.exposure_s"
    assert str(e.value) == "camera.exposure_s = -1.0 is not allowed: expected a finite number > 0"
    with pytest.raises(ParameterError) as e, config_keys(names, "camera"):   # a key the table does not name
        check_positive("fps", -1.0)
    assert e.value.key == "fps" and str(e.value).startswith("camera: fps = -1.0")
