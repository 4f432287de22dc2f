"""Nothing lost, nothing shared: unique run directories, and Ctrl-C (SIGINT) at random moments to ``run``,
``sweep`` (process pool, process group, Dask LocalCluster) and ``replay``: the exit code, every file left
complete (JSON parses, CSV rows whole), finished points kept."""

from __future__ import annotations

import csv
import json
import os
import random
import re
import signal
import subprocess
import sys
import threading
import time
import tomllib
from pathlib import Path

import pytest

from vservo.session import default_out_dir

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
STATES = {"finished", "interrupted", "not run"}


def _cli(args, cwd, **kw):
    return subprocess.Popen([sys.executable, "-m", "vservo.cli", *args], cwd=cwd, env=ENV, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, **kw)


def _csv_rows(path: Path) -> list[list[str]]:
    """Every row of a CSV file, checked complete: as many fields as the header."""
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows, f"{path} is empty"
    assert all(len(r) == len(rows[0]) for r in rows[1:]), f"{path} has an incomplete row"
    return rows


def _check_run_dir(d: Path) -> dict | None:
    """A run directory left by an interrupted or finished run: every file in it whole; the summary."""
    names = {p.name for p in d.iterdir()}
    assert not [n for n in names if n.endswith(".tmp")], names  # no half-written file left behind
    if "config.toml" in names:
        tomllib.loads((d / "config.toml").read_text())
    for name in ("log.csv", "events.csv", "features.csv", "controller_log.csv"):
        if name in names:
            rows = _csv_rows(d / name)
            if name in ("log.csv", "controller_log.csv"):
                for r in rows[1:]:
                    [float(v) for v in r]
    return json.loads((d / "summary.json").read_text()) if "summary.json" in names else None


def _wait_for(path: Path, timeout_s: float = 120.0) -> None:
    t0 = time.monotonic()
    while not path.exists():
        assert time.monotonic() - t0 < timeout_s, f"{path} never appeared"
        time.sleep(0.02)


# ----------------------------------------------------------------------------- run directories


def test_default_run_dirs_are_created_unique_across_threads(tmp_path):
    made: list[Path] = []
    lock = threading.Lock()

    def worker():
        for _ in range(25):
            d = default_out_dir("square", root=tmp_path)
            with lock:
                made.append(d)

    threads = [threading.Thread(target=worker) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(made) == 200 and len(set(made)) == 200 and all(d.is_dir() for d in made)
    assert all(re.fullmatch(r"square-\d{8}-\d{6}-\d{6}(-\d+)?", d.name) for d in made)  # µs, then a counter


@pytest.mark.parametrize("n", [2, 4])
def test_simultaneous_runs_without_out_get_distinct_complete_directories(tmp_path, n):
    procs = [_cli(["run", "square", "--quiet", "--no-plots", "--set", "duration_s=0.05",
                   "--set", "camera.render=false", "--set", f"seed={i}"], cwd=tmp_path) for i in range(n)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0] * n, [e[-500:] for _, e in outs]
    dirs = [next(line.split("results in ", 1)[1] for line in o.splitlines() if "results in" in line)
            for o, _ in outs]
    assert len(set(dirs)) == n and len(list((tmp_path / "runs").iterdir())) == n
    for d in dirs:
        s = _check_run_dir(tmp_path / d)
        assert s["status"] == "ok" and s["control_ticks"] == 51
        assert {"config.toml", "summary.json", "log.csv", "events.csv"} <= {p.name for p in (tmp_path / d).iterdir()}
    assert sorted(json.loads((tmp_path / d / "summary.json").read_text())["seed"] for d in dirs) == list(range(n))


# ----------------------------------------------------------------------------- SIGINT to run / replay


@pytest.mark.parametrize("trial", range(3))
def test_sigint_to_run_at_a_random_moment(tmp_path, trial):
    rnd = random.Random(1000 + trial)
    out = tmp_path / "r"
    p = _cli(["run", "square", "--quiet", "--out", str(out), "--set", "duration_s=20"], cwd=tmp_path)
    if trial == 0:
        time.sleep(rnd.uniform(0.2, 4.0))  # anywhere: imports, configuration, the loop
    else:
        _wait_for(out / "config.toml")    # written just before the loop starts
        time.sleep(rnd.uniform(0.0, 1.0))
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    if p.returncode == -signal.SIGINT:  # still importing numpy/scipy: Python itself dies of the signal
        assert not out.exists() and trial == 0  # (a shell reports 130); nothing was written
        return
    assert p.returncode in (0, 130), err[-2000:]
    assert "Traceback" not in err
    if not out.exists():  # stopped before anything was written: no empty directory is left
        assert p.returncode == 130
        return
    s = _check_run_dir(out)
    if p.returncode == 130 and s is not None and s["status"] == "fault":
        assert s["error"].startswith("RunInterrupted") and s["events"][-1]["kind"] == "interrupted"
        assert len(_csv_rows(out / "log.csv")) - 1 == s["control_ticks"]  # every tick up to the stop
    if trial > 0:
        assert s is not None and p.returncode == 130  # interrupted in the loop: log and summary kept


def test_sigint_to_replay_at_a_random_moment(tmp_path):
    from vservo import experiment
    from vservo.session import execute
    exp = experiment.get("square")
    cfg = exp.resolve_config(None, ["duration_s=2"])
    execute(exp, cfg, tmp_path / "rec", video=True, progress=False, plots=False, echo=lambda s: None)
    video = tmp_path / "rec" / "camera_raw.avi"
    assert video.exists()
    rnd = random.Random(7)
    codes = []
    for k in range(3):
        out = tmp_path / f"replay{k}"
        p = _cli(["replay", str(video), "--out", str(out), "--set", "controller.robot=three_rrr"], cwd=tmp_path)
        time.sleep(rnd.uniform(0.5, 6.0))
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=120)
        codes.append(p.returncode)
        if p.returncode == -signal.SIGINT:
            # still importing numpy/scipy (see the run test): nothing written; or already exiting after a
            # complete replay (the signal ended the interpreter's shutdown): everything there and whole
            s = _check_run_dir(out) if out.exists() and any(out.iterdir()) else None
            if s is not None:
                assert all((out / f).exists() for f in s["files"])
            continue
        assert p.returncode in (0, 130) and "Traceback" not in err, err[-2000:]
        if out.exists():
            s = _check_run_dir(out)
            if s is not None:  # the summary is written last: everything it lists is there and whole
                assert all((out / f).exists() for f in s["files"])
            elif p.returncode == 0:
                pytest.fail("replay exited 0 without a summary")


# ----------------------------------------------------------------------------- SIGINT to sweep


SWEEP = ["sweep", "square", "--grid", "seed=0,1,2,3,4,5,6,7", "--grid", "controller.k3=0,5.73e-8",
         "--set", "duration_s=1", "--set", "camera.render=false", "--no-plots"]


def _interrupt_sweep(tmp_path, extra, to_group=False):
    """Start a 16-point sweep, SIGINT it once a point has finished; returns (rc, stop time [s], rows)."""
    out = tmp_path / "sw"
    p = _cli([*SWEEP, "--out", str(out), *extra], cwd=tmp_path, start_new_session=to_group)
    t0 = time.monotonic()
    while True:  # until the table shows a finished point
        assert p.poll() is None, p.communicate()[1][-2000:]
        assert time.monotonic() - t0 < 240
        if (out / "sweep.csv").exists():
            with (out / "sweep.csv").open(newline="") as fh:
                if any(r["state"] == "finished" for r in csv.DictReader(fh)):
                    break
        time.sleep(0.05)
    t_sig = time.monotonic()
    if to_group:
        os.killpg(p.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the sweep and its workers
    else:
        p.send_signal(signal.SIGINT)
    o, err = p.communicate(timeout=120)
    stop_s = time.monotonic() - t_sig
    rows = _csv_rows(out / "sweep.csv")
    table = [dict(zip(rows[0], r)) for r in rows[1:]]
    assert "Traceback" not in err, err[-2000:]
    return p.returncode, stop_s, table, out, o


def _check_sweep_table(table, out):
    assert [int(r["point"]) for r in table] == list(range(16))
    assert {r["state"] for r in table} <= STATES
    finished = [r for r in table if r["state"] == "finished"]
    assert finished and len(finished) < 16
    for r in table:
        d = out / r["dir"]
        s = _check_run_dir(d) if d.exists() else None
        if r["state"] == "finished":  # nothing finished is lost
            assert s is not None and s["status"] == r["status"] == "ok" and r["exit_code"] == "0"
        elif r["state"] == "interrupted" and s is not None:
            assert s["error"].startswith("RunInterrupted")
        elif r["state"] == "not run":
            assert s is None


@pytest.mark.parametrize("to_group", [False, True], ids=["sigint-to-sweep", "sigint-to-process-group"])
def test_sigint_stops_a_process_pool_sweep_within_5_s_and_keeps_finished_points(tmp_path, to_group):
    rc, stop_s, table, out, stdout = _interrupt_sweep(tmp_path, ["--workers", "2"], to_group)
    assert rc == 130 and stop_s < 5.0, stop_s
    _check_sweep_table(table, out)
    assert "interrupted:" in stdout and "not run" in stdout


def test_sigint_stops_a_dask_sweep_and_keeps_finished_points(tmp_path):
    distributed = pytest.importorskip("distributed")
    # the workers are threads of this process, reached over TCP by the sweep's own process
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, protocol="tcp",
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        rc, stop_s, table, out, stdout = _interrupt_sweep(tmp_path, ["--scheduler", cluster.scheduler_address])
    assert rc == 130 and stop_s < 5.0, stop_s
    _check_sweep_table(table, out)
