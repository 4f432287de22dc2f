"""docs/extending.md's examples, installed as an external package with its own entry points.

The code blocks marked ``# file: NAME`` are written to a temporary folder with a
``*.dist-info`` (METADATA and entry_points.txt from the page's pyproject.toml),
which ``importlib.metadata`` finds on ``sys.path``; the CLI then runs in a
subprocess with that folder on ``PYTHONPATH``.
"""

import json
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "extending.md"


def _files() -> dict[str, str]:
    blocks = re.findall(r"```(?:python|toml)\n(# file: (\S+)\n.*?)```", DOC.read_text(encoding="utf-8"), re.S)
    return {name: text for text, name in blocks}


@pytest.fixture(scope="module")
def package(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("external")
    files = _files()
    assert {"vservo_twolink.py", "vservo_cartpd.py", "vservo_hold.py", "pyproject.toml"} <= set(files)
    for name, text in files.items():
        if name.endswith(".py"):
            (d / name).write_text(text, encoding="utf-8")
    project = tomllib.loads(files["pyproject.toml"])["project"]
    info = d / f"{project['name'].replace('-', '_')}-{project['version']}.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {project['name']}\nVersion: {project['version']}\n")
    lines = []
    for group, eps in project["entry-points"].items():
        lines += [f"[{group}]", *[f"{k} = {v}" for k, v in eps.items()], ""]
    (info / "entry_points.txt").write_text("\n".join(lines))
    return d


def _vservo(package: Path, tmp: Path, *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(package), str(ROOT)]))
    return subprocess.run([sys.executable, "-m", "vservo", *args], cwd=tmp, env=env, capture_output=True,
                          text=True, timeout=900)


def _run(package, tmp, name, *sets):
    out = tmp / "-".join([name, *(s.split("=")[-1] for s in sets)])
    args = ["run", name, "--out", str(out), "--no-plots", "--quiet"]
    for s in sets:
        args += ["--set", s]
    p = _vservo(package, tmp, *args)
    assert p.returncode == 0, p.stdout + p.stderr
    return json.loads((out / "summary.json").read_text())


def test_list_shows_the_external_components(package, tmp_path):
    p = _vservo(package, tmp_path, "list")
    assert p.returncode == 0, p.stderr
    for name in ("two_link", "cartesian_pd", "hold", "three_rrr", "ibvs_pid"):
        assert re.search(rf"^\s*{name}\s", p.stdout, re.M), p.stdout
    assert "unavailable" not in p.stdout


def test_external_robot_passes_the_contract(package):
    code = ("import warnings, vservo_twolink as t, vservo.contracts as c; warnings.simplefilter('error');"
            "c.check_robot(t.two_link()); print('ok')")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(package), str(ROOT)]))
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0 and p.stdout.strip() == "ok", p.stderr


def test_square_on_the_two_link_arm_under_ibvs_pid(package, tmp_path):
    s = _run(package, tmp_path, "square", "robot.kind=two_link", "duration_s=3", "camera.render=false")
    assert s["robot"] == "two_link" and s["controller"] == "ibvs_pid" and s["status"] == "ok"
    assert s["certified"] is True
    assert s["steady_state_error_px"] < 1.0  # [px]: the law settles on each corner of the square


def test_square_under_the_cartesian_pd(package, tmp_path):
    s = _run(package, tmp_path, "square", "controller.law=cartesian_pd", "duration_s=3")
    assert s["controller"] == "cartesian_pd" and s["robot"] == "three_rrr" and s["status"] == "ok"
    assert s["certified"] is None
    assert s["steady_state_error_px"] < 1.0  # [px]
    s = _run(package, tmp_path, "square", "robot.kind=two_link", "controller.law=cartesian_pd", "controller.kd=8",
             "duration_s=3")
    assert s["robot"] == "two_link" and s["steady_state_error_px"] < 1.0


def test_a_key_of_another_law_is_refused(package, tmp_path):
    p = _vservo(package, tmp_path, "run", "square", "--set", "controller.law=cartesian_pd", "--set",
                "controller.k3=0", "--out", str(tmp_path / "x"))
    assert p.returncode == 2 and "controller.k3" in p.stderr


def test_external_experiment(package, tmp_path):
    s = _run(package, tmp_path, "hold", "duration_s=2")
    assert s["robot"] == "two_link" and s["final_error_rad"] < 1e-3  # [rad]
