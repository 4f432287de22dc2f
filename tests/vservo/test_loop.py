"""Timing semantics of the runner (docs/theory.md, sampled-data loop): a point mass, a ground-truth camera."""

import time

import numpy as np
import pytest

from robots.point_mass import PointMassParams, PointMassPlant
from tests.vservo.stubs import GroundTruthSensor, HeldController, ImagePD, ScriptedController
from vsbase.errors import LeftSafeRegion, ParameterError, RunInterrupted, SimulationDiverged, TrackingLost
from vsbase.measurement import Measurement
from vservo.loop import LoopOptions, Simulator, run_loop
from vservo.safety import SafetyRegion

H = 1e-4  # physics period [s]


def _plant(**kw):
    return PointMassPlant(PointMassParams(physics_dt_s=H, **kw), record=True)


def test_frames_arrive_latency_after_capture():
    sensor = GroundTruthSensor(fps=500.0, latency_s=3e-3)
    ctrl = ScriptedController(lambda t: [0.0, 0.0])
    res = run_loop(_plant(), ctrl, sensor, LoopOptions(duration_s=0.02), np.random.default_rng(0))
    assert res.error is None
    arrivals = np.array([t for t, _ in ctrl.measured])
    captures = np.array([m.t_capture_s for _, m in ctrl.measured])
    # captures every 2 ms from t = 0; each arrives exactly 3 ms later (to round-off of k*h)
    np.testing.assert_allclose(captures, np.arange(len(captures)) * 2e-3, atol=1e-12)
    np.testing.assert_allclose(arrivals - captures, 3e-3, atol=1e-12)
    assert arrivals[-1] <= 0.02 + 1e-12 and res.frames == 11  # 0, 2, ..., 20 ms
    # the log holds the last arrived frame: at t = 4 ms only the frame of t = 0 has arrived
    t = res.log["t_s"]
    frame_t = res.log["frame_t_s"]
    assert np.isnan(frame_t[t < 3e-3 - 1e-12]).all()
    np.testing.assert_allclose(frame_t[np.isclose(t, 4e-3)], 0.0)
    np.testing.assert_allclose(frame_t[np.isclose(t, 5e-3)], 2e-3)


def test_torque_held_between_control_ticks():
    plant = _plant()
    ctrl = ScriptedController(lambda t: [np.sin(1e3 * t), 0.1], control_dt_s=2e-3)
    sensor = GroundTruthSensor(fps=1000.0, latency_s=0.7e-3)  # arrivals fall between control ticks
    res = run_loop(plant, ctrl, sensor, LoopOptions(duration_s=0.01, control_dt_s=2e-3),
                   np.random.default_rng(0))
    assert res.error is None
    # every chunk the plant integrated used the torque of the latest control tick at or before it
    for t0, _n, f in plant.applied:
        k = int(np.floor(t0 / 2e-3 + 1e-9))
        np.testing.assert_allclose(f, [np.sin(1e3 * k * 2e-3), 0.1], atol=1e-15)
    # total integrated time = duration, split at control ticks, captures and arrivals
    assert sum(n for _, n, _ in plant.applied) == 100
    assert len(plant.applied) > 5  # more chunks than control ticks (captures + arrivals split them)


def test_encoders_quantised():
    plant = _plant(encoder_resolution_m=1e-3)
    ctrl = ScriptedController(lambda t: [0.3, -0.2])
    res = run_loop(plant, ctrl, None, LoopOptions(duration_s=0.1), np.random.default_rng(0))
    q = np.array([s[1] for s in ctrl.steps])
    np.testing.assert_allclose(q / 1e-3, np.round(q / 1e-3), atol=1e-9)  # whole counts
    # the log keeps the true positions, which are not quantised, and are within half a count
    true = np.stack([res.log["q1"], res.log["q2"]], axis=1)
    assert np.max(np.abs(true - q)) <= 0.5e-3 + 1e-12
    assert np.any(np.abs(true - q) > 1e-6)


def test_saturation_counted_and_clipped():
    ctrl = ScriptedController(lambda t: [2.0 if t < 0.05 - 1e-12 else 0.5, 0.0])
    res = run_loop(_plant(force_max_N=1.0), ctrl, None, LoopOptions(duration_s=0.1),
                   np.random.default_rng(0))
    assert res.saturated_ticks == 50  # ticks at 0..49 ms
    assert res.log["tau1"].max() == 1.0
    kinds = [e["kind"] for e in res.events]
    assert kinds == ["saturation_start", "saturation_end"]


@pytest.mark.parametrize("field,kw", [
    ("control_dt_s", dict(opts=dict(control_dt_s=1.05e-3))),
    ("frame period", dict(fps=300.0)),
    ("latency_s", dict(latency_s=0.25e-4)),
    ("exposure_s", dict(exposure_s=1.5e-4 + 1e-5)),
])
def test_rate_not_multiple_of_physics_dt_is_refused(field, kw):
    opts = dict(duration_s=0.01, **kw.pop("opts", {}))
    sensor = GroundTruthSensor(**kw)
    ctrl = ScriptedController(lambda t: [0, 0], control_dt_s=opts.get("control_dt_s", 1e-3))
    with pytest.raises(ParameterError, match=field):
        run_loop(_plant(), ctrl, sensor, LoopOptions(**opts), np.random.default_rng(0))


def test_exposure_samples_span_the_exposure():
    sensor = GroundTruthSensor(fps=500.0, exposure_s=1e-3, blur_samples=3)
    ctrl = ScriptedController(lambda t: [0.0, 0.0])
    plant = _plant()
    run_loop(plant, ctrl, sensor, LoopOptions(duration_s=0.01), np.random.default_rng(0),
             q0=[0.0, 0.0], qd0=[0.1, 0.0])
    # constant velocity 0.1 m/s: samples at t_cap - 1 ms, - 0.5 ms, t_cap (clamped at 0)
    t_cap, samples = sensor.captures[2]
    np.testing.assert_allclose(samples[:, 0], 0.1 * (t_cap - np.array([1e-3, 0.5e-3, 0.0])), atol=1e-12)
    assert len(sensor.captures[0][1]) == 1  # first frame: all samples clamp to t = 0


def test_same_seed_same_log_and_other_seed_differs():
    def once(seed):
        sensor = GroundTruthSensor(fps=250.0, latency_s=4e-3, noise_px=0.5)
        res = run_loop(_plant(damping_N_s_per_m=0.1), ImagePD([80.0, 50.0]), sensor,
                       LoopOptions(duration_s=0.3), np.random.default_rng(seed))
        assert res.error is None
        return res.log.data

    a, b, c = once(7), once(7), once(8)
    assert np.array_equal(a, b, equal_nan=True)
    assert not np.array_equal(a, c, equal_nan=True)


def test_fault_midway_keeps_partial_log():
    ctrl = ScriptedController(lambda t: [0.1, 0.0], fail_at_s=0.05, error=TrackingLost("marker gone"))
    res = run_loop(_plant(), ctrl, GroundTruthSensor(), LoopOptions(duration_s=0.2),
                   np.random.default_rng(0))
    assert isinstance(res.error, TrackingLost)
    assert res.log.n_rows == 50  # ticks 0 .. 49 ms
    assert res.log["t_s"][-1] == pytest.approx(0.049)
    assert res.events[-1]["kind"] == "error" and "marker gone" in res.events[-1]["detail"]


def test_point_mass_matches_closed_form():
    # constant force 0.2 N on 0.2 kg from rest for 0.1 s: x = a t²/2 with a = 1 m/s²
    ctrl = ScriptedController(lambda t: [0.2, 0.0])
    res = run_loop(_plant(), ctrl, None, LoopOptions(duration_s=0.1), np.random.default_rng(0))
    t = res.log["t_s"]
    np.testing.assert_allclose(res.log["x_m"], 0.5 * t ** 2, rtol=1e-12, atol=1e-15)


def test_latency_jitter_delays_within_bounds_and_keeps_order():
    sensor = GroundTruthSensor(fps=500.0, latency_s=2e-3)
    ctrl = ScriptedController(lambda t: [0.0, 0.0])
    res = run_loop(_plant(), ctrl, sensor, LoopOptions(duration_s=0.2, latency_jitter_s=1e-3),
                   np.random.default_rng(3))
    assert res.error is None
    arrivals = np.array([t for t, _ in ctrl.measured])
    delays = arrivals - np.array([m.t_capture_s for _, m in ctrl.measured])
    assert np.all(np.diff(arrivals) >= 0)  # in capture order
    assert delays.min() >= 2e-3 - 1e-12 and delays.max() <= 3e-3 + 1e-12
    assert len(np.unique(np.round(delays, 6))) > 3  # it does jitter


def test_loop_gap_divergence_stops_run():
    class Gappy(PointMassPlant):
        def loop_gap_m(self):
            return 0.0 if self.t_s < 0.05 else 5e-3

    ctrl = ScriptedController(lambda t: [0.0, 0.0])
    res = run_loop(Gappy(PointMassParams(physics_dt_s=H)), ctrl, None, LoopOptions(duration_s=0.2),
                   np.random.default_rng(0))
    assert isinstance(res.error, SimulationDiverged) and "loop-closure gap" in str(res.error)
    # checked every gap_check_period_s = 10 ms: stops at the first check at or after 50 ms
    assert res.log["t_s"][-1] == pytest.approx(0.049)


# ----------------------------------------------------------------------------- the steppable simulator
def _noisy_run_parts(jitter_s=1e-3):
    sensor = GroundTruthSensor(fps=250.0, latency_s=4e-3, exposure_s=2e-3, blur_samples=3, noise_px=0.5)
    return (_plant(damping_N_s_per_m=0.1), ImagePD([80.0, 50.0]), sensor,
            LoopOptions(duration_s=0.2, latency_jitter_s=jitter_s))


@pytest.mark.parametrize("cut", [1, 3, 7, 1000])
def test_stepping_in_any_cut_gives_the_run_loop_log(cut):
    ref = run_loop(*_noisy_run_parts(), np.random.default_rng(5))
    sim = Simulator(*_noisy_run_parts())
    sim.reset(np.random.default_rng(5))
    steps = 0
    while sim.step(cut):
        steps += 1
    assert steps == (200 // cut if 201 % cut else 201 // cut - 1)  # 201 control updates in all
    res = sim.result
    assert res.error is None and sim.finished
    assert np.array_equal(res.log.data, ref.log.data, equal_nan=True)
    assert res.events == ref.events and res.frames == ref.frames and res.sim_s == ref.sim_s == pytest.approx(0.2)


def test_pause_point_state_is_what_the_controller_gets_next():
    sim = Simulator(*_noisy_run_parts(jitter_s=0.0))
    sim.reset(np.random.default_rng(1), q0=[0.01, -0.02], qd0=[0.05, 0.0])
    ctrl = sim.controller
    seen = []
    orig = ctrl.step

    def spy(t, q, qd):
        seen.append((t, q.copy(), qd.copy()))
        return orig(t, q, qd)
    ctrl.step = spy
    for k in range(30):
        s = sim.state()
        assert s.t_s == pytest.approx(k * 1e-3, abs=1e-15)
        np.testing.assert_array_equal(s.q, sim.plant.q)      # the plant has not moved since the pause
        sim.step()
        t, q_m, qd_m = seen[-1]
        assert t == s.t_s
        np.testing.assert_array_equal(q_m, s.q_meas)
        np.testing.assert_array_equal(qd_m, s.qd_meas)
    # frames captured every 4 ms arrive 4 ms later: at 29 ms the frame of 24 ms is the latest
    s = sim.state()
    assert s.frames_delivered == 7 and s.measurement.t_capture_s == pytest.approx(24e-3)
    assert s.last_valid is s.measurement


def test_pause_is_the_state_snapshot_in_one_call():
    """``pause()`` (what the Gymnasium env reads every step) gives the same time, frames and readings as
    ``state()`` at every pause, with and without a camera."""
    for with_camera in (True, False):
        plant, ctrl, sensor, opts = _noisy_run_parts(jitter_s=0.0)
        sim = Simulator(plant, ctrl, sensor if with_camera else None, opts)
        sim.reset(np.random.default_rng(1), q0=[0.01, -0.02], qd0=[0.05, 0.0])
        for _ in range(12):
            t, m, lv, n, q_m, qd_m, tau = sim.pause()
            s = sim.state()
            assert t == s.t_s and m is s.measurement and lv is s.last_valid and n == s.frames_delivered
            np.testing.assert_array_equal(np.asarray(q_m, dtype=float), s.q_meas)
            np.testing.assert_array_equal(np.asarray(qd_m, dtype=float), s.qd_meas)
            np.testing.assert_array_equal(np.asarray(tau, dtype=float), s.tau_Nm)
            sim.step()
        assert (n > 0) == with_camera and (m is not None) == with_camera
        # with frames the image PD acts: the torque read is the held one, not a fresh zero
        assert np.any(np.asarray(tau) != 0.0) == with_camera


def test_step_frame_pauses_where_a_new_frame_is_first_used():
    sim = Simulator(*_noisy_run_parts(jitter_s=0.0))
    sim.reset(np.random.default_rng(0))
    times = []
    while sim.step_frame():
        times.append(sim.t_s)
        assert sim.measurement.t_capture_s == pytest.approx(sim.t_s - 4e-3)
    # arrivals at 4, 8, ..., 200 ms: the last pauses at the final control tick, still to act
    np.testing.assert_allclose(times, np.arange(1, 51) * 4e-3, atol=1e-12)
    assert sim.result.log.n_rows == 201


def test_an_outside_torque_is_held_and_saturated_as_the_runner_does():
    ctrl = HeldController()   # the torque is set between steps: the controller as one pluggable piece
    sim = Simulator(_plant(force_max_N=1.0), ctrl, None, LoopOptions(duration_s=0.1))
    sim.reset(np.random.default_rng(0))
    for k in range(100):
        ctrl.tau = np.array([2.0 if k < 50 else 0.2, 0.0])   # 50 ticks over the limit
        assert sim.step()
    sim.step()   # the last control update (t = 0.1 s) ends the run
    assert sim.finished and sim.result.saturated_ticks == 50
    # 1 N for 50 ms, then 0.2 N for 50 ms on 0.2 kg from rest: v(0.1) = 5 * 0.05 + 1 * 0.05
    np.testing.assert_allclose(sim.result.log["tau1"][:50], 1.0)
    assert sim.plant.qd[0] == pytest.approx(0.3, rel=1e-12)


def test_a_fault_while_stepping_is_stored_and_the_run_ends():
    ctrl = ScriptedController(lambda t: [0.1, 0.0], fail_at_s=0.01, error=TrackingLost("marker gone"))
    sim = Simulator(_plant(), ctrl, GroundTruthSensor(), LoopOptions(duration_s=0.2))
    sim.reset(np.random.default_rng(0))
    while sim.step(4):
        pass
    assert isinstance(sim.result.error, TrackingLost) and sim.t_s == pytest.approx(0.01)
    assert sim.result.log.n_rows == 10 and sim.result.events[-1]["kind"] == "error"
    with pytest.raises(RuntimeError, match="reset"):
        sim.step()
    sim.reset(np.random.default_rng(0))   # a new run on the same parts
    assert sim.result.error is None and sim.result.log.n_rows == 0 and sim.step()


def test_step_frame_needs_a_camera():
    sim = Simulator(_plant(), ScriptedController(lambda t: [0, 0]), None, LoopOptions(duration_s=0.01))
    sim.reset(np.random.default_rng(0))
    with pytest.raises(ParameterError, match="no camera"):
        sim.step_frame()


# ----------------------------------------------------------------------------- options, counters, events (issue 18)
@pytest.mark.parametrize("field,value", [
    ("duration_s", 0.0), ("control_dt_s", -1e-3), ("encoder_velocity", "tacho"),
    ("max_loop_gap_m", 0.0), ("gap_check_period_s", float("nan")), ("latency_jitter_s", -1e-4),
])
def test_loop_options_refuse_a_bad_value_naming_the_field(field, value):
    """Each ``LoopOptions`` check names its own field (the message starts ``field = value``, the key is
    set), so a user sees which option to fix."""
    with pytest.raises(ParameterError, match=rf"^{field} = ") as info:
        LoopOptions(**{field: value})
    assert info.value.key == field


def test_controller_period_other_than_the_loops_is_refused_with_both_periods():
    """The controller's ``control_dt_s`` must be the loop's: the refusal names both periods."""
    ctrl = ScriptedController(lambda t: [0, 0], control_dt_s=2e-3)
    with pytest.raises(ParameterError, match=r"^control_dt_s = 0\.001 s differs from the controller's 0\.002 s$"):
        Simulator(_plant(), ctrl, None, LoopOptions(duration_s=0.01))


def test_misuse_messages_say_what_to_do():
    """``state()`` and ``step()`` before ``reset()``, ``step_frame()`` without a camera: refused, the
    messages in full."""
    sim = Simulator(_plant(), ScriptedController(lambda t: [0, 0]), None, LoopOptions(duration_s=0.01))
    assert sim.finished and sim.t_s == 0.0          # not started: nothing pending
    with pytest.raises(RuntimeError, match=r"^the simulator has not been started: call reset\(\) first$"):
        sim.state()
    with pytest.raises(RuntimeError, match=r"^the run has finished \(or was never started\): call reset\(\) first$"):
        sim.step()
    sim.reset(np.random.default_rng(0))
    with pytest.raises(ParameterError, match=r"^step_frame\(\) is not allowed: this loop has no camera "
                                             r"\(sensor = None\)$"):
        sim.step_frame()


def test_camera_less_loop_declares_no_camera_timing():
    """Without a sensor the schedule has no frame period, exposure or latency (what ``sim.sched`` tells a
    reader such as the env), and its blur samples are 1."""
    sim = Simulator(_plant(), ScriptedController(lambda t: [0, 0]), None, LoopOptions(duration_s=0.01))
    assert (sim.sched.frame_period_s, sim.sched.exposure_s, sim.sched.latency_s, sim.sched.blur_samples) == (
        None, 0.0, 0.0, 1)


class _DropoutSensor(GroundTruthSensor):
    """Ground truth, but the frames captured in ``[t0, t1]`` are invalid (marker not found)."""

    def __init__(self, t0, t1, **kw):
        super().__init__(**kw)
        self.t0, self.t1 = t0, t1

    def capture(self, t_s, p_WE_samples):
        m = super().capture(t_s, p_WE_samples)
        if self.t0 - 1e-12 <= t_s <= self.t1 + 1e-12:
            return Measurement(t_capture_s=t_s, uv_px=np.full(2, np.nan), valid=False, reason="no marker")
        return m


def test_marker_lost_and_found_events_at_the_arrivals_and_invalid_frames_counted():
    """Frames every 2 ms with 3 ms latency; those captured at 10, 12, 14, 16 ms are invalid.  By counting:
    16 frames (0..30 ms), 4 invalid; one ``marker_lost`` when the first invalid frame arrives (13 ms, its
    reason as detail) and one ``marker_found`` when the next valid one does (18 + 3 = 21 ms), nothing at
    the first frame (the marker counts as found at the start).  The log's ``valid`` column holds the
    last arrived frame's flag (0 before the first arrival), and ``last_valid`` stays on the 8 ms frame
    through the gap."""
    sensor = _DropoutSensor(10e-3, 16e-3, fps=500.0, latency_s=3e-3)
    ctrl = ScriptedController(lambda t: [0.0, 0.0])
    sim = Simulator(_plant(), ctrl, sensor, LoopOptions(duration_s=0.03))
    sim.reset(np.random.default_rng(0))
    sim.step(15)                                    # pause at 15 ms: the 12 ms frame (invalid) is the latest
    assert sim.t_s == pytest.approx(15e-3)
    assert not sim.measurement.valid and sim.measurement.t_capture_s == pytest.approx(12e-3)
    assert sim.last_valid.valid and sim.last_valid.t_capture_s == pytest.approx(8e-3)
    res = sim.run()
    assert res.error is None and res.frames == 16 and res.invalid_frames == 4
    assert [(e["kind"], round(e["t_s"] * 1e3, 9), e["detail"]) for e in res.events] == [
        ("marker_lost", 13.0, "no marker"), ("marker_found", 21.0, "")]
    t_ms = np.round(res.log["t_s"] * 1e3, 9)
    expected_valid = np.where((t_ms < 3) | ((t_ms >= 13) & (t_ms < 21)), 0.0, 1.0)
    np.testing.assert_array_equal(res.log["valid"], expected_valid)


def test_no_frame_before_the_first_arrival():
    """Until the first frame arrives (capture at 0 + 4 ms latency) there is no measurement and no valid
    one: None, not a placeholder, and no frame delivered."""
    sim = Simulator(*_noisy_run_parts(jitter_s=0.0))
    sim.reset(np.random.default_rng(0))
    for _ in range(4):                               # pauses at 0, 1, 2, 3 ms
        s = sim.state()
        assert s.measurement is None and s.last_valid is None and s.frames_delivered == 0
        assert sim.measurement is None and sim.last_valid is None
        sim.step()
    assert sim.frames_delivered == 1 and sim.measurement.t_capture_s == 0.0


def test_frame_sink_sees_every_frame_with_the_mean_of_its_exposure_samples():
    """At constant velocity v the samples of a frame captured at t_c > 1 ms are at t_c − 1, − 0.5 and
    − 0 ms, so their mean is v (t_c − 0.5 ms) (closed form); the first frame has one sample at 0.
    The sink sees each captured frame once, in capture order, the measurement the controller gets."""
    seen = []
    v = np.array([0.1, -0.05])
    sensor = GroundTruthSensor(fps=500.0, exposure_s=1e-3, blur_samples=3, latency_s=1e-3)
    ctrl = ScriptedController(lambda t: [0.0, 0.0])
    res = run_loop(_plant(), ctrl, sensor, LoopOptions(duration_s=0.01), np.random.default_rng(0),
                   qd0=v, frame_sink=lambda m, p: seen.append((m, np.array(p))))
    assert res.error is None and len(seen) == res.frames == 6
    t_cap = np.array([m.t_capture_s for m, _ in seen])
    np.testing.assert_allclose(t_cap, np.arange(6) * 2e-3, atol=1e-12)
    expected = np.maximum(t_cap - 0.5e-3, 0.0)[:, None] * v
    np.testing.assert_allclose(np.array([p for _, p in seen]), expected, atol=1e-15)
    assert all(a is b for (a, _), (_, b) in zip(seen, ctrl.measured))   # delivered in capture order


def test_error_event_names_the_exception_at_the_faulting_tick():
    """A fault in the controller at 50 ms: the ``error`` event at 50 ms, detail ``Type: message``."""
    ctrl = ScriptedController(lambda t: [0.1, 0.0], fail_at_s=0.05, error=TrackingLost("marker gone"))
    res = run_loop(_plant(), ctrl, None, LoopOptions(duration_s=0.1), np.random.default_rng(0))
    assert res.events == [{"t_s": pytest.approx(0.05), "kind": "error", "detail": "TrackingLost: marker gone"}]
    assert res.sim_s == pytest.approx(0.05)


def test_ctrl_c_is_an_interrupted_event_and_the_log_is_kept():
    """KeyboardInterrupt in the controller at 5 ms: ``RunInterrupted``, an ``interrupted`` event with detail
    ``Ctrl-C`` at 5 ms, the 5 rows before it kept."""
    ctrl = ScriptedController(lambda t: [0.1, 0.0], fail_at_s=0.005, error=KeyboardInterrupt())
    res = run_loop(_plant(), ctrl, None, LoopOptions(duration_s=0.1), np.random.default_rng(0))
    assert isinstance(res.error, RunInterrupted) and "at t = 0.0050 s" in str(res.error)
    assert res.events == [{"t_s": pytest.approx(0.005), "kind": "interrupted", "detail": "Ctrl-C"}]
    assert res.log.n_rows == 5


@pytest.mark.parametrize("where", ["q", "qd"])
def test_non_finite_state_stops_the_run_at_that_tick(where):
    """A plant whose state turns NaN (position) or inf (rate) from 30 ms on: SimulationDiverged at the
    30 ms control tick (checked every tick, before the controller), 30 rows kept."""
    class Blowup(PointMassPlant):
        def state_lists(self):
            q, qd = super().state_lists()
            if self.t_s >= 0.03 - 1e-9:
                (q if where == "q" else qd)[1] = np.nan if where == "q" else np.inf
            return q, qd

    ctrl = ScriptedController(lambda t: [0.0, 0.0])
    res = run_loop(Blowup(PointMassParams(physics_dt_s=H)), ctrl, None, LoopOptions(duration_s=0.1),
                   np.random.default_rng(0))
    assert isinstance(res.error, SimulationDiverged)
    assert str(res.error).startswith("non-finite plant state at t = 0.0300 s")
    assert res.log.n_rows == 30 and len(ctrl.steps) == 30


@pytest.mark.parametrize("period_s,rows", [(0.01, 50), (0.004, 52), (1e-4, 50)])
def test_loop_gap_checked_every_gap_check_period(period_s, rows):
    """The gap jumps to 5 mm at 50 ms; it is checked at the control ticks that are multiples of
    ``round(gap_check_period_s / control_dt_s)`` (at least every tick): the run stops at the first such
    tick at or after 50 ms, and the message gives the gap, the time and the limit in mm."""
    class Gappy(PointMassPlant):
        def loop_gap_m(self):
            return 0.0 if self.t_s < 0.05 - 1e-9 else 5e-3

    res = run_loop(Gappy(PointMassParams(physics_dt_s=H)), ScriptedController(lambda t: [0.0, 0.0]), None,
                   LoopOptions(duration_s=0.1, gap_check_period_s=period_s), np.random.default_rng(0))
    assert res.log.n_rows == rows
    assert str(res.error) == (f"loop-closure gap 5 mm at t = {rows * 1e-3:.4f} s exceeds "
                              "max_loop_gap_m = 1 mm")


@pytest.mark.parametrize("bad", [[np.nan, 0.0], np.inf])
def test_non_finite_torque_stops_the_run(bad):
    """A controller commanding NaN (per joint) or inf (one scalar for all) at 20 ms: SimulationDiverged
    there, the plant never gets it (20 rows, the held torque is the last finite one)."""
    ctrl = ScriptedController(lambda t: [0.1, 0.0] if t < 0.02 - 1e-12 else bad)
    sim = Simulator(_plant(), ctrl, None, LoopOptions(duration_s=0.1))
    sim.reset(np.random.default_rng(0))
    res = sim.run()
    assert isinstance(res.error, SimulationDiverged) and "commanded non-finite torque" in str(res.error)
    assert "at t = 0.0200 s" in str(res.error) and res.log.n_rows == 20
    np.testing.assert_array_equal(sim.tau_Nm, [0.1, 0.0])


def test_scalar_torque_is_applied_to_every_joint_and_saturated():
    """A controller returning one number: broadcast to both axes and clipped at ±1 N; 2 N for 0..4 ms
    (5 saturated ticks, events at 0 and 5 ms), then 0.5 N.  The position follows the held force in
    closed form on both axes: x = y = a1 t²/2 up to 5 ms, then a parabola with a2 from there."""
    ctrl = ScriptedController(lambda t: 2.0 if t < 0.005 - 1e-12 else 0.5)
    res = run_loop(_plant(force_max_N=1.0), ctrl, None, LoopOptions(duration_s=0.01), np.random.default_rng(0))
    assert res.error is None and res.saturated_ticks == 5
    assert res.events == [{"t_s": 0.0, "kind": "saturation_start", "detail": ""},
                          {"t_s": pytest.approx(0.005), "kind": "saturation_end", "detail": ""}]
    tau = np.where(res.log["t_s"] < 0.005 - 1e-12, 1.0, 0.5)
    np.testing.assert_array_equal(res.log["tau1"], tau)
    np.testing.assert_array_equal(res.log["tau2"], tau)
    np.testing.assert_array_equal(res.log["saturated"], (tau == 1.0).astype(float))
    t = res.log["t_s"]
    a1, a2, t1 = 1.0 / 0.2, 0.5 / 0.2, 0.005
    x = np.where(t <= t1, 0.5 * a1 * t ** 2, 0.5 * a1 * t1 ** 2 + a1 * t1 * (t - t1) + 0.5 * a2 * (t - t1) ** 2)
    np.testing.assert_allclose(res.log["x_m"], x, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(res.log["y_m"], x, rtol=1e-12, atol=1e-15)


def test_encoders_not_quantised_when_asked():
    """``quantize_encoders=False``: the controller gets the true positions, off the 1 mm encoder grid."""
    plant = _plant(encoder_resolution_m=1e-3)
    ctrl = ScriptedController(lambda t: [0.3, -0.2])
    res = run_loop(plant, ctrl, None, LoopOptions(duration_s=0.05, quantize_encoders=False),
                   np.random.default_rng(0))
    q = np.array([s[1] for s in ctrl.steps])
    np.testing.assert_array_equal(q, np.stack([res.log["q1"], res.log["q2"]], axis=1))
    assert np.max(np.abs(q / 1e-3 - np.round(q / 1e-3))) > 0.1


def test_safety_fence_stops_the_run_before_the_controller():
    """0.2 N on 0.2 kg from rest: x = t²/2 leaves a 0.1 mm disc at t = √2·10 ms ≈ 14.1 ms, so the fence
    trips at the 15 ms control tick, before the controller acts there (15 rows, 15 controller calls)."""
    ctrl = ScriptedController(lambda t: [0.2, 0.0])
    fence = SafetyRegion(center_m=(0.0, 0.0), radius_m=1e-4)
    res = run_loop(_plant(), ctrl, None, LoopOptions(duration_s=0.05, safety=fence), np.random.default_rng(0))
    assert isinstance(res.error, LeftSafeRegion)
    assert [(e["kind"], round(e["t_s"] * 1e3, 9)) for e in res.events] == [
        ("left_safe_region", 15.0), ("error", 15.0)]
    assert "end-effector at (0.00011, 0.00000) m" in res.events[0]["detail"]
    assert res.log.n_rows == 15 and len(ctrl.steps) == 15


def test_progress_bar_and_wall_time(capsys):
    """``progress=True``: the bar on stderr carries the label, starts at 0 % and closes at 100 % of the
    simulated time with a newline; ``wall_s`` is within the run's measured wall time."""
    t0 = time.perf_counter()
    res = run_loop(_plant(), ScriptedController(lambda t: [0, 0]), GroundTruthSensor(),
                   LoopOptions(duration_s=0.01, progress=True), np.random.default_rng(0), label="lbl")
    elapsed = time.perf_counter() - t0
    assert res.error is None and 0.0 < res.wall_s <= elapsed and res.sim_s == pytest.approx(0.01)
    err = capsys.readouterr().err
    assert err.startswith("\rlbl [") and "  0.0% 0.00/0.01 s sim" in err
    assert "100.0% 0.01/0.01 s sim" in err and err.endswith("\n")


def test_log_columns_are_named_in_order():
    """The log's columns, by name and in order: time, positions, rates, torques, the saturation flag, the
    end-effector, the held frame (with a camera), then the controller's own."""
    res = run_loop(_plant(), ScriptedController(lambda t: [0, 0]), GroundTruthSensor(), LoopOptions(duration_s=0.002),
                   np.random.default_rng(0))
    assert res.log.columns == ("t_s", "q1", "q2", "qd1", "qd2", "tau1", "tau2", "saturated", "x_m", "y_m",
                               "u_px", "v_px", "valid", "frame_t_s", "n_measure")
    res = run_loop(_plant(), ScriptedController(lambda t: [0, 0]), None, LoopOptions(duration_s=0.002),
                   np.random.default_rng(0))
    assert res.log.columns == ("t_s", "q1", "q2", "qd1", "qd2", "tau1", "tau2", "saturated", "x_m", "y_m",
                               "n_measure")


def test_zero_latency_frame_reaches_the_controller_before_it_acts_at_that_tick():
    """Latency 0: at a capture tick the order is capture, arrival, control, so every frame (from t = 0 on)
    is measured before the controller steps at its capture time, and the log row of that tick already
    holds it (``frame_t_s`` = t at 0, 2, 4 ... ms)."""
    calls = []

    class Recording(ScriptedController):
        def measure(self, t_s, m):
            calls.append(("measure", round(t_s * 1e3, 9)))
            super().measure(t_s, m)

        def step(self, t_s, q, qd):
            calls.append(("step", round(t_s * 1e3, 9)))
            return super().step(t_s, q, qd)

    res = run_loop(_plant(), Recording(lambda t: [0.0, 0.0]), GroundTruthSensor(fps=500.0, latency_s=0.0),
                   LoopOptions(duration_s=0.006), np.random.default_rng(0))
    assert calls == [("measure", 0.0), ("step", 0.0), ("step", 1.0), ("measure", 2.0), ("step", 2.0),
                     ("step", 3.0), ("measure", 4.0), ("step", 4.0), ("step", 5.0), ("measure", 6.0),
                     ("step", 6.0)]
    np.testing.assert_allclose(res.log["frame_t_s"], [0, 0, 2e-3, 2e-3, 4e-3, 4e-3, 6e-3], atol=1e-15)


def test_a_fault_at_the_first_tick_is_stored_with_its_time():
    """A non-finite start state: the run ends at ``reset`` with the error (t = 0 in the message and the
    event), no row written."""
    sim = Simulator(_plant(), ScriptedController(lambda t: [0, 0]), None, LoopOptions(duration_s=0.01))
    sim.reset(np.random.default_rng(0), q0=[np.nan, 0.0])
    res = sim.result
    assert sim.finished and isinstance(res.error, SimulationDiverged)
    assert str(res.error).startswith("non-finite plant state at t = 0.0000 s")
    assert [(e["t_s"], e["kind"]) for e in res.events] == [(0.0, "error")] and res.log.n_rows == 0


def test_latency_jitter_draws_every_whole_tick_from_zero_to_the_bound():
    """Jitter 0.3 ms = 3 ticks on 2 ms frames (so no frame is held back by an earlier one): over 100
    frames (0..198 ms) every extra delay 0, 1, 2, 3 ticks occurs (each with probability 1/4 per frame) and none
    other; their mean is near 1.5 ticks (4 standard errors: 1.5 ± 0.45)."""
    sensor = GroundTruthSensor(fps=500.0, latency_s=2e-3)
    ctrl = ScriptedController(lambda t: [0.0, 0.0])
    run_loop(_plant(), ctrl, sensor, LoopOptions(duration_s=0.2, latency_jitter_s=3e-4), np.random.default_rng(11))
    extra = np.round([(t - m.t_capture_s - 2e-3) / H for t, m in ctrl.measured], 6)
    assert len(extra) >= 99 and set(extra) == {0.0, 1.0, 2.0, 3.0}   # the 198 ms frame may arrive after 200 ms
    assert abs(extra.mean() - 1.5) < 0.45


def test_latency_jitter_not_a_multiple_of_the_physics_period_is_refused():
    with pytest.raises(ParameterError, match=r"^latency_jitter_s = 0\.00015 s is not allowed"):
        Simulator(_plant(), ScriptedController(lambda t: [0, 0]), GroundTruthSensor(),
                  LoopOptions(duration_s=0.01, latency_jitter_s=1.5e-4))


def test_state_end_effector_position_is_the_plants():
    """``state().p_WE_m`` is the true end-effector position at the pause: here x = v t (closed form)."""
    sim = Simulator(_plant(), ScriptedController(lambda t: [0.0, 0.0]), None, LoopOptions(duration_s=0.01))
    sim.reset(np.random.default_rng(0), q0=[0.01, 0.02], qd0=[0.5, 0.0])
    sim.step(4)
    np.testing.assert_allclose(sim.state().p_WE_m, [0.01 + 0.5 * 4e-3, 0.02], rtol=1e-12)


@pytest.mark.parametrize("mode", ["true", "difference"])
def test_encoder_velocity_modes(mode):
    """``encoder_velocity="true"``: the controller gets the true rates (v = a t under a held force);
    ``"difference"``: the true rate at the first tick, then the backward difference of the (1 µm)
    quantised positions over the control period."""
    plant = _plant(encoder_resolution_m=1e-6)
    ctrl = ScriptedController(lambda t: [0.2, -0.1])
    res = run_loop(plant, ctrl, None, LoopOptions(duration_s=0.02, encoder_velocity=mode),
                   np.random.default_rng(0), qd0=[0.01, 0.0])
    q = np.array([s[1] for s in ctrl.steps])
    qd = np.array([s[2] for s in ctrl.steps])
    t = res.log["t_s"][:, None]
    true_v = np.array([0.01, 0.0]) + np.array([1.0, -0.5]) * t
    if mode == "true":
        np.testing.assert_allclose(qd, true_v, rtol=1e-12, atol=1e-15)
    else:
        np.testing.assert_allclose(qd[0], [0.01, 0.0])
        np.testing.assert_allclose(qd[1:], np.diff(q, axis=0) / 1e-3, rtol=1e-12)
        assert np.max(np.abs(qd[1:] - true_v[1:])) > 1e-4   # it is not the true rate


def test_torques_as_plain_numbers_are_accepted():
    """A controller may return a list or a Python float (converted to float64): a list per joint, a float
    for all joints, clipped at ±1 N, the same held force on the plant."""
    for value, expected in (([0.5, 3], [0.5, 1.0]), (-2, [-1.0, -1.0])):
        res = run_loop(_plant(), HeldController(value), None, LoopOptions(duration_s=0.005), np.random.default_rng(0))
        assert res.error is None and res.saturated_ticks == 6
        np.testing.assert_array_equal(np.stack([res.log["tau1"], res.log["tau2"]], axis=1), [expected] * 6)


def test_held_torque_is_float_with_integer_limits():
    """A plant may give its limits as an integer array (``np.array([1, 1])`` N): the held torque the
    simulator reports (``tau_Nm``, ``pause()``, what the env reads) is still float64, ±1.0 when both
    axes saturate."""
    class IntLimits(PointMassPlant):
        def __init__(self):
            super().__init__(PointMassParams(physics_dt_s=H))
            self.tau_max_Nm = np.array([1, 1])

    sim = Simulator(IntLimits(), ScriptedController(lambda t: [2.0, -3.0]), None, LoopOptions(duration_s=0.005))
    sim.reset(np.random.default_rng(0))
    sim.step()
    assert sim.tau_Nm.dtype == np.float64 and sim.pause()[6].dtype == np.float64
    np.testing.assert_array_equal(sim.tau_Nm, [1.0, -1.0])
