"""The run directory and the CLI, with a stand-in experiment (point mass, ground-truth camera)."""

import csv
import dataclasses
import json
import re

import numpy as np
import pytest

from robots.point_mass import PointMassParams, PointMassPlant
from tests.vservo.stubs import GroundTruthSensor, ImagePD, ScriptedController
from vsbase.errors import ParameterError, TrackingLost
from vsbase.params import check_positive
from vservo import cli, experiment
from vservo.experiment import Experiment, Setup
from vservo.loop import LoopOptions


@dataclasses.dataclass(frozen=True)
class PDGains:
    kp: float = 2e-3
    kd: float = 5e-2

    def __post_init__(self):
        check_positive("kp", self.kp)
        check_positive("kd", self.kd)


@dataclasses.dataclass(frozen=True)
class StubConfig:
    duration_s: float = 0.2
    seed: int = 1
    fail_at_s: float = -1.0
    certified: bool = True
    controller: PDGains = PDGains()


class _Cert:
    def __init__(self, ok):
        self.certified = ok

    def to_dict(self):
        return {"certified": self.certified, "conditions": {"stub": {"value": 1.0, "threshold": 0.0,
                                                                     "pass": self.certified}}}

    def __str__(self):
        return f"stub certificate: certified={self.certified}"


class StubExperiment(Experiment):
    name = "stub-point-mass"
    description = "a point mass under image-space PD (test stand-in)"
    config_cls = StubConfig

    def build(self, cfg):
        if cfg.fail_at_s > 0:
            ctrl = ScriptedController(lambda t: [0.1, 0.0], fail_at_s=cfg.fail_at_s,
                                      error=TrackingLost("marker lost for 0.1 s"))
        else:
            ctrl = ImagePD([80.0, 50.0], kp=cfg.controller.kp, kd=cfg.controller.kd)
        return Setup(plant=PointMassPlant(PointMassParams()), controller=ctrl,
                     sensor=GroundTruthSensor(fps=250.0, latency_s=4e-3),
                     options=LoopOptions(duration_s=cfg.duration_s, progress=False), seed=cfg.seed,
                     robot="point_mass", controller_name="image_pd", certificate=_Cert(cfg.certified),
                     extra={"headline": ["final_error_px"]})

    def metrics(self, cfg, setup, result):
        e = np.hypot(result.log["u_px"][-1] - 80.0, result.log["v_px"][-1] - 50.0)
        return {"final_error_px": float(e)}


@pytest.fixture(autouse=True)
def stub():
    experiment.register(StubExperiment())
    yield


def test_run_writes_directory(tmp_path, capsys):
    out = tmp_path / "r"
    rc = cli.main(["run", "stub-point-mass", "--out", str(out), "--set", "controller.kp=3e-3"])
    assert rc == 0
    assert {p.name for p in out.iterdir()} >= {"config.toml", "summary.json", "log.csv", "events.csv"}
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "ok" and s["experiment"] == "stub-point-mass" and s["certified"] is True
    assert s["control_ticks"] == 201 and s["frames"] == 51
    assert "kp = 0.003" in (out / "config.toml").read_text()
    assert "results in" in capsys.readouterr().out
    with (out / "log.csv").open() as fh:
        header = next(csv.reader(fh))
    assert header[:9] == ["t_s", "q1", "q2", "qd1", "qd2", "tau1", "tau2", "saturated", "x_m"]


def test_invalid_set_exits_2_with_message(tmp_path, capsys):
    rc = cli.main(["run", "stub-point-mass", "--out", str(tmp_path / "x"), "--set", "controller.kp=-1"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "controller.kp = -1.0 is not allowed" in err and "Traceback" not in err
    assert not (tmp_path / "x").exists()  # nothing written for a refused input
    assert cli.main(["run", "stub-point-mass", "--set", "controller.kq=1"]) == 2
    assert "did you mean 'controller.kp'" in capsys.readouterr().err
    assert cli.main(["run", "no-such-experiment"]) == 2
    assert cli.main(["run", "stub-point-mass", "--config", str(tmp_path / "missing.toml")]) == 2
    assert "missing.toml" in capsys.readouterr().err


def test_config_file(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text("duration_s = 0.05\n[controller]\nkd = 0.1\n")
    out = tmp_path / "r"
    assert cli.main(["run", "stub-point-mass", "--config", str(f), "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["control_ticks"] == 51


def test_refused_exits_3_unless_uncertified(tmp_path):
    out = tmp_path / "r"
    assert cli.main(["run", "stub-point-mass", "--out", str(out), "--set", "certified=false"]) == 3
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "refused" and not (out / "log.csv").exists()
    assert cli.main(["check", "stub-point-mass", "--set", "certified=false"]) == 3
    assert cli.main(["check", "stub-point-mass"]) == 0
    assert cli.main(["run", "stub-point-mass", "--out", str(out), "--set", "certified=false",
                     "--uncertified"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["uncertified_run"] is True and s["status"] == "ok"


def test_fault_exits_4_and_keeps_partial_log(tmp_path):
    out = tmp_path / "r"
    assert cli.main(["run", "stub-point-mass", "--out", str(out), "--set", "fail_at_s=0.05"]) == 4
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "fault" and "TrackingLost" in s["error"]
    with (out / "log.csv").open() as fh:
        rows = list(csv.reader(fh))
    assert len(rows) == 1 + 50  # header + ticks 0..49 ms
    assert "error" in (out / "events.csv").read_text()


def test_help_lists_subcommands(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["--help"])
    assert e.value.code == 0
    text = capsys.readouterr().out
    listed = re.findall(r"^ {4}(\w+) ", text, flags=re.MULTILINE)  # the subcommand table
    assert listed == ["list", "run", "check", "replay", "sweep", "bench"]


def test_list_includes_registered(capsys):
    assert cli.main(["list"]) == 0
    assert "stub-point-mass" in capsys.readouterr().out


def test_sweep_bookkeeping(tmp_path):
    from vservo.sweep import expand, parse_grid, sweep

    grid = parse_grid(["controller.kp=1e-3,2e-3", "duration_s=0.05,0.1,0.15"])
    assert len(expand(grid, tmp_path)) == 6
    with pytest.raises(ParameterError, match="controller.kp = -1.0"):
        sweep("stub-point-mass", ["controller.kp=1e-3,-1"], tmp_path / "bad")
    assert not (tmp_path / "bad").exists()
    out = tmp_path / "sw"
    rows = sweep("stub-point-mass", ["controller.kp=2e-3,3e-3", "fail_at_s=-1,0.03"], out, workers=2)
    assert [r["point"] for r in rows] == [0, 1, 2, 3]
    failed = [r for r in rows if r["exit_code"] == 4]
    assert len(failed) == 2 and all("TrackingLost" in r["error"] for r in failed)
    with (out / "sweep.csv").open() as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 4 and table[0]["controller.kp"] == "2e-3" and table[0]["status"] == "ok"
    # a sweep point's log equals the same run made alone
    alone = tmp_path / "alone"
    assert cli.main(["run", "stub-point-mass", "--out", str(alone), "--set", "controller.kp=3e-3",
                     "--set", "fail_at_s=-1"]) == 0
    assert cli.main(["sweep", "stub-point-mass", "--grid", "fail_at_s=-1,0.03", "--workers", "1", "--no-plots",
                     "--out", str(tmp_path / "sw-cli")]) == 4  # a failed point: exit 4, table written
    assert (tmp_path / "sw-cli" / "sweep.csv").exists()
    point_dir = out / table[2]["dir"]
    assert (point_dir / "log.csv").read_text() == (alone / "log.csv").read_text()


def test_sweep_on_dask_local_cluster(tmp_path):
    distributed = pytest.importorskip("distributed")
    from vservo.sweep import sweep

    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        rows = sweep("stub-point-mass", ["controller.kp=2e-3,3e-3"], tmp_path / "d",
                     scheduler=cluster.scheduler_address)
    assert [r["exit_code"] for r in rows] == [0, 0]
    assert (tmp_path / "d" / "sweep.csv").exists()


def test_ctrl_c_keeps_the_log_and_exits_130(tmp_path):
    from vservo.session import execute

    class Interrupting(StubExperiment):
        def build(self, cfg):
            setup = super().build(cfg)
            ctrl = ScriptedController(lambda t: [0.1, 0.0], fail_at_s=0.03, error=KeyboardInterrupt())
            setup.controller = ctrl
            return setup

    exp = Interrupting()
    o = execute(exp, exp.default_config(), tmp_path / "r", progress=False, echo=lambda s: None)
    assert o.exit_code == 130
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert s["status"] == "fault" and "RunInterrupted" in s["error"]
    assert o.result.log.n_rows == 30 and (tmp_path / "r" / "log.csv").exists()
    assert any(e["kind"] == "interrupted" for e in s["events"])


def test_out_holding_an_earlier_run_needs_force(tmp_path, capsys):
    out = tmp_path / "r"
    assert cli.main(["run", "stub-point-mass", "--out", str(out)]) == 0
    (out / "stale.png").write_text("old figure")
    assert cli.main(["run", "stub-point-mass", "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err
    assert cli.main(["run", "stub-point-mass", "--out", str(out), "--force"]) == 0
    assert not (out / "stale.png").exists() and (out / "summary.json").exists()


def test_sweep_exit_codes_count_refused_and_failed_points(tmp_path, capsys):
    # refused points and none failed: exit 3; any failed: exit 4; the counts are printed, every row finished
    out = tmp_path / "refused"
    assert cli.main(["sweep", "stub-point-mass", "--grid", "certified=true,false", "--workers", "1",
                     "--out", str(out)]) == 3
    assert "2 points: 0 failed, 1 refused by the certificate" in capsys.readouterr().out
    with (out / "sweep.csv").open(newline="") as fh:
        table = list(csv.DictReader(fh))
    assert [(r["state"], r["exit_code"], r["status"]) for r in table] == [("finished", "0", "ok"),
                                                                         ("finished", "3", "refused")]
    out = tmp_path / "mixed"
    assert cli.main(["sweep", "stub-point-mass", "--grid", "certified=true,false", "--grid", "fail_at_s=-1,0.03",
                     "--workers", "1", "--out", str(out)]) == 4
    text = capsys.readouterr().out
    assert "4 points: 1 failed, 2 refused by the certificate" in text and "TrackingLost" in text
    assert cli.main(["sweep", "stub-point-mass", "--grid", "controller.kp=2e-3,3e-3", "--workers", "1",
                     "--out", str(tmp_path / "ok")]) == 0


def test_sweep_interrupted_in_process_marks_every_point(tmp_path):
    # Ctrl-C in the calling thread during the second point of a serial sweep: that point is interrupted
    # (its log kept), the first is finished and the rest are "not run"; the table has every point
    from vservo.sweep import sweep

    class Interrupting(StubExperiment):
        name = "stub-interrupting"

        def build(self, cfg):
            setup = super().build(cfg)
            if cfg.seed == 2:
                setup.controller = ScriptedController(lambda t: [0.1, 0.0], fail_at_s=0.03,
                                                      error=KeyboardInterrupt())
            return setup

    experiment.register(Interrupting())
    rows = sweep("stub-interrupting", ["seed=1,2,3,4"], tmp_path / "sw", workers=1)
    assert [r["state"] for r in rows] == ["finished", "interrupted", "not run", "not run"]
    assert rows[1]["exit_code"] == 130 and rows[1]["error"].startswith("RunInterrupted")
    with (tmp_path / "sw" / "sweep.csv").open(newline="") as fh:
        table = list(csv.DictReader(fh))
    assert [r["state"] for r in table] == ["finished", "interrupted", "not run", "not run"]
    assert (tmp_path / "sw" / table[1]["dir"] / "log.csv").exists()
    assert not (tmp_path / "sw" / table[2]["dir"]).exists()


def test_sweep_csv_leads_with_the_grid_exit_state_and_key_metrics_rounded(tmp_path, capsys):
    from vservo.cli import main
    out = tmp_path / "sw"
    assert main(["sweep", "square", "--grid", "camera.rotation_error_deg=10,20", "--set", "duration_s=0.3",
                 "--no-plots", "--workers", "1", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "point  camera.rotation_error_deg  exit code  state" in printed     # the table of the points
    head = (out / "sweep.csv").read_text().splitlines()
    cols = head[0].split(",")
    assert cols[:5] == ["point", "camera.rotation_error_deg", "exit_code", "state", "status"]
    assert cols[5:7] == ["rise_time_s", "overshoot_pct"]                      # the experiment's headline
    row = dict(zip(cols, head[1].split(",")))
    assert row["camera_planar.theta_deg"] == "30.0"                           # not 29.999999999999993
    assert row["rise_time_s"] == ""                                           # no segment in 0.3 s: empty


def test_sweep_into_an_earlier_sweep_or_run_is_refused_unless_force(tmp_path, capsys):
    out = tmp_path / "sw"
    grid = ["sweep", "stub-point-mass", "--workers", "1", "--no-plots", "--out", str(out)]
    assert cli.main([*grid, "--grid", "controller.kp=2e-3,3e-3"]) == 0
    old_csv = (out / "sweep.csv").read_text()
    old_dirs = sorted(p.name for p in out.iterdir() if p.is_dir())
    capsys.readouterr()
    assert cli.main([*grid, "--grid", "controller.kp=2e-3,3e-3"]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "sweep.csv" in err and "--force" in err
    assert (out / "sweep.csv").read_text() == old_csv
    assert cli.main([*grid, "--grid", "duration_s=0.05"]) == 2            # other points: refused too
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == old_dirs
    assert cli.main([*grid, "--grid", "duration_s=0.05", "--force"]) == 0  # the earlier sweep is replaced
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == ["0000-duration_s=0.05"]
    with (out / "sweep.csv").open() as fh:
        assert len(list(csv.DictReader(fh))) == 1
    run = tmp_path / "r"
    assert cli.main(["run", "stub-point-mass", "--out", str(run)]) == 0
    assert cli.main(["sweep", "stub-point-mass", "--grid", "duration_s=0.05", "--workers", "1",
                     "--out", str(run)]) == 2
    assert not (run / "sweep.csv").exists()


def _with_closed_stdout(args, cwd):
    """``python -m vservo.cli ARGS`` whose standard output is a pipe nobody reads (``vservo ... | true``)."""
    import os
    import subprocess
    import sys

    r, w = os.pipe()
    os.close(r)
    try:
        p = subprocess.run([sys.executable, "-m", "vservo.cli", *args], stdout=w, stderr=subprocess.PIPE,
                           cwd=cwd, timeout=300)
    finally:
        os.close(w)
    return p.returncode, p.stderr.decode()


def test_a_closed_stdout_keeps_the_commands_exit_code(tmp_path):
    rc, err = _with_closed_stdout(["check", "square", "--set", "camera.fps=50"], tmp_path)
    assert rc == 3 and "Traceback" not in err and "Exception ignored" not in err      # refused by the certificate


class _LeftReader:
    """A standard output whose reader has left: every write and flush raises BrokenPipeError."""

    def write(self, text):
        raise BrokenPipeError(32, "Broken pipe")

    flush = write

    def fileno(self):
        import io
        raise io.UnsupportedOperation("fileno")


def test_a_reader_that_left_midway_keeps_the_runs_exit_code_and_files(tmp_path, monkeypatch):
    monkeypatch.setattr("sys.stdout", _LeftReader())
    assert cli.main(["run", "square", "--set", "camera.fps=50", "--out", str(tmp_path / "x")]) == 3  # refused
    assert json.loads((tmp_path / "x" / "summary.json").read_text())["status"] == "refused"
    assert cli.main(["run", "stub-point-mass", "--out", str(tmp_path / "ok")]) == 0   # it ran to its end
    assert json.loads((tmp_path / "ok" / "summary.json").read_text())["status"] == "ok"


def test_a_broken_pipe_outside_stdout_follows_the_unix_convention(monkeypatch, capsys):
    def broken(args):
        raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setitem(cli.COMMANDS, "list", broken)
    assert cli.main(["list"]) == 141 == cli.EXIT_BROKEN_PIPE                          # 128 + SIGPIPE
