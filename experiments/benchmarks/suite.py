"""``vservo bench``: real-time factors, per-update costs, tracker throughput and plant accuracy.

Every figure is the median of repeated measurements (``quick``: fewer repeats,
shorter runs) and the machine is described in the output.  The real-time
factor (simulated seconds per wall second) is measured as issue 7 asks: build
the experiment (``experiment.get(name).build(cfg)``, not timed; reported as
``build_s``) and time :func:`vservo.loop.run_loop` only — no plots, no run
directory — after one untimed warm-up run of the case (``warmup_s``: numba
loading its cached kernels and other one-off costs).  The per-update figures reuse the package benchmarks
(:mod:`experiments.benchmarks.bench_robots`, :mod:`experiments.benchmarks.bench_control`,
:mod:`experiments.benchmarks.bench_camera`); the accuracy figures repeat the robots tests'
comparisons of the pymunk plants against the analytic models
(:mod:`robots.reference`) at the plants' default settings.  The Gymnasium
figures (:mod:`experiments.benchmarks.bench_gym`, with the ``gym`` extra) compare
stepping ``vservo/Square-v0`` with the IBVS-PID policy at 1 ms against the
runner, and measure the async vector environment's throughput.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from experiments.benchmarks import bench_camera, bench_control, bench_gym, bench_robots

#: the targets, set on the 2-core machine where the reference loop took about 19 ms
TARGETS = {"square.realtime_factor": (">=", 20.0), "circle.realtime_factor": (">=", 30.0),
           "plant_us_per_ms": ("<=", 30.0), "terms_us": ("<=", 20.0), "ibvs_us": ("<=", 15.0),
           "ctc_us": ("<=", 25.0), "render_track_128_us": ("<=", 30.0), "track_128x128_fps": (">=", 10000.0),
           "track_640x480_fps": (">=", 2000.0), "gym.env_to_runner": ("<=", 1.2)}

REALTIME_CASES = (("square", "square", ()), ("square_no_render", "square", ("camera.render=false",)),
                  ("square_fivebar", "square-fivebar", ()), ("circle", "circle", ()))


# ----------------------------------------------------------------------------- machine
def machine() -> dict:
    """CPU model, cores and the versions that matter for the figures."""
    import cv2
    import pymunk
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:  # pragma: no cover - not Linux
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform(),
            "python": platform.python_version(), "numpy": np.__version__, "pymunk": pymunk.version,
            "opencv": cv2.__version__, "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE")}


# ----------------------------------------------------------------------------- machine speed
def reference_loop_ms() -> float:
    """Wall time [ms] of a fixed pure-Python loop (300,000 ``math.sin`` additions).

    A shared machine's speed drifts from minute to minute, and machines differ
    (on the 2-core machine the targets were set on, this loop took about 19 ms
    when it was quiet and up to about 32 ms when it was not); the suite times
    it before each real-time case, so that a slow figure can be told from a
    slow moment or a slow machine.
    """
    import math
    t0 = time.perf_counter()
    acc = 0.0
    for i in range(300_000):
        acc += math.sin(i * 1e-3)
    return (time.perf_counter() - t0) * 1e3


# ----------------------------------------------------------------------------- real time
def realtime(name: str, sets=(), duration_s: float = 2.0, repeats: int = 3) -> dict:
    """Median real-time factor of ``run_loop`` for the experiment ``name`` with ``--set`` items."""
    from vservo import experiment
    from vservo.loop import run_loop
    exp = experiment.get(name)
    cfg = exp.resolve_config(None, [f"duration_s={duration_s:g}", *sets])
    factors, walls, builds = [], [], []
    # one untimed run first: it pays the one-off costs (numba loading its cached kernels, first
    # allocations), reported as warmup_s; the repeats measure the steady state
    setup = exp.build(cfg)
    t0 = time.perf_counter()
    run_loop(setup.plant, setup.controller, setup.sensor, setup.options, np.random.default_rng(setup.seed),
             q0=setup.q0, qd0=setup.qd0)
    warmup = time.perf_counter() - t0
    for _ in range(repeats):
        t0 = time.perf_counter()
        setup = exp.build(cfg)
        t1 = time.perf_counter()
        res = run_loop(setup.plant, setup.controller, setup.sensor, setup.options,
                       np.random.default_rng(setup.seed), q0=setup.q0, qd0=setup.qd0)
        wall = time.perf_counter() - t1
        if res.error is not None:
            raise RuntimeError(f"benchmark run of {name} {list(sets)} failed: {res.error}")
        factors.append(res.sim_s / wall)
        walls.append(wall)
        builds.append(t1 - t0)
    return {"realtime_factor": statistics.median(factors), "us_per_sim_ms": 1e3 / statistics.median(factors),
            "wall_s": statistics.median(walls), "sim_s": duration_s, "build_s": statistics.median(builds),
            "warmup_s": warmup,
            "repeats": repeats, "sets": list(sets), "all_factors": factors}


# ----------------------------------------------------------------------------- per update
def scene_frame_us(repeats: int = 3, duration_s: float = 0.4) -> dict:
    """µs per frame of the ``square`` camera at its defaults (3 blur samples, links drawn):
    render, track and the whole capture, replayed on positions recorded from a short run."""
    from vservo import experiment
    from vservo.loop import run_loop
    exp = experiment.get("square")
    setup = exp.build(exp.resolve_config(None, [f"duration_s={duration_s:g}"]))
    scene, rec = setup.sensor, []
    inner = scene.sensor
    capture = scene.capture

    def recording(t, P):
        rec.append((t, np.array(P), setup.plant.link_segments()))
        return capture(t, P)
    scene.capture = recording
    run_loop(setup.plant, setup.controller, scene, setup.options, np.random.default_rng(0), q0=setup.q0)
    scene.capture = capture
    from camera import Tracker
    ren, tr = inner.renderer, Tracker(inner.tracker.params)   # its own tracker: the sensor's keeps its ROI
    frames = [ren.render(P, links_W=L).copy() for _, P, L in rec]
    clock = time.perf_counter
    tr.reset()
    inner.reset(np.random.default_rng(0))
    times: dict[str, list] = {"render": [], "track": [], "links": [], "capture": []}
    chunk = max(1, min(50, len(rec)))
    for _ in range(repeats):   # interleaved chunks: drift of a shared machine hits all figures alike
        for c in range(0, len(rec), chunk):
            part = rec[c:c + chunk]
            t0 = clock()
            for _, P, L in part:
                ren.render(P, links_W=L)
            t1 = clock()
            for f in frames[c:c + chunk]:
                tr.track(f)
            t2 = clock()
            for _ in part:
                setup.plant.link_segments()
            t3 = clock()
            for t, P, L in part:
                inner.links_W = L
                inner.capture(t, P)
            t4 = clock()
            for key, dt in zip(times, (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
                times[key].append(dt / len(part) * 1e6)
    render, track, links, total = (statistics.median(times[k]) for k in times)
    return {"render_us": render, "track_us": track, "link_segments_us": links, "capture_us": total + links,
            "frames": len(rec)}


def per_update(size: dict) -> dict:
    """µs per plant step (per simulated ms), model terms, controller updates, render and track."""
    reps = size["repeats"]
    rob = bench_robots.run(repeats=reps)
    ctl = bench_control.run(repeats=reps, n=size["updates"])
    out = {"plant_us_per_ms": {"five_bar": rob["five_bar_plant_us_per_ms"],
                               "three_rrr": rob["three_rrr_plant_us_per_ms"]},
           "terms_us": {"five_bar": rob["five_bar_terms_us"], "three_rrr": rob["three_rrr_terms_us"]},
           "three_rrr_S_us": rob["three_rrr_S_us"],
           "ibvs_us": ctl.get("ibvs_us_three_rrr", ctl["ibvs_us_standin"]),
           "ctc_us": ctl.get("ctc_us_five_bar", ctl["ctc_us_standin"]),
           "torque_map_us": ctl["torque_map_us"]}
    n = size["frames"]
    both, rend, track = (statistics.median(x) for x in zip(*[bench_camera._render_track_us(
        n, chunk=min(200, n)) for _ in range(reps)]))
    out.update(render_track_128_us=both, render_128_us=rend, track_128_us=track,
               square_frame=scene_frame_us(repeats=reps, duration_s=size["frame_run_s"]))
    return out


# ----------------------------------------------------------------------------- tracker, accuracy
def tracker_throughput(n: int = 400, reps: int = 3) -> dict:
    """Tracking frames/s (ROI) and decoding frames/s of FFV1 videos of 128×128 and 640×480 frames."""
    import tempfile
    out = {}
    with tempfile.TemporaryDirectory() as d:
        for (w, h) in ((128, 128), (640, 480)):
            path = Path(d) / f"bench_{w}x{h}.avi"
            bench_camera._make_video(path, w, h, n)
            rates = [bench_camera._video_rates(path) for _ in range(reps)]
            out[f"{w}x{h}"] = {"track_fps": statistics.median(r[1] for r in rates),
                               "decode_fps": statistics.median(r[0] for r in rates),
                               "rms_px": statistics.median(r[2] for r in rates), "frames": n}
    return out


def accuracy(duration_s: float = 2.0) -> dict:
    """pymunk against the analytic model at the plants' default settings (the robots tests' cases)."""
    import robots
    from robots.params import FiveBarParams
    from robots.reference import simulate_five_bar, simulate_three_rrr
    hold = 0.01
    k = int(round(duration_s / hold))
    t = np.arange(k) * hold
    fb = robots.five_bar(FiveBarParams(assembly_mode=-1))       # hanging swing
    plant = fb.plant()
    q0, qd0 = np.array([-1.2, -1.9]), (0.3, -0.2)
    taus = np.column_stack([0.02 * np.sin(2 * np.pi * 0.8 * t), -0.015 * np.cos(2 * np.pi * 1.3 * t)])
    _, q_ref, _ = simulate_five_bar(fb, q0, qd0, taus, hold)
    plant.reset(q0, qd0)
    per_hold = int(round(hold / plant.physics_dt_s))
    q, gap5 = [plant.q], 0.0
    for tau in taus:
        plant.step(tau, per_hold)
        q.append(plant.q)
        gap5 = max(gap5, plant.loop_gap_m())
    rrr = robots.three_rrr()
    p3 = rrr.plant()
    x0, v0 = np.array([0.01, -0.005]), np.array([0.002, -0.001])
    qa, aa = rrr.ik_arms(x0)
    S0 = rrr.S(qa, aa)
    F = np.column_stack([0.05 * np.cos(2 * np.pi * t), -0.04 * np.cos(2 * np.pi * 0.7 * t)])
    taus3 = F @ (S0 @ np.linalg.inv(S0.T @ S0)).T
    _, x_ref, _ = simulate_three_rrr(rrr, x0, v0, taus3, hold)
    p3.reset(qa, S0 @ v0)
    p, gap3 = [p3.p_WE], 0.0
    for tau in taus3:
        p3.step(tau, per_hold)
        p.append(p3.p_WE)
        gap3 = max(gap3, p3.loop_gap_m())
    o = plant.options
    return {"settings": {"physics_dt_s": o.physics_dt_s, "iterations": o.iterations, "error_bias": o.error_bias},
            "duration_s": duration_s,
            "five_bar_max_angle_error_rad": float(np.max(np.abs(np.array(q) - q_ref))),
            "five_bar_max_gap_m": gap5,
            "three_rrr_max_ee_error_m": float(np.max(np.linalg.norm(np.array(p) - x_ref, axis=1))),
            "three_rrr_max_gap_m": gap3}


# ----------------------------------------------------------------------------- the suite
#: run lengths and repeats: full (< 5 min), quick (< 60 s), tiny (the unit test: seconds, rough)
SIZES = {"full": dict(repeats=5, run_s=2.0, updates=5000, frames=2000, frame_run_s=0.6, video_frames=400,
                      video_repeats=3, swing_s=2.0, gym_steps=1000),
         "quick": dict(repeats=3, run_s=1.0, updates=1000, frames=400, frame_run_s=0.2, video_frames=100,
                       video_repeats=1, swing_s=1.0, gym_steps=300),
         "tiny": dict(repeats=1, run_s=0.05, updates=100, frames=40, frame_run_s=0.02, video_frames=12,
                      video_repeats=1, swing_s=0.05, gym_steps=10)}


def run(quick: bool = False, size: str | None = None) -> dict:
    """All figures as a dict (see the module docstring); ``size`` overrides ``quick`` (see :data:`SIZES`)."""
    t0 = time.perf_counter()
    size = size or ("quick" if quick else "full")
    z = SIZES[size]
    out: dict = {"machine": machine(), "quick": size != "full", "size": size}
    ref = []
    for key, name, sets in REALTIME_CASES:
        ref.append(reference_loop_ms())
        out[key] = realtime(name, sets, duration_s=z["run_s"], repeats=z["repeats"])
        out[key]["reference_loop_ms"] = ref[-1]
    out["machine"]["reference_loop_ms"] = {"min": min(ref), "max": max(ref)}
    out["per_update"] = per_update(z)
    out["tracker"] = tracker_throughput(z["video_frames"], z["video_repeats"])
    out["accuracy"] = accuracy(z["swing_s"])
    out["gym"] = bench_gym.run(duration_s=z["run_s"], repeats=z["repeats"], steps=z["gym_steps"])
    out["targets"] = {k: list(v) for k, v in TARGETS.items()}
    out["suite_s"] = time.perf_counter() - t0
    return out


def rows(r: dict) -> list[tuple[str, str, str]]:
    """``(quantity, measured, target)`` rows of the table."""
    pu, sf = r["per_update"], r["per_update"]["square_frame"]

    def tgt(key):
        op, v = TARGETS[key]
        return f"{'≥' if op == '>=' else '≤'} {v:g}"
    out = [(f"{key}: real-time factor", f"{r[key]['realtime_factor']:.1f} ×",
            tgt(f"{key}.realtime_factor") if f"{key}.realtime_factor" in TARGETS else "")
           for key, _, _ in REALTIME_CASES]
    out += [(f"plant step {k} [per sim ms]", f"{v:.1f} µs", tgt("plant_us_per_ms"))
            for k, v in pu["plant_us_per_ms"].items()]
    out += [(f"M + bias + S {k}", f"{v:.1f} µs", tgt("terms_us")) for k, v in pu["terms_us"].items()]
    out += [("IBVS-PID update (3-RRR, S incl.)", f"{pu['ibvs_us']:.1f} µs", tgt("ibvs_us")),
            ("CTC update (five-bar, M + bias)", f"{pu['ctc_us']:.1f} µs", tgt("ctc_us")),
            ("render + track 128x128 (1 sample)", f"{pu['render_track_128_us']:.1f} µs", tgt("render_track_128_us")),
            ("  render / track", f"{pu['render_128_us']:.1f} / {pu['track_128_us']:.1f} µs", ""),
            ("square frame: render (3 samples, links)", f"{sf['render_us']:.1f} µs", ""),
            ("square frame: track / whole capture", f"{sf['track_us']:.1f} / {sf['capture_us']:.1f} µs", "")]
    for size, v in r["tracker"].items():
        out.append((f"track {size} FFV1 video (ROI)", f"{v['track_fps']:.0f} frames/s",
                    tgt(f"track_{size}_fps") if f"track_{size}_fps" in TARGETS else ""))
    g = r["gym"]
    if "skipped" in g:
        out.append(("gym vservo/Square-v0", g["skipped"], ""))
    else:
        out += [("gym env vs runner, IBVS-PID at 1 ms [per sim ms]",
                 f"{g['env_us_per_sim_ms']:.1f} / {g['runner_us_per_sim_ms']:.1f} µs", ""),
                ("  env / runner", f"{g['env_to_runner']:.3f} ({100 * (g['env_to_runner'] - 1):+.1f} %)",
                 tgt("gym.env_to_runner")),
                (f"gym async vector env, {g['vector']['num_envs']} workers",
                 f"{g['vector']['async_steps_per_s']:.0f} steps/s", ""),
                ("  one env, same steps", f"{g['vector']['single_steps_per_s']:.0f} steps/s", "")]
    a = r["accuracy"]
    out += [(f"five-bar vs model, {a['duration_s']:g} s swing", f"{a['five_bar_max_angle_error_rad']:.2e} rad", ""),
            (f"3-RRR vs model, {a['duration_s']:g} s", f"{a['three_rrr_max_ee_error_m'] * 1e3:.2e} mm", ""),
            ("max loop gap (five-bar / 3-RRR)",
             f"{a['five_bar_max_gap_m'] * 1e3:.1e} / {a['three_rrr_max_gap_m'] * 1e3:.1e} mm", "")]
    return out


def format_table(r: dict) -> str:
    m = r["machine"]
    head = (f"vservo bench{'' if r['size'] == 'full' else ' (' + r['size'] + ')'}: median of repeats on {m['cpu']} "
            f"({m['cores']} cores), Python {m['python']}, numpy {m['numpy']}, pymunk {m['pymunk']}, "
            f"OpenCV {m['opencv']}" + (f", OPENBLAS_CORETYPE={m['OPENBLAS_CORETYPE']}"
                                       if m["OPENBLAS_CORETYPE"] else ""))
    body = rows(r)
    w = max(len(a) for a, _, _ in body)
    v = max(len(b) for _, b, _ in body)
    rl = m.get("reference_loop_ms")
    if rl:
        head += (f"\nmachine speed: the reference loop took {rl['min']:.0f}–{rl['max']:.0f} ms before the real-time "
                 "cases (about 19 ms on the machine the targets were set on; longer means a slower or busier machine, "
                 "and the real-time factors drop with it)")
    lines = [head, f"{'quantity':<{w}}  {'measured':>{v}}  target"]
    lines += [f"{a:<{w}}  {b:>{v}}  {c}" for a, b, c in body]
    s = r["accuracy"]["settings"]
    lines.append(f"(plants at physics_dt_s = {s['physics_dt_s']:g} s, {s['iterations']} iterations, error_bias = "
                 f"{s['error_bias']:g}; suite {r['suite_s']:.0f} s)")
    return "\n".join(lines)


def main(json_path: str | os.PathLike | None = None, quick: bool = False, size: str | None = None) -> dict:
    """Run the suite, print the table and, with ``json_path``, write the figures as JSON.

    ``json_path`` is checked first (ParameterError, before anything is measured)
    and written atomically."""
    from vservo.session import check_output_file, write_text_atomic
    if json_path is not None:
        check_output_file(json_path, "--json")
    r = run(quick=quick, size=size)
    print(format_table(r))
    if json_path is not None:
        write_text_atomic(json_path, json.dumps(r, indent=2, allow_nan=False, default=_jsonable) + "\n")
    return r


def _jsonable(o):
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


if __name__ == "__main__":   # python -m experiments.benchmarks.suite [--quick]  (or: vservo bench)
    import sys
    main(quick="--quick" in sys.argv[1:])
