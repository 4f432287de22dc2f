"""The closed-loop runner: plant, camera, tracker and controller at their own rates.

Timing semantics (declared in :class:`vservo.timing.Schedule`): the plant
advances in ticks of ``physics_dt_s`` with the last torque held; at each
control tick the encoders are read (quantised) and the controller computes a
new torque, saturated at the actuator limit; a frame is captured every
``frame_period_s`` from the end-effector positions sampled over its exposure
and reaches the controller ``latency_s`` later, where it is held until the
next arrival.  At one tick the order is: blur samples, capture, arrivals,
control.  Every control tick is a row of the log.

The loop is a :class:`Simulator` that can be driven from outside (``reset``,
``step`` to the next control tick, ``step_frame`` to the next frame, the
state read between steps) or run to the end (``run``; :func:`run_loop` is that
thin loop).  Its per-tick parts are small named pieces: the camera's hold and
delay (:class:`_Camera`), and the control tick's checks, encoders,
controller, saturation and log row (:class:`_Control`).  The controller is
one pluggable piece: any :class:`~vservo.contracts.Controller`, including
one whose torque is set from outside between steps (``vservo.envs``).
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from vsbase.actuators import clip_torques
from vsbase.errors import ParameterError, RunInterrupted, SimulationDiverged
from vsbase.params import check_choice, check_multiple, check_nonnegative, check_positive
from vservo.contracts import Controller, Measurement, Plant, Sensor
from vservo.encoders import VELOCITY_MODES, EncoderReader
from vservo.progress import Progress
from vservo.runlog import RunLog
from vservo.safety import SafetyRegion
from vservo.timing import Schedule

__all__ = ["LoopOptions", "RunResult", "FrameSink", "log_columns", "run_loop", "LoopState", "Simulator"]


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
        check_choice("encoder_velocity", self.encoder_velocity, VELOCITY_MODES)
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
    Invalid timing (a period that is not a multiple of ``physics_dt_s``, a
    controller period other than ``options.control_dt_s``) raises ParameterError
    before the first tick.
    """
    sim = Simulator(plant, controller, sensor, options, frame_sink=frame_sink, label=label)
    sim.reset(rng, q0=q0, qd0=qd0)
    return sim.run()


@dataclass(frozen=True)
class LoopState:
    """A snapshot of the loop at a pause point (:meth:`Simulator.state`).

    Attributes
    ----------
    t_s : float
        Time of the pending control tick [s].
    q, qd : ndarray
        True active joint positions [rad] and rates [rad/s] at ``t_s``.
    q_meas, qd_meas : ndarray
        The encoder readings the controller gets at ``t_s`` (quantised; the
        velocity as ``LoopOptions.encoder_velocity`` says).
    tau_Nm : ndarray
        The held (saturated) torque of the previous control tick [N·m].
    p_WE_m : ndarray
        True end-effector position (2,) [m].
    measurement, last_valid : Measurement or None
        The latest frame delivered to the controller, and the latest valid one.
    frames_delivered : int
        Frames delivered to the controller so far.
    finished : bool
        True when the run has ended (at ``duration_s`` or on an error).
    """

    t_s: float
    q: np.ndarray
    qd: np.ndarray
    q_meas: np.ndarray
    qd_meas: np.ndarray
    tau_Nm: np.ndarray
    p_WE_m: np.ndarray
    measurement: Measurement | None
    last_valid: Measurement | None
    frames_delivered: int
    finished: bool


class Simulator:
    """The closed loop as an object: :meth:`reset`, :meth:`step` / :meth:`step_frame`, the state, :meth:`run`.

    The simulator pauses at control ticks: at a pause the camera's work at
    that tick is done (blur samples, capture, arrivals) and the encoders are
    read (:meth:`_Control.sense`), and the controller is still to act.
    :meth:`step` lets it act (torque, saturation, log row), advances the plant
    with that torque held and the camera to the next control tick, reads the
    encoders there and pauses again.  A run is ``reset`` then steps until
    :attr:`finished`, which :meth:`run` does in one call; the log, the events
    and the generator's draws are the same however the run is cut into steps.

    Parameters
    ----------
    plant, controller, sensor, options
        As for :func:`run_loop` (``sensor`` None: no camera).
    frame_sink : callable, optional
        ``frame_sink(measurement, p_WE_mean)`` sees every captured frame.
    label : str
        Progress-bar label.
    """

    def __init__(self, plant: Plant, controller: Controller, sensor: Sensor | None, options: LoopOptions, *,
                 frame_sink: FrameSink | None = None, label: str = ""):
        if abs(options.control_dt_s - controller.control_dt_s) > 1e-12:
            raise ParameterError(f"control_dt_s = {options.control_dt_s!r} s differs from the controller's "
                                 f"{controller.control_dt_s!r} s")
        self.sched = Schedule(plant.physics_dt_s, options.control_dt_s, options.duration_s,
                              None if sensor is None else sensor.frame_period_s,
                              0.0 if sensor is None else sensor.exposure_s,
                              0.0 if sensor is None else sensor.latency_s,
                              1 if sensor is None else sensor.blur_samples)
        self.plant, self.controller, self.sensor, self.options = plant, controller, sensor, options
        self.frame_sink, self.label = frame_sink, label
        self._n_jitter = 0 if options.latency_jitter_s == 0.0 else check_multiple(
            "latency_jitter_s", options.latency_jitter_s, plant.physics_dt_s)
        self._h, self._N, self._Nc = self.sched.physics_dt_s, self.sched.n_total, self.sched.n_control
        self.result: RunResult | None = None
        self._cam: _Camera | None = None
        self._ctl: _Control | None = None
        self.finished = True
        self.tick = 0

    # ------------------------------------------------------------------ driving
    def reset(self, rng: np.random.Generator, *, q0=None, qd0=None) -> None:
        """Start a new run: plant at ``q0, qd0``, controller and sensor reset, ``rng`` the run's generator.

        Pauses at the first control tick (t = 0); a fault there is stored as in :meth:`step`."""
        n = self.plant.n_active
        self.result = result = RunResult(RunLog(log_columns(n, self.controller, self.sensor is not None),
                                                self.sched.n_control_updates))
        self.plant.reset(q0, qd0)
        self.controller.reset()
        if self.sensor is not None:
            self.sensor.reset(rng)
        self._cam = None if self.sensor is None else _Camera(
            self.sensor, self.plant, self.controller, self.sched, rng, self._n_jitter, result, self.frame_sink)
        self._ctl = _Control(self.plant, self.controller, self.options, self._cam, result)
        self._progress = Progress(self.options.duration_s, self.label, self.options.progress)
        self.tick, self._next_ctrl, self.finished = 0, 0, False
        t0 = time.perf_counter()
        try:
            if self._cam is not None and self._cam.next_tick == 0:
                self._cam.advance(0, 0.0)     # blur samples, capture, arrivals (in this order)
            self._ctl.sense(0.0, 0)
        except Exception as exc:  # noqa: BLE001 - stored, the caller decides (the log is kept)
            self._fail(exc)
        finally:
            result.wall_s += time.perf_counter() - t0

    def step(self, n_updates: int = 1) -> bool:
        """Let the controller act at this control tick and advance to the next one; ``n_updates`` times.

        Returns False once the run has :attr:`finished` (at ``duration_s``, or on
        a fault: stored in ``result.error`` with an ``error`` event, as
        :func:`run_loop` does).  KeyboardInterrupt propagates.
        """
        if self.finished:
            raise RuntimeError("the run has finished (or was never started): call reset() first")
        t0 = time.perf_counter()
        try:
            self._advance(n_updates)
        except Exception as exc:  # noqa: BLE001 - stored, the caller decides (the log is kept)
            self._fail(exc)
        finally:
            self.result.wall_s += time.perf_counter() - t0
            self.result.sim_s = self.tick * self._h
            if self.finished:
                self._progress.close()
        return not self.finished

    def step_frame(self) -> bool:
        """Step control ticks until a new frame has reached the controller (pauses at the control
        tick that first uses it); returns False once the run has finished."""
        if self._cam is None:
            raise ParameterError("step_frame() is not allowed: this loop has no camera (sensor = None)")
        n = self._cam.n_arrived
        while self._cam.n_arrived == n and self.step():
            pass
        return not self.finished

    def run(self) -> RunResult:
        """Step to the end (``duration_s``, or a fault) and return the :class:`RunResult`.

        Ctrl-C is a fault like any other: ``RunInterrupted``, the log up to that tick kept."""
        try:
            if not self.finished:
                self.step(self.sched.n_control_updates)
        except KeyboardInterrupt:
            self._fail(RunInterrupted(f"interrupted by the user at t = {self.tick * self._h:.4f} s"),
                       "interrupted", "Ctrl-C")
        finally:
            self._progress.close()
        return self.result

    def _advance(self, n: int) -> None:
        """``n`` control updates from the pending tick; then pause at the next control tick or finish."""
        ctl, cam, plant, progress = self._ctl, self._cam, self.plant, self._progress
        act, sense, plant_step = ctl.act, ctl.sense, plant.step
        h, N, Nc = self._h, self._N, self._Nc
        tick, next_ctrl = self.tick, self._next_ctrl
        t = tick * h
        try:
            while n > 0:
                act(t)                                   # controller, saturation, log row
                progress.update(t)
                next_ctrl += Nc
                n -= 1
                while True:                              # to the next control tick: torque held
                    if tick >= N:
                        self.finished = True
                        return
                    nxt = next_ctrl if cam is None or next_ctrl < cam.next_tick else cam.next_tick
                    nxt = N if N < nxt else nxt
                    plant_step(ctl.tau, nxt - tick)
                    tick = nxt
                    t = tick * h
                    if cam is not None and tick == cam.next_tick:
                        cam.advance(tick, t)             # blur samples, capture, arrivals (in this order)
                    if tick == next_ctrl:
                        sense(t, next_ctrl // Nc)        # state checks, encoders
                        break
        finally:
            self.tick, self._next_ctrl = tick, next_ctrl

    def _fail(self, exc: BaseException, kind: str = "error", detail: str | None = None) -> None:
        t = self.tick * self._h
        self.result.error = exc
        self.result.events.append({"t_s": t, "kind": kind,
                                   "detail": f"{type(exc).__name__}: {exc}" if detail is None else detail})
        self.result.sim_s = t
        self.finished = True

    # ------------------------------------------------------------------ state
    @property
    def t_s(self) -> float:
        """Time of the pending control tick (the end of the run once finished) [s]."""
        return self.tick * self._h

    @property
    def log(self) -> RunLog:
        return self.result.log

    @property
    def q_meas(self) -> np.ndarray:
        """The encoder positions read at the pause (what the controller gets next; do not modify)."""
        return self._ctl.q_m

    @property
    def qd_meas(self) -> np.ndarray:
        """The encoder velocities read at the pause (do not modify)."""
        return self._ctl.qd_m

    @property
    def tau_Nm(self) -> np.ndarray:
        """The held (saturated) torque [N·m]."""
        return self._ctl.tau

    @property
    def measurement(self) -> Measurement | None:
        """The latest frame delivered to the controller (None before the first)."""
        return None if self._cam is None else self._cam.last

    @property
    def last_valid(self) -> Measurement | None:
        """The latest valid frame delivered to the controller (None before the first)."""
        return None if self._cam is None else self._cam.last_valid

    @property
    def frames_delivered(self) -> int:
        return 0 if self._cam is None else self._cam.n_arrived

    def pause(self) -> tuple:
        """``(t_s, measurement, last_valid, frames_delivered, q_meas, qd_meas, tau_Nm)`` at the pause in one
        call (the arrays are the simulator's own: do not modify them; :meth:`state` copies)."""
        c, cam = self._ctl, self._cam
        if cam is None:
            return self.tick * self._h, None, None, 0, c.q_m, c.qd_m, c.tau
        return self.tick * self._h, cam.last, cam.last_valid, cam.n_arrived, c.q_m, c.qd_m, c.tau

    def state(self) -> LoopState:
        """A snapshot of the pause point (arrays are copies)."""
        c = self._ctl
        if c is None:
            raise RuntimeError("the simulator has not been started: call reset() first")
        return LoopState(t_s=self.t_s, q=np.array(c.q, dtype=float), qd=np.array(c.qd, dtype=float),
                         q_meas=np.array(c.q_m, dtype=float), qd_meas=np.array(c.qd_m, dtype=float),
                         tau_Nm=np.array(c.tau, dtype=float), p_WE_m=np.array(c.xy(), dtype=float),
                         measurement=self.measurement, last_valid=self.last_valid,
                         frames_delivered=self.frames_delivered, finished=self.finished)


def _all_finite(values: list) -> bool:
    # a finite sum means finite terms (an inf or NaN term makes it inf or NaN); else check each
    return math.isfinite(sum(values)) or all(math.isfinite(v) for v in values)


class _Camera:
    """The sensor's side of the loop: blur samples, captures and delayed, ordered arrivals.

    ``next_tick`` is the next tick at which something is due; :meth:`advance`
    does everything due at that tick and leaves ``held`` (the last arrived
    frame's ``u_px, v_px, valid, frame_t_s``) for the log, ``last`` and
    ``last_valid`` (the latest arrived and the latest valid measurement) and
    ``n_arrived`` (frames delivered so far) for whoever reads the state.
    """

    def __init__(self, sensor: Sensor, plant: Plant, controller: Controller, sched: Schedule,
                 rng: np.random.Generator, n_jitter: int, result: RunResult, frame_sink: FrameSink | None):
        self.sensor, self.controller, self.sched = sensor, controller, sched
        self.rng, self.n_jitter, self.result, self.frame_sink = rng, n_jitter, result, frame_sink
        self.xy = plant.p_WE_xy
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
        self.last: Measurement | None = None
        self.last_valid: Measurement | None = None
        self.n_arrived = 0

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
        self.last = m
        self.n_arrived += 1
        if m.valid:
            self.last_valid = m
        if m.valid != self.was_valid:
            self.result.events.append({"t_s": t, "kind": "marker_found" if m.valid else "marker_lost",
                                       "detail": m.reason})
            self.was_valid = m.valid


class _Control:
    """One control tick: state checks, encoders, the controller, saturation and the log row.

    Works on plain floats (the plant's state as lists, the torque clipped per
    joint) and leaves the held torque in ``tau`` for the plant.  A tick is
    :meth:`sense` (checks and encoders: ``q, qd`` true, ``q_m, qd_m`` read)
    then :meth:`act` (controller, saturation, log row).
    """

    def __init__(self, plant: Plant, controller: Controller, options: LoopOptions, cam: _Camera | None,
                 result: RunResult):
        n = plant.n_active
        self.plant, self.controller, self.options, self.cam, self.result = plant, controller, options, cam, result
        res = plant.encoder_resolution_rad if options.quantize_encoders else np.zeros(n)
        self.encoders = EncoderReader(res, options.control_dt_s, options.encoder_velocity)
        self.tau_max = np.asarray(plant.tau_max_Nm, dtype=float)
        self.limits = np.broadcast_to(self.tau_max, (n,)).tolist()
        self.n = n
        self.n_gap = max(1, round(options.gap_check_period_s / options.control_dt_s))
        self.xy = plant.p_WE_xy
        self.state = plant.state_lists
        self.tau = np.zeros(n)
        self.was_saturated = False
        self.q = self.qd = self.q_m = self.qd_m = None
        self.x = self.y = math.nan
        self.safety = options.safety

    def sense(self, t: float, k: int) -> None:
        """State checks (non-finite state, loop-closure gap every ``n_gap`` ticks), then the encoders."""
        plant = self.plant
        q, qd = self.state()
        if not (_all_finite(q) and _all_finite(qd)):
            raise SimulationDiverged(f"non-finite plant state at t = {t:.4f} s: q = {np.array(q)}")
        if k % self.n_gap == 0:
            gap = plant.loop_gap_m()
            if gap > self.options.max_loop_gap_m:
                raise SimulationDiverged(f"loop-closure gap {gap * 1e3:.3g} mm at t = {t:.4f} s exceeds "
                                         f"max_loop_gap_m = {self.options.max_loop_gap_m * 1e3:.3g} mm")
        self.q, self.qd = q, qd
        self.x, self.y = x, y = self.xy()
        if self.safety is not None:  # the fence, before the controller can use a state it cannot handle
            self.safety.check(t, x, y, self.result.events)
        self.q_m, self.qd_m = self.encoders.read(q, qd)

    def act(self, t: float) -> None:
        """The controller on the sensed readings, saturation (counted, with events) and the log row."""
        result = self.result
        tau, saturated = self._saturate(self.controller.step(t, self.q_m, self.qd_m), t)
        result.saturated_ticks += saturated
        if saturated != self.was_saturated:
            result.events.append({"t_s": t, "kind": "saturation_start" if saturated
                                  else "saturation_end", "detail": ""})
            self.was_saturated = saturated
        held = self.cam.held if self.cam is not None else ()
        result.log.append([t, *self.q, *self.qd, *tau, float(saturated), self.x, self.y, *held,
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
        out = clip_torques(cmd, self.limits)
        self.tau = np.array(out)
        return out, out != cmd
