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
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from vsbase.errors import ParameterError, RunInterrupted, SimulationDiverged
from vsbase.params import check_choice, check_multiple, check_nonnegative, check_positive
from vservo.encoders import EncoderReader
from vservo.interfaces import Controller, Measurement, Plant, Sensor
from vservo.progress import Progress
from vservo.runlog import RunLog
from vservo.safety import SafetyRegion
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
    safety : SafetyRegion or None
        Workspace fence checked at every control tick before the controller
        (:mod:`vservo.safety`); None: none.
    """

    duration_s: float = 1.0
    control_dt_s: float = 1e-3
    encoder_velocity: str = "difference"
    quantize_encoders: bool = True
    max_loop_gap_m: float = 1e-3
    gap_check_period_s: float = 0.01
    latency_jitter_s: float = 0.0
    progress: bool | None = None
    safety: SafetyRegion | None = None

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
_F64 = np.dtype(np.float64)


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
    Nj = 0 if options.latency_jitter_s == 0.0 else check_multiple(
        "latency_jitter_s", options.latency_jitter_s, plant.physics_dt_s)
    cam = None if sensor is None else _Camera(sensor, plant, controller, sched, rng, Nj, result, frame_sink)
    ctl = _Control(plant, controller, options, cam, result)
    h, N, Nc = sched.physics_dt_s, sched.n_total, sched.n_control
    next_ctrl = 0
    progress = Progress(options.duration_s, label, options.progress)
    t_wall = time.perf_counter()
    tick = 0
    try:
        while True:
            t = tick * h
            if cam is not None and tick == cam.next_tick:
                cam.advance(tick, t)          # blur samples, capture, arrivals (in this order)
            if tick == next_ctrl:
                ctl.update(t, next_ctrl // Nc)  # encoders, controller, saturation, log row
                next_ctrl += Nc
                progress.update(t)
            if tick >= N:
                break
            nxt = next_ctrl if cam is None or next_ctrl < cam.next_tick else cam.next_tick
            nxt = N if N < nxt else nxt
            plant.step(ctl.tau, nxt - tick)
            tick = nxt
    except KeyboardInterrupt:  # Ctrl-C: a fault like any other, the log up to here is kept
        result.error = RunInterrupted(f"interrupted by the user at t = {tick * h:.4f} s")
        result.events.append({"t_s": tick * h, "kind": "interrupted", "detail": "Ctrl-C"})
    except Exception as exc:  # noqa: BLE001 - stored, the caller decides (the log is kept)
        result.error = exc
        result.events.append({"t_s": tick * h, "kind": "error", "detail": f"{type(exc).__name__}: {exc}"})
    finally:
        progress.close()
        result.wall_s = time.perf_counter() - t_wall
        result.sim_s = tick * h
    return result


def fast_method(obj, fast: str, *slow: str):
    """``obj.<fast>`` if it can stand in for the ``slow`` attributes, else None.

    A plain-float fast path (``state_lists`` for ``q``/``qd``, ``actuation_rows`` for
    ``actuation_jacobian`` ...) is used only when the class that defines it also
    provides (itself or from a base) every slow attribute: a subclass, proxy or
    instance that overrides a slow attribute gets the slow path it changed.
    """
    def owner(name):
        return next((k for k in type(obj).__mro__ if name in vars(k)), None)
    f = owner(fast)
    if f is None or any(n in getattr(obj, "__dict__", {}) for n in (fast, *slow)):
        return None
    for name in slow:
        o = owner(name)
        if o is None or not issubclass(f, o):
            return None
    return getattr(obj, fast)


def _all_finite(values: list) -> bool:
    # a finite sum means finite terms (an inf or NaN term makes it inf or NaN); else check each
    return math.isfinite(sum(values)) or all(math.isfinite(v) for v in values)


def _xy_reader(plant: Plant) -> Callable[[], tuple]:
    """``() → (x, y)`` of the end-effector: the plant's float fast path if it has one."""
    fast = fast_method(plant, "p_WE_xy", "p_WE")
    return fast or (lambda: tuple(np.asarray(plant.p_WE, dtype=float).tolist()))


class _Camera:
    """The sensor's side of the loop: blur samples, captures and delayed, ordered arrivals.

    ``next_tick`` is the next tick at which something is due; :meth:`advance`
    does everything due at that tick and leaves ``held`` (the last arrived
    frame's ``u_px, v_px, valid, frame_t_s``) for the log.
    """

    def __init__(self, sensor: Sensor, plant: Plant, controller: Controller, sched: Schedule,
                 rng: np.random.Generator, n_jitter: int, result: RunResult, frame_sink: FrameSink | None):
        self.sensor, self.controller, self.sched = sensor, controller, sched
        self.rng, self.n_jitter, self.result, self.frame_sink = rng, n_jitter, result, frame_sink
        self.xy = _xy_reader(plant)
        self.Nf, self.Nl = sched.n_frame, sched.n_latency
        self.held = [math.nan, math.nan, 0.0, math.nan]
        self.arrivals: deque[tuple[int, Measurement]] = deque()
        self.next_cap = 0
        ne = sched.n_exposure
        self._offsets = [s - ne for s in sched.sample_ticks(ne)]   # sample ticks - capture tick
        self._ne = ne
        self.due = deque(sched.sample_ticks(0))
        self.samples: list[tuple] = []
        self.was_valid = True
        self.next_tick = self.due[0]

    def advance(self, tick: int, t: float) -> None:
        due = self.due
        while due and due[0] == tick:
            self.samples.append(self.xy())
            due.popleft()
        if tick == self.next_cap:
            self._capture(tick, t)
        arrivals = self.arrivals
        while arrivals and arrivals[0][0] == tick:
            self._arrive(t, arrivals.popleft()[1])
        due = self.due
        nxt = due[0] if due else self.next_cap
        self.next_tick = arrivals[0][0] if arrivals and arrivals[0][0] < nxt else nxt

    def _capture(self, tick: int, t: float) -> None:
        samples = np.array(self.samples)
        m = self.sensor.capture(t, samples)
        result = self.result
        result.frames += 1
        result.invalid_frames += not m.valid
        if self.frame_sink is not None:
            self.frame_sink(m, np.mean(samples, axis=0))
        arrival = tick + self.Nl + (int(self.rng.integers(0, self.n_jitter + 1)) if self.n_jitter else 0)
        if self.arrivals and arrival < self.arrivals[-1][0]:
            arrival = self.arrivals[-1][0]  # frames arrive in capture order
        self.arrivals.append((arrival, m))
        self.next_cap += self.Nf
        self.samples = []
        self.due = due = deque(self._sample_ticks(self.next_cap))
        while due and due[0] == tick:
            self.samples.append(self.xy())
            due.popleft()

    def _sample_ticks(self, capture: int) -> list[int]:
        """``sched.sample_ticks(capture)``; away from t = 0 (no clamping) a shift of the same offsets."""
        if capture >= self._ne:
            return [capture + o for o in self._offsets]
        return self.sched.sample_ticks(capture)

    def _arrive(self, t: float, m: Measurement) -> None:
        self.controller.measure(t, m)
        self.held = [m.uv_px[0], m.uv_px[1], float(m.valid), m.t_capture_s]
        if m.valid != self.was_valid:
            self.result.events.append({"t_s": t, "kind": "marker_found" if m.valid else "marker_lost",
                                       "detail": m.reason})
            self.was_valid = m.valid


class _Control:
    """One control tick: state checks, encoders, the controller, saturation and the log row.

    Works on plain floats (the plant's state as lists, the torque clipped per
    joint) and leaves the held torque in ``tau`` for the plant.
    """

    def __init__(self, plant: Plant, controller: Controller, options: LoopOptions, cam: _Camera | None,
                 result: RunResult):
        n = plant.n_active
        self.plant, self.controller, self.options, self.cam, self.result = plant, controller, options, cam, result
        res = plant.encoder_resolution_rad if options.quantize_encoders else np.zeros(n)
        self.encoders = EncoderReader(res, options.control_dt_s, options.encoder_velocity)
        self.tau_max = np.asarray(plant.tau_max_Nm, dtype=float)
        self.limits = [(-m, m) for m in np.broadcast_to(self.tau_max, (n,)).tolist()]
        self.n = n
        self.n_gap = max(1, round(options.gap_check_period_s / options.control_dt_s))
        self.xy = _xy_reader(plant)
        self.state = fast_method(plant, "state_lists", "q", "qd") or (
            lambda: (np.asarray(plant.q, dtype=float).tolist(), np.asarray(plant.qd, dtype=float).tolist()))
        self.tau = np.zeros(n)
        self.was_saturated = False
        self.safety = options.safety

    def update(self, t: float, k: int) -> None:
        plant = self.plant
        q, qd = self.state()
        if not (_all_finite(q) and _all_finite(qd)):
            raise SimulationDiverged(f"non-finite plant state at t = {t:.4f} s: q = {np.array(q)}")
        if k % self.n_gap == 0:
            gap = plant.loop_gap_m()
            if gap > self.options.max_loop_gap_m:
                raise SimulationDiverged(f"loop-closure gap {gap * 1e3:.3g} mm at t = {t:.4f} s exceeds "
                                         f"max_loop_gap_m = {self.options.max_loop_gap_m * 1e3:.3g} mm")
        x, y = self.xy()
        if self.safety is not None:  # the fence, before the controller can use a state it cannot handle
            self.safety.check(t, x, y, self.result.events)
        q_m, qd_m = self.encoders.read(q, qd)
        tau, saturated = self._saturate(self.controller.step(t, q_m, qd_m), t)
        self.result.saturated_ticks += saturated
        if saturated != self.was_saturated:
            self.result.events.append({"t_s": t, "kind": "saturation_start" if saturated
                                       else "saturation_end", "detail": ""})
            self.was_saturated = saturated
        held = self.cam.held if self.cam is not None else ()
        self.result.log.append([t, *q, *qd, *tau, float(saturated), x, y, *held,
                                *self.controller.log_values()])

    def _saturate(self, tau_cmd, t: float) -> tuple[list, bool]:
        """Clip the commanded torques to the actuator limits; sets ``self.tau``."""
        if type(tau_cmd) is not np.ndarray or tau_cmd.dtype is not _F64:
            tau_cmd = np.asarray(tau_cmd, dtype=float)
        if tau_cmd.shape != (self.n,):   # general (broadcasting) path
            if not np.all(np.isfinite(tau_cmd)):
                raise SimulationDiverged(f"controller commanded non-finite torque {tau_cmd} at t = {t:.4f} s")
            self.tau = np.clip(tau_cmd, -self.tau_max, self.tau_max)
            return self.tau.tolist(), bool(np.any(self.tau != tau_cmd))
        cmd = tau_cmd.tolist()
        if not _all_finite(cmd):
            raise SimulationDiverged(f"controller commanded non-finite torque {tau_cmd} at t = {t:.4f} s")
        out = [lo if v < lo else (hi if v > hi else v) for v, (lo, hi) in zip(cmd, self.limits)]
        self.tau = np.array(out)
        return out, out != cmd
