"""Every number the README states, measured by running the commands it shows.

::

    python -m docs.numbers              # measure everything, write docs/numbers.json, rewrite README's tables
    python -m docs.numbers --only square,circle
    python -m docs.numbers --check      # README's tables are the rendering of docs/numbers.json (exit 1 if not)

The README's generated parts sit between ``<!-- numbers:NAME -->`` and
``<!-- /numbers:NAME -->``; everything else in it is prose.  Each section is a
function ``measure_NAME() -> dict`` (the figures, JSON-able) and a function
``render_NAME(data) -> str`` (the Markdown shown).  The simulated figures are
deterministic (seed 0), so ``tests/test_readme_numbers.py`` re-measures them
and checks the README within the rounding shown; the speed figures depend on
the machine, so they are stated with the machine and the spread over repeats.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import os
import platform
import re
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
DATA = Path(__file__).resolve().parent / "numbers.json"


# ----------------------------------------------------------------------------- running commands
def vservo(args: list[str]) -> tuple[int, str]:
    """Run ``vservo ARGS`` in this process; returns (exit code, stdout)."""
    from vservo.cli import main

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(io.StringIO()):
        code = main(args)
    return code, buf.getvalue()


def run_summary(command: str, scratch: Path) -> dict:
    """``summary.json`` of ``vservo run ...`` as the README writes it (into a scratch directory)."""
    args = command.split()[1:]
    out = scratch / f"run{len(list(scratch.iterdir()))}"
    code, _ = vservo(args + ["--quiet", "--no-plots", "--out", str(out)])
    summary = json.loads((out / "summary.json").read_text())
    summary["_exit_code"] = code
    summary["_out"] = str(out)
    return summary


# ----------------------------------------------------------------------------- formatting
def sig(x: Any, digits: int = 2) -> str:
    """``x`` with ``digits`` significant digits; None/NaN → "never" (a time not reached)."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "never"
    if isinstance(x, (list, tuple)):
        return " / ".join(sig(v, digits) for v in x)
    x = float(x)
    if x == 0.0:
        return "0"
    e = math.floor(math.log10(abs(x)))
    if -3 <= e < 5:
        return f"{x:.{max(0, digits - 1 - e)}f}"
    return f"{x:.{digits - 1}e}"


def table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


# ----------------------------------------------------------------------------- square (seed 001)
SQUARE_ROWS = [
    "vservo run square",
    "vservo run square --set controller.k3=0",
    "vservo run square --set robot.disturbance=true --set controller.k3=0",
    "vservo run square --set robot.disturbance=true",
    "vservo run square --set robot.disturbance=true --set controller.k3=1e-6",
    "vservo run square-fivebar",
]


def measure_square(scratch: Path) -> dict:
    rows = []
    for cmd in SQUARE_ROWS:
        s = run_summary(cmd, scratch)
        rows.append({"command": cmd, **{k: s.get(k) for k in (
            "_exit_code", "rise_time_s", "overshoot_pct", "settling_time_s", "steady_state_error_px",
            "max_abs_torque_Nm")}})
    return {"rows": rows}


def render_square(data: dict) -> str:
    header = ["command", "rise 10→90 % [s]", "overshoot [%]", "settling 2 % [s]", "steady-state error [px]",
              "max \\|τ\\| [N·m]"]
    return table(header, [[f"`{r['command']}`", sig(r["rise_time_s"], 2), sig(r["overshoot_pct"], 2),
                           sig(r["settling_time_s"], 2), sig(r["steady_state_error_px"], 2),
                           sig(r["max_abs_torque_Nm"], 2)] for r in data["rows"]])


# ----------------------------------------------------------------------------- transient after a switch
def measure_transient(scratch: Path) -> dict:
    """How far the loop lags the prefiltered reference after a switch (the default square run)."""
    from vservo.runlog import RunLog

    s = run_summary("vservo run square", scratch)
    log = RunLog.from_csv(Path(s["_out"]) / "log.csv")
    t = log["t_s"]
    e = np.hypot(log["u_ref_px"] - log["u_px"], log["v_ref_px"] - log["v_px"])
    # switches: where the raw square level changes, i.e. the prefiltered reference starts to move fast
    ref = np.hypot(np.gradient(log["u_ref_px"], t), np.gradient(log["v_ref_px"], t))
    starts = np.nonzero((ref[1:] > 50.0) & (ref[:-1] <= 50.0))[0] + 1
    peaks, peak_t, lags, under = [], [], [], []
    ends = [*starts[1:], len(t)]
    for k, k_end in zip(starts, ends):
        w = slice(k, k_end)
        i = int(np.argmax(e[w]))
        peaks.append(float(e[w][i]))
        peak_t.append(float(t[w][i] - t[k]))
        above = np.nonzero(e[w] > 0.1)[0]
        under.append(float(t[w][above[-1] + 1] - t[k]) if above.size and above[-1] + 1 < len(e[w]) else None)
        # lag: the delay that best aligns the measured feature with the reference on the axis that moves
        ax = "u" if np.ptp(log["u_ref_px"][w]) > np.ptp(log["v_ref_px"][w]) else "v"
        y, yr = log[f"{ax}_px"][w][:300], log[f"{ax}_ref_px"][w][:300]
        best = min(range(0, 40), key=lambda d: float(np.mean((y[d:] - yr[: len(yr) - d]) ** 2)))
        lags.append(best * 1e-3)
    settled = [x for x in under if x is not None]
    return {"switches": len(starts), "peak_error_px": [min(peaks), max(peaks)],
            "peak_after_s": [min(peak_t), max(peak_t)], "lag_s": [min(lags), max(lags)],
            "within_0p1_px_after_s": [min(settled), max(settled)] if settled else None,
            "never_within_0p1_px": len(under) - len(settled)}


def render_transient(d: dict) -> str:
    text = (f"After each of the {d['switches']} switches of the default run, the error to the prefiltered "
            f"reference peaks at {sig(d['peak_error_px'][0], 2)}–{sig(d['peak_error_px'][1], 2)} px, "
            f"{sig(d['peak_after_s'][0] * 1e3, 2)}–{sig(d['peak_after_s'][1] * 1e3, 2)} ms after the switch "
            f"(the measured feature lags the reference by {sig(d['lag_s'][0] * 1e3, 1)}–"
            f"{sig(d['lag_s'][1] * 1e3, 1)} ms)")
    w = d["within_0p1_px_after_s"]
    if w:
        text += f", and is back within 0.1 px {sig(w[0] * 1e3, 2)}–{sig(w[1] * 1e3, 2)} ms after it"
    if d["never_within_0p1_px"]:
        text += f"; {d['never_within_0p1_px']} of the segments never come back within 0.1 px"
    return text + "."


# ----------------------------------------------------------------------------- circle (seed 000)
CIRCLE_COLUMNS = [
    ("period 4 s", "vservo run circle"),
    ("period 8 s", "vservo run circle --set trajectory.period_s=8 --set duration_s=16"),
]


def measure_circle(scratch: Path) -> dict:
    cols = []
    for label, cmd in CIRCLE_COLUMNS:
        s = run_summary(cmd, scratch)
        cols.append({"label": label, "command": cmd, **{k: s.get(k) for k in (
            "_exit_code", "max_joint_error_rad", "max_joint_velocity_error_rad_s", "max_abs_torque_Nm",
            "max_path_error_m")}})
    return {"columns": cols}


def render_circle(d: dict) -> str:
    cols = d["columns"]
    header = ["", "paper (simulation, Figs. 8–10)", *[f"ours, {c['label']}" for c in cols]]
    rows = [
        ["max joint error [rad]", "0.014", *[sig(c["max_joint_error_rad"], 2) for c in cols]],
        ["max joint velocity error [rad/s]", "0.008", *[sig(c["max_joint_velocity_error_rad_s"], 2) for c in cols]],
        ["max \\|τ\\| [N·m]", "≈ 0.4 / 0.4", *[sig(c["max_abs_torque_Nm"], 2) for c in cols]],
        ["max distance from the circle [mm]", "—", *[sig(c["max_path_error_m"] * 1e3, 2) for c in cols]],
    ]
    return table(header, rows)


# ----------------------------------------------------------------------------- machine
def machine() -> dict:
    import numba
    import pymunk

    cpu = ""
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    return {"cpu": cpu or platform.processor(), "cores": os.cpu_count(), "python": platform.python_version(),
            "numpy": np.__version__, "pymunk": pymunk.version, "numba": numba.__version__}


# ----------------------------------------------------------------------------- the driver
SECTIONS = {name[len("measure_"):]: fn for name, fn in list(globals().items()) if name.startswith("measure_")}
_BLOCK = re.compile(r"(<!-- numbers:(?P<name>[\w-]+) -->\n)(?P<body>.*?)(\n<!-- /numbers:(?P=name) -->)", re.S)


def render(name: str, data: dict) -> str:
    return globals()[f"render_{name}"](data[name])


def rewrite(text: str, data: dict) -> str:
    """``text`` with every generated block replaced by its rendering from ``data``."""
    def sub(m: re.Match) -> str:
        name = m.group("name")
        if name not in data:
            return m.group(0)
        return m.group(1) + render(name, data) + m.group(4)
    return _BLOCK.sub(sub, text)


def blocks(text: str) -> dict[str, str]:
    return {m.group("name"): m.group("body") for m in _BLOCK.finditer(text)}


def measure(names: list[str]) -> dict:
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            print(f"measuring {name} ...", file=sys.stderr)
            scratch = Path(tmp) / name
            scratch.mkdir()
            out[name] = SECTIONS[name](scratch)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m docs.numbers", description=__doc__.split("\n\n")[0])
    p.add_argument("--only", help="comma-separated sections (default: all): " + ", ".join(SECTIONS))
    p.add_argument("--check", action="store_true", help="compare README with docs/numbers.json only")
    args = p.parse_args(argv)
    data = json.loads(DATA.read_text()) if DATA.exists() else {}
    text = README.read_text()
    if args.check:
        new = rewrite(text, data)
        if new != text:
            print("README.md differs from the rendering of docs/numbers.json: run python -m docs.numbers")
            return 1
        print("README.md matches docs/numbers.json")
        return 0
    names = args.only.split(",") if args.only else list(SECTIONS)
    unknown = [n for n in names if n not in SECTIONS]
    if unknown:
        p.error(f"unknown section(s) {unknown}: expected some of {', '.join(SECTIONS)}")
    data.update(measure(names))
    data["machine"] = machine()
    tmp = DATA.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    os.replace(tmp, DATA)
    README.write_text(rewrite(text, data))
    print(f"wrote {DATA.relative_to(ROOT)} and README.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
