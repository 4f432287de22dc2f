"""The closed-loop runner: plant, camera, tracker and controller at their own rates.

Timing semantics (DESIGN.md §1, declared in :class:`vservo.timing.Schedule`):
the plant advances in ticks of ``physics_dt_s`` with the last torque held; at
each control tick the encoders are read (quantised) and the controller
computes a new torque, saturated at the actuator limit; a frame is captured
every ``frame_period_s`` from the end-effector positions sampled over its
exposure and reaches the controller ``latency_s`` later, where it is held until
the next arrival.  At one tick the order is: blur samples, capture, arrivals,
control.  Every control tick is a row of the log.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from vsbase.errors import ParameterError, SimulationDiverged
from vsbase.params import check_choice, check_multiple, check_nonnegative, check_positive
from vservo.encoders import EncoderReader
from vservo.interfaces import Controller, Measurement, Plant, Sensor
from vservo.progress import Progress
from vservo.runlog import RunLog
from vservo.timing import Schedule


@dataclass(frozen=True)
class LoopOptions:
    """Runner options.

    Parameters
    ----------
    duration_s, control_dt_s : float
        Run length and control period [s] (integer multiples of the plant's ``physics_dt_s``).
    encoder_velocity : {"difference", "true"}
        Velocity the controller sees (see :class:`vservo.encoders.EncoderReader`).
    quantize_encoders : bool
        Round joint readings to whole encoder counts.
    max_loop_gap_m : float
        Loop-closure gap [m] beyond which the plant is declared diverged.
    gap_check_period_s : float
        How often the loop-closure gap is checked [s] (non-finite states are
        checked at every control tick).
    latency_jitter_s : float
        Extra capture-to-controller delay per frame, uniform over whole ticks in
        ``[0, latency_jitter_s]`` and drawn from the run's generator; frames still
        arrive in capture order (a late frame holds back the next).
    progress : bool or None
        Progress bar on stderr; None: only when stderr is a terminal.
    """

    duration_s: float = 1.0
    control_dt_s: float = 1e-3
    encoder_velocity: str = "difference"
    quantize_encoders: bool = True
    max_loop_gap_m: float = 1e-3
    gap_check_period_s: float = 0.01
    latency_jitter_s: float = 0.0
    progress: bool | None = None

    def __post_init__(self) -> None:
        check_positive("duration_s", self.duration_s)
        check_positive("control_dt_s", self.control_dt_s)
        check_choice("encoder_velocity", self.encoder_velocity, ("difference", "true"))
        check_positive("max_loop_gap_m", self.max_loop_gap_m)
        check_positive("gap_check_period_s", self.gap_check_period_s)
        check_nonnegative("latency_jitter_s", self.latency_jitter_s)


@dataclass
class RunResult:
    """What a run leaves: the log (up to a failure), events and counters."""

    log: RunLog
    events: list[dict] = field(default_factory=list)
    error: Exception | None = None
    frames: int = 0
    invalid_frames: int = 0
    saturated_ticks: int = 0
    wall_s: float = 0.0
    sim_s: float = 0.0

    @property
    def control_ticks(self) -> int:
        return self.log.n_rows


FrameSink = Callable[[Measurement, np.ndarray], None]


def log_columns(n: int, controller: Controller, with_camera: bool) -> list[str]:
    """The named columns of a run's log."""
    cols = ["t_s", *[f"q{i + 1}" for i in range(n)], *[f"qd{i + 1}" for i in range(n)],
            *[f"tau{i + 1}" for i in range(n)], "saturated", "x_m", "y_m"]
    if with_camera:
        cols += ["u_px", "v_px", "valid", "frame_t_s"]
    return cols + list(controller.log_columns)


def run_loop(plant: Plant, controller: Controller, sensor: Sensor | None, options: LoopOptions,
             rng: np.random.Generator, *, q0=None, qd0=None,
             frame_sink: FrameSink | None = None, label: str = "") -> RunResult:
    """Run the closed loop for ``options.duration_s`` and return its :class:`RunResult`.

    A :class:`~vsbase.errors.VServoError` (or any other exception) raised midway
    ends the run; it is stored in ``result.error`` and the log keeps every row
    up to the failure.  ``frame_sink(measurement, p_WE_mean)`` sees every frame.
    """
    if abs(options.control_dt_s - controller.control_dt_s) > 1e-12:
        raise ParameterError(f"control_dt_s = {options.control_dt_s!r} s differs from the controller's "
                             f"{controller.control_dt_s!r} s")
    sched = Schedule(plant.physics_dt_s, options.control_dt_s, options.duration_s,
                     None if sensor is None else sensor.frame_period_s,
                     0.0 if sensor is None else sensor.exposure_s,
                     0.0 if sensor is None else sensor.latency_s,
                     1 if sensor is None else sensor.blur_samples)
    n = plant.n_active
    log = RunLog(log_columns(n, controller, sensor is not None), sched.n_control_updates)
    result = RunResult(log)
    plant.reset(q0, qd0)
    controller.reset()
    if sensor is not None:
        sensor.reset(rng)
    res = plant.encoder_resolution_rad if options.quantize_encoders else np.zeros(n)
    encoders = EncoderReader(res, options.control_dt_s, options.encoder_velocity)
    tau_max = np.asarray(plant.tau_max_Nm, dtype=float)
    h, N, Nc = sched.physics_dt_s, sched.n_total, sched.n_control
    Nf, Nl = sched.n_frame, sched.n_latency
    Nj = 0 if options.latency_jitter_s == 0.0 else check_multiple(
        "latency_jitter_s", options.latency_jitter_s, h)
    n_gap = max(1, round(options.gap_check_period_s / options.control_dt_s))
    tau = np.zeros(n)
    held = [math.nan, math.nan, 0.0, math.nan]  # u_px, v_px, valid, frame_t_s
    arrivals: deque[tuple[int, Measurement]] = deque()
    next_ctrl, next_cap = 0, (0 if sensor is not None else N + 1)
    samples_due = deque(sched.sample_ticks(0)) if sensor is not None else deque()
    samples: list[np.ndarray] = []
    was_saturated, was_valid = False, True
    progress = Progress(options.duration_s, label, options.progress)
    t_wall = time.perf_counter()
    tick = 0
    try:
        while True:
            t = tick * h
            while samples_due and samples_due[0] == tick:
                samples.append(plant.p_WE)
                samples_due.popleft()
            if tick == next_cap:
                m = sensor.capture(t, np.array(samples))
                result.frames += 1
                result.invalid_frames += not m.valid
                if frame_sink is not None:
                    frame_sink(m, np.mean(samples, axis=0))
                arrival = tick + Nl + (int(rng.integers(0, Nj + 1)) if Nj else 0)
                if arrivals and arrival < arrivals[-1][0]:
                    arrival = arrivals[-1][0]  # frames arrive in capture order
                arrivals.append((arrival, m))
                next_cap += Nf
                samples = []
                samples_due = deque(sched.sample_ticks(next_cap))
                while samples_due and samples_due[0] == tick:
                    samples.append(plant.p_WE)
                    samples_due.popleft()
            while arrivals and arrivals[0][0] == tick:
                m = arrivals.popleft()[1]
                controller.measure(t, m)
                held = [m.uv_px[0], m.uv_px[1], float(m.valid), m.t_capture_s]
                if m.valid != was_valid:
                    result.events.append({"t_s": t, "kind": "marker_found" if m.valid else "marker_lost",
                                          "detail": m.reason})
                    was_valid = m.valid
            if tick == next_ctrl:
                q_true, qd_true = plant.q, plant.qd
                if not (np.all(np.isfinite(q_true)) and np.all(np.isfinite(qd_true))):
                    raise SimulationDiverged(f"non-finite plant state at t = {t:.4f} s: q = {q_true}")
                gap = plant.loop_gap_m() if (next_ctrl // Nc) % n_gap == 0 else 0.0
                if gap > options.max_loop_gap_m:
                    raise SimulationDiverged(f"loop-closure gap {gap * 1e3:.3g} mm at t = {t:.4f} s exceeds "
                                             f"max_loop_gap_m = {options.max_loop_gap_m * 1e3:.3g} mm")
                q_m, qd_m = encoders.read(q_true, qd_true)
                tau_cmd = np.asarray(controller.step(t, q_m, qd_m), dtype=float)
                if not np.all(np.isfinite(tau_cmd)):
                    raise SimulationDiverged(f"controller commanded non-finite torque {tau_cmd} at t = {t:.4f} s")
                tau = np.clip(tau_cmd, -tau_max, tau_max)
                saturated = bool(np.any(tau != tau_cmd))
                result.saturated_ticks += saturated
                if saturated != was_saturated:
                    result.events.append({"t_s": t, "kind": "saturation_start" if saturated
                                          else "saturation_end", "detail": ""})
                    was_saturated = saturated
                p = plant.p_WE
                row = [t, *q_true, *qd_true, *tau, float(saturated), p[0], p[1]]
                if sensor is not None:
                    row += held
                log.append(row + list(controller.log_values()))
                next_ctrl += Nc
                progress.update(t)
            if tick >= N:
                break
            nxt = min(next_ctrl, next_cap, N, samples_due[0] if samples_due else N,
                      arrivals[0][0] if arrivals else N)
            plant.step(tau, nxt - tick)
            tick = nxt
    except Exception as exc:  # noqa: BLE001 - stored, the caller decides (the log is kept)
        result.error = exc
        result.events.append({"t_s": tick * h, "kind": "error", "detail": f"{type(exc).__name__}: {exc}"})
    finally:
        progress.close()
        result.wall_s = time.perf_counter() - t_wall
        result.sim_s = tick * h
    return result

