"""Timing semantics of the runner (docs/theory.md, sampled-data loop): a point mass, a ground-truth camera."""

import numpy as np
import pytest

from robots.point_mass import PointMassParams, PointMassPlant
from tests.vservo.stubs import GroundTruthSensor, ImagePD, ScriptedController
from vsbase.errors import ParameterError, TrackingLost
from vservo.loop import LoopOptions, Simulator, run_loop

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
    from vsbase.errors import SimulationDiverged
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
    class Outside:
        """The torque is set between steps: the controller as one pluggable piece."""
        log_columns = ()
        control_dt_s = 1e-3
        tau = np.zeros(2)

        def reset(self):
            pass

        def measure(self, t, m):
            pass

        def step(self, t, q, qd):
            return self.tau

        def log_values(self):
            return ()

    ctrl = Outside()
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
