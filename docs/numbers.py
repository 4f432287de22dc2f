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


# ----------------------------------------------------------------------------- circle from rest (seed 000's gains)
REST_ROWS = [
    ("as printed (Kp = 100, Kv = 500)", "vservo run circle --set start=rest"),
    ("swapped (Kp = 500, Kv = 100)", "vservo run circle --set start=rest --set controller.gain_reading=swapped"),
]


def measure_rest(scratch: Path) -> dict:
    from vservo.runlog import RunLog

    rows = []
    for label, cmd in REST_ROWS:
        s = run_summary(cmd, scratch)
        log = RunLog.from_csv(Path(s["_out"]) / "log.csv")
        t = log["t_s"]
        e = np.max(np.abs(np.stack([log["q1_ref"] - log["q1"], log["q2_ref"] - log["q2"]], axis=1)), axis=1)
        above = np.nonzero(e > 0.02)[0]
        within = float(t[above[-1] + 1]) if above.size and above[-1] + 1 < len(t) else None
        at = {f"{x:g}": float(e[np.searchsorted(t, x - 1e-9)]) for x in (1.0, 2.0)}
        rows.append({"label": label, "command": cmd, "_exit_code": s["_exit_code"], "within_0p02_rad_from_s": within,
                     "error_at_s_rad": at, "hold_last_4s_rad": float(np.max(e[t >= t[-1] - 4.0]))})
    return {"rows": rows}


def render_rest(d: dict) -> str:
    header = ["seed 000's gains, from rest", "command", "error at 1 s / 2 s [rad]",
              "within 0.02 rad from [s]", "largest error, last 4 s [rad]"]
    return table(header, [[r["label"], f"`{r['command']}`",
                           f"{sig(r['error_at_s_rad']['1'], 2)} / {sig(r['error_at_s_rad']['2'], 2)}",
                           sig(r["within_0p02_rad_from_s"], 2), sig(r["hold_last_4s_rad"], 2)]
                          for r in d["rows"]])


# ----------------------------------------------------------------------------- frame-rate limits (vservo check)
#: per latency in frames: the longest frame period [s] with every shorter one certified (found by
#: ``--scan``), and isolated certified periods beyond it; the commands below check both sides of each
CHECK_BOUNDARIES = {0: (11.7e-3, [12.0e-3]), 1: (4.8e-3, [5.0e-3]), 2: (3.0e-3, []), 3: (2.1e-3, [])}


def _check(fps: float, latency: int) -> int:
    return vservo(["check", "square", "--set", f"camera.fps={fps!r}", "--set", f"camera.latency_frames={latency}"])[0]


def measure_check(scratch: Path) -> dict:
    rows = []
    for latency, (p_max, isolated) in CHECK_BOUNDARIES.items():
        verdicts = {}
        for p in (p_max, p_max + 1e-4, *[x for q in isolated for x in (q, q + 1e-4)]):
            fps = 1.0 / round(p, 4)
            verdicts[f"{p * 1e3:.1f}"] = _check(fps, latency)
        rows.append({"latency_frames": latency, "longest_period_s": p_max, "isolated_periods_s": isolated,
                     "exit_codes": verdicts})
    default = vservo(["check", "square", "--set", "camera.rotation_error_deg=40"])[0]
    beyond = vservo(["check", "square", "--set", "camera.rotation_error_deg=40.5"])[0]
    from vservo import experiment as registry

    exp = registry.get("square")
    info = exp.certificate(exp.resolve_config(None, [])).info
    refused = exp.certificate(exp.resolve_config(None, ["camera.fps=250", "camera.latency_frames=2"]))
    return {"rows": rows, "rotation_error_deg": {"40": default, "40.5": beyond},
            "h_min_lyapunov_px_per_m": info["h_min_lyapunov_px_per_m"],
            "h_min_paper_worst_case_px_per_m": info["h_min_paper_worst_case_px_per_m"],
            "lyapunov_share_of_stable_plane": info["lyapunov_share_of_stable_plane"],
            "rho_250fps_2frames": refused.condition("sampled_data_stable").value}


def render_check(d: dict) -> str:
    header = ["latency [frames]", "certified for every frame period up to", "isolated certified periods",
              "`vservo check` exit codes (period [ms]: code)"]
    rows = []
    for r in d["rows"]:
        p = r["longest_period_s"]
        iso = ", ".join(f"{x * 1e3:.1f} ms ({1 / x:.1f} frames/s)" for x in r["isolated_periods_s"]) or "none"
        codes = ", ".join(f"{k}: {v}" for k, v in r["exit_codes"].items())
        rows.append([str(r["latency_frames"]), f"{p * 1e3:.1f} ms (from {1 / p:.1f} frames/s)", iso, codes])
    rot = d["rotation_error_deg"]
    return (f"With the paper's gains the Lyapunov conditions need h ≥ {d['h_min_lyapunov_px_per_m']:.0f} px/m for "
            f"the 3-RRR's square region ({d['h_min_paper_worst_case_px_per_m']:.0f} px/m in the paper's cruder "
            f"worst-case form), which is why the default camera has h = 1800 px/m; around the paper's gains they "
            f"certify {100 * d['lyapunov_share_of_stable_plane']:.0f} % of the stable k1 × k2 plane (k1, k2 ÷/× 100). "
            "What `vservo check square --set camera.fps=F --set camera.latency_frames=L` certifies at that scale "
            "(with the 1 ms exposure of 3 samples; stability is not monotonic in the frame period, so some longer "
            "periods pass again):\n\n" + table(header, rows) +
            f"\n\nAt 250 frames/s with 2 frames of latency the sampled loop's spectral radius is "
            f"{d['rho_250fps_2frames']:.3f} (refused). At 500 frames/s with one frame of latency a camera rotation "
            f"error of 40° gives exit {rot['40']} and 40.5° exit {rot['40.5']}.")


# ----------------------------------------------------------------------------- plant accuracy
def measure_plant(scratch: Path) -> dict:
    from robots import plant_accuracy as pa

    out = {}
    for h in (1e-4, 2.5e-4, 1 / 3 * 1e-3, 5e-4):
        out[f"{h * 1e3:.3g}"] = {"free_swing_rad": pa.free_swing(h).error, "closed_loop_rad": pa.closed_loop(h).error,
                                 "three_rrr_m": pa.three_rrr(h).error}
    return {"by_substep_ms": out}


def render_plant(d: dict) -> str:
    header = ["largest substep [ms]", "five-bar free swing, 2 s [rad]", "gravity-compensated closed loop, 1 s [rad]",
              "3-RRR, 2 s [mm]"]
    return table(header, [[("**1/3 (default)**" if k == "0.333" else k), sig(v["free_swing_rad"], 2),
                           sig(v["closed_loop_rad"], 2), sig(v["three_rrr_m"] * 1e3, 2)]
                          for k, v in d["by_substep_ms"].items()])


# ----------------------------------------------------------------------------- faults
FAULT_ROWS = [
    "vservo run square --set faults.salt_pepper=0.05",
    "vservo run square --set faults.drop_prob=0.9",
    "vservo run square --set faults.salt_pepper=0.05 --set controller.invalid_policy=brake",
    "vservo run square --set duration_s=2 --set faults.occlusion_start_s=0.3 --set faults.occlusion_duration_s=0.3",
    "vservo run square --set duration_s=2 --set faults.occlusion_start_s=0.3 --set faults.occlusion_duration_s=1",
]


def measure_faults(scratch: Path) -> dict:
    from vservo.runlog import RunLog

    rows = []
    for cmd in FAULT_ROWS:
        s = run_summary(cmd, scratch)
        log = RunLog.from_csv(Path(s["_out"]) / "log.csv")
        travel = float(np.max(np.hypot(log["x_m"] - log["x_m"][0], log["y_m"] - log["y_m"][0])))
        rows.append({"command": cmd, "_exit_code": s["_exit_code"], "error": (s.get("error") or "").split(":")[0],
                     "end_s": s["simulated_s"], "travel_m": travel})
    return {"rows": rows}


def render_faults(d: dict) -> str:
    header = ["command", "exit", "ends", "largest distance from the start [mm]"]
    return table(header, [[f"`{r['command']}`", str(r["_exit_code"]),
                           f"{r['error'] or 'completes'} at {sig(r['end_s'], 3)} s",
                           sig(r["travel_m"] * 1e3, 2)] for r in d["rows"]])


# ----------------------------------------------------------------------------- calibration from a recording
def measure_calibrate(scratch: Path) -> dict:
    run = scratch / "rec"
    code, _ = vservo(["run", "square", "--video", "--set", "duration_s=6", "--quiet", "--no-plots",
                      "--out", str(run)])
    toml = scratch / "cam.toml"
    code_cal, text = vservo(["calibrate", str(run / "camera_raw.avi"), str(run / "log.csv"), "--out", str(toml)])
    from experiments.calibrate import calibrate
    fit, problems = calibrate(run / "camera_raw.avi", run / "log.csv")
    return {"_exit_codes": [code, code_cal], "h_px_per_m": fit.h_px_per_m, "theta_deg": fit.theta_deg,
            "handedness": fit.handedness, "rms_px": fit.rms_px, "n_inliers": fit.n_inliers, "n_pairs": fit.n_pairs,
            "true_h_px_per_m": 1800.0, "true_theta_deg": 30.0}


def render_calibrate(d: dict) -> str:
    return (f"On a 6 s recording of `vservo run square --video --set duration_s=6`, `vservo calibrate` recovers "
            f"h = {d['h_px_per_m']:.2f} px/m (true {d['true_h_px_per_m']:g}), θ = {d['theta_deg']:.3f}° "
            f"(true {d['true_theta_deg']:g}°) and handedness {d['handedness']:+d}, with "
            f"{d['rms_px']:.3f} px RMS over {d['n_inliers']} of {d['n_pairs']} frames.")


# ----------------------------------------------------------------------------- the README's figures
FIGURES = {"square": ("vservo run square", ("image_trajectory.png", "features.png")),
           "circle": ("vservo run circle", ("joint_errors.png", "torques.png"))}


def measure_figures(scratch: Path) -> dict:
    """Run the commands with their plots and copy the README's PNGs into docs/figures/ (no README block)."""
    import shutil

    files = []
    for prefix, (cmd, names) in FIGURES.items():
        out = scratch / prefix
        vservo(cmd.split()[1:] + ["--quiet", "--out", str(out)])
        for name in names:
            dest = ROOT / "docs" / "figures" / f"{prefix}_{name}"
            shutil.copyfile(out / name, dest)
            files.append(str(dest.relative_to(ROOT)))
    return {"files": files}


def render_figures(d: dict) -> str:
    return ""   # the figures section has no README block: it only refreshes docs/figures/


# ----------------------------------------------------------------------------- speed (machine-dependent)
SPEED_REPEATS = 3


def measure_speed(scratch: Path) -> dict:
    """``vservo bench`` (the full suite) ``SPEED_REPEATS`` times, and once ``--quick``."""
    from experiments.benchmarks import suite

    runs = []
    for _ in range(SPEED_REPEATS):
        with contextlib.redirect_stdout(io.StringIO()):
            runs.append(suite.run())
    quick = suite.run(quick=True)

    def spread(get):
        vals = sorted(get(r) for r in runs)
        return {"median": vals[len(vals) // 2], "min": vals[0], "max": vals[-1]}
    pu = lambda k: (lambda r: r["per_update"][k])  # noqa: E731
    return {
        "repeats": SPEED_REPEATS, "machine": runs[0]["machine"],
        "reference_loop_ms": spread(lambda r: r["machine"]["reference_loop_ms"]["min"]),
        "square": spread(lambda r: r["square"]["realtime_factor"]),
        "square_quick": quick["square"]["realtime_factor"],
        "square_true_projection": spread(lambda r: r["square_no_render"]["realtime_factor"]),
        "square_fivebar": spread(lambda r: r["square_fivebar"]["realtime_factor"]),
        "circle": spread(lambda r: r["circle"]["realtime_factor"]),
        "ibvs_us": spread(pu("ibvs_us")), "ctc_us": spread(pu("ctc_us")),
        "render_track_128_us": spread(pu("render_track_128_us")),
        "track_128x128_fps": spread(lambda r: r["tracker"]["128x128"]["track_fps"]),
        "track_640x480_fps": spread(lambda r: r["tracker"]["640x480"]["track_fps"]),
        "gym_env_to_runner": spread(lambda r: r["gym"]["env_to_runner"]),
        "gym_async_steps_per_s": spread(lambda r: r["gym"]["vector"]["async_steps_per_s"]),
        "suite_s": spread(lambda r: r["suite_s"]),
    }


def render_speed(d: dict) -> str:
    m = d["machine"]
    rng = lambda x, f="{:.1f}": f"{f.format(x['median'])} ({f.format(x['min'])}–{f.format(x['max'])})"  # noqa: E731
    rows = [
        ["`square` real-time factor (1 kHz control, 500 frames/s rendered and tracked)", rng(d["square"]) + " ×",
         "≥ 20 ×"],
        ["`square` with `camera.render=false` (true projection)", rng(d["square_true_projection"]) + " ×", ""],
        ["`square-fivebar` real-time factor", rng(d["square_fivebar"]) + " ×", ""],
        ["`circle` real-time factor", rng(d["circle"]) + " ×", "≥ 30 ×"],
        ["IBVS-PID update (3-RRR, S and the torque map included)", rng(d["ibvs_us"]) + " µs", "≤ 15 µs"],
        ["CTC update (five-bar)", rng(d["ctc_us"]) + " µs", "≤ 25 µs"],
        ["render + track one 128×128 frame", rng(d["render_track_128_us"]) + " µs", "≤ 30 µs"],
        ["tracking a 128×128 FFV1 video (decoding apart)", rng(d["track_128x128_fps"], "{:,.0f}") + " frames/s",
         "≥ 10,000"],
        ["tracking a 640×480 FFV1 video (decoding apart)", rng(d["track_640x480_fps"], "{:,.0f}") + " frames/s",
         "≥ 2,000"],
        ["Gymnasium env against the runner, IBVS-PID at 1 ms", rng(d["gym_env_to_runner"], "{:.2f}") + " ×",
         "≤ 1.2 ×"],
        ["async vector env, 2 workers", rng(d["gym_async_steps_per_s"], "{:,.0f}") + " steps/s", ""],
    ]
    head = (f"On {m['cpu']} ({m['cores']} cores), Python {m['python']}, numpy {m['numpy']}, pymunk {m['pymunk']}, "
            f"OpenCV {m['opencv']}: the median of {d['repeats']} full suites (range in brackets), the "
            f"reference loop at {d['reference_loop_ms']['min']:.0f}–{d['reference_loop_ms']['max']:.0f} ms. "
            f"`--quick` (fewer, shorter runs) gave {d['square_quick']:.1f} × for `square`: a rough figure, "
            "not the one above.\n\n")
    return head + table(["quantity", "measured", "target"], rows)


# ----------------------------------------------------------------------------- machine


def machine() -> dict:
    """The machine the figures were measured on (the benchmarks' own description of it)."""
    from experiments.benchmarks.suite import machine as bench_machine

    return bench_machine()


# ----------------------------------------------------------------------------- the driver
SECTIONS = {name[len("measure_"):]: fn for name, fn in list(globals().items()) if name.startswith("measure_")}
_BLOCK = re.compile(r"<!-- numbers:(?P<name>[\w-]+) -->\n(?P<body>(?:.*?\n)?)<!-- /numbers:(?P=name) -->", re.S)


def render(name: str, data: dict) -> str:
    return globals()[f"render_{name}"](data[name])


def rewrite(text: str, data: dict) -> str:
    """``text`` with every generated block replaced by its rendering from ``data``."""
    def sub(m: re.Match) -> str:
        name = m.group("name")
        if name not in data:
            return m.group(0)
        return f"<!-- numbers:{name} -->\n{render(name, data)}\n<!-- /numbers:{name} -->"
    return _BLOCK.sub(sub, text)


def blocks(text: str) -> dict[str, str]:
    return {m.group("name"): m.group("body").removesuffix("\n") for m in _BLOCK.finditer(text)}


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
