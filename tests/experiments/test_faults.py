"""Run-time faults end in their documented state (experiments.config, "Fault policies"), with the
log intact and the events recorded in summary.json and events.csv."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from experiments.visual import SquareExperiment
from vsbase.errors import SingularConfiguration
from vservo import cli
from vservo.runlog import RunLog
from vservo.session import execute

FAST = ["--set", "camera.render=false", "--quiet"]


def _read(out):
    summary = json.loads((out / "summary.json").read_text())
    with (out / "events.csv").open(newline="") as fh:
        events = list(csv.DictReader(fh))
    return summary, RunLog.from_csv(out / "log.csv"), events


def _kinds(events):
    return [e["kind"] for e in events]


def test_long_occlusion_stops_with_exit_4_and_keeps_the_log(tmp_path, capsys):
    # rendered and tracked: the marker is hidden from 0.3 s on; the last valid frame (captured at
    # 0.298 s) arrives at 0.300 s; 0.2 s later the run stops (TrackingLost), exit 4
    out = tmp_path / "occ"
    code = cli.main(["run", "square", "--out", str(out), "--quiet", "--set", "duration_s=1",
                     "--set", "faults.occlusion_start_s=0.3", "--set", "faults.occlusion_duration_s=1",
                     "--set", "controller.lost_timeout_s=0.2"])
    err = capsys.readouterr().err
    assert code == 4 and "TrackingLost" in err and "Traceback" not in err
    s, log, events = _read(out)
    assert s["status"] == "fault" and s["error"].startswith("TrackingLost")
    assert s["simulated_s"] == pytest.approx(0.501)
    assert log.n_rows == 501 and log["t_s"][-1] == pytest.approx(0.500)  # every tick up to the stop
    assert np.all(np.isfinite(log["q1"])) and np.all(np.isfinite(log["tau1"]))
    assert _kinds(events) == ["marker_lost", "error"] == [e["kind"] for e in s["events"]]
    assert float(events[0]["t_s"]) == pytest.approx(0.302) and "occluded" in events[0]["detail"]
    assert float(events[1]["t_s"]) == pytest.approx(0.501) and "lost_timeout_s = 0.2" in events[1]["detail"]
    assert s["event_counts"] == {"marker_lost": 1, "error": 1}
    valid = log["valid"]
    t = log["t_s"]
    assert np.all(valid[t < 0.002] == 0)  # no frame has arrived yet: nothing is invented
    assert np.all(valid[(t >= 0.002) & (t < 0.302)] == 1) and np.all(valid[t >= 0.302] == 0)
    assert s["invalid_frames"] == 101 and s["frames"] == 251  # captures 0.300 ... 0.500 s are invalid


@pytest.mark.parametrize("policy", ["hold", "decay", "stop"])
def test_short_occlusion_follows_the_invalid_policy_and_recovers(tmp_path, capsys, policy):
    out = tmp_path / policy
    code = cli.main(["run", "square", "--out", str(out), *FAST, "--set", "duration_s=0.5",
                     "--set", "faults.occlusion_start_s=0.2", "--set", "faults.occlusion_duration_s=0.1",
                     "--set", f"controller.invalid_policy={policy}", "--set", "controller.decay_tau_s=0.02"])
    assert code == 0, capsys.readouterr().err
    s, log, events = _read(out)
    assert s["status"] == "ok" and s["error"] is None and log.n_rows == 501
    assert _kinds(events) == ["marker_lost", "marker_found"]
    assert float(events[0]["t_s"]) == pytest.approx(0.202) and float(events[1]["t_s"]) == pytest.approx(0.302)
    assert s["invalid_frames"] == 50  # captures 0.200 ... 0.298 s
    t = log["t_s"]
    gap = (log["meas_valid"] == 0) & (t > 0.1)  # (before the first frame arrives, at 0.002 s, too)
    assert gap.sum() == 100 and t[gap][0] == pytest.approx(0.202) and t[gap][-1] == pytest.approx(0.301)
    I1, ux = log["intY1_px_s"], log["ux_N"]
    tau = np.stack([log["tau1"], log["tau2"], log["tau3"]], axis=1)
    if policy in ("hold", "decay"):
        assert np.ptp(I1[gap]) == 0.0  # integral frozen
    if policy == "hold":
        assert np.ptp(log["vt1"][gap]) == 0.0  # lead filter held
    assert np.all(np.isnan(log["u_px"][gap]))  # the log shows no feature while lost, under every policy
    if policy == "decay":
        u = np.abs(ux[gap])
        k = np.argmin(np.abs(t[gap] - (t[gap][0] + 0.04)))  # two time constants in
        assert u[k] == pytest.approx(u[0] * np.exp(-(t[gap][k] - t[gap][0]) / 0.02), rel=1e-6)
    if policy == "stop":
        assert np.all(tau[gap] == 0.0)  # zero torque while the marker is lost
    assert np.any(tau[t > 0.35] != 0.0)  # the law acts again once the marker is back


def test_dropped_frames_are_invalid_with_their_reason(tmp_path, capsys):
    out = tmp_path / "drop"
    assert cli.main(["run", "square", "--out", str(out), "--quiet", "--set", "duration_s=0.3",
                     "--set", "faults.drop_prob=0.2", "--set", "seed=3"]) == 0, capsys.readouterr().err
    s, log, events = _read(out)
    assert 0.1 * s["frames"] < s["invalid_frames"] < 0.35 * s["frames"]
    lost = [e for e in events if e["kind"] == "marker_lost"]
    assert lost and all(e["detail"] == "dropped frame" for e in lost)
    assert s["event_counts"]["marker_lost"] == len(lost)
    bad = (log["valid"] == 0) & (log["t_s"] > 0.01)
    assert np.any(bad) and np.all(np.isnan(log["u_px"][bad]))  # no invented feature in the log


def test_salt_and_pepper_noise_no_longer_invalidates_frames(tmp_path, capsys):
    # issue 12 changed this (it used to give "several candidates" frames): the tracker selects the marker
    # among the salt specks, so the injected fault leaves (almost) every frame valid
    out = tmp_path / "sp"
    assert cli.main(["run", "square", "--out", str(out), "--quiet", "--set", "duration_s=0.3",
                     "--set", "faults.salt_pepper=0.02"]) == 0, capsys.readouterr().err
    s, log, events = _read(out)
    assert s["status"] == "ok" and s["invalid_frames"] <= 0.01 * s["frames"]


def test_latency_jitter_delays_frames_within_its_bound(tmp_path, capsys):
    def delays(out, jitter):
        code = cli.main(["run", "square", "--out", str(out), *FAST, "--set", "duration_s=0.3",
                         "--set", f"faults.latency_jitter_s={jitter}"])
        assert code == 0, capsys.readouterr().err
        s, log, _ = _read(out)
        ft = log["frame_t_s"]
        new = np.flatnonzero(np.diff(ft) != 0) + 1  # first tick that sees each frame
        d = log["t_s"][new] - ft[new]
        return s, d[np.isfinite(d)]

    s0, d0 = delays(tmp_path / "j0", 0)
    s1, d1 = delays(tmp_path / "j1", 0.004)
    # nominal: 1 frame of latency (2 ms), seen at the next control tick at most 1 ms later
    assert d0.min() >= 0.002 - 1e-9 and d0.max() <= 0.003 + 1e-9
    assert d1.min() >= 0.002 - 1e-9 and d1.max() <= 0.002 + 0.004 + 0.001 + 1e-9
    assert np.mean(d1) > np.mean(d0) + 0.001
    assert any("latency_jitter_s" in n for n in s1["notes"])
    assert "latency_jitter_s = 0.004" in (tmp_path / "j1" / "config.toml").read_text()


def test_saturation_is_counted(tmp_path, capsys):
    out = tmp_path / "sat"
    # (the safety region off: with this gain the end-effector leaves the default 18 mm disc within 0.2 s)
    code = cli.main(["run", "square", "--out", str(out), *FAST, "--uncertified", "--set", "duration_s=0.2",
                     "--set", "controller.k1=1e-3", "--set", "safety.enabled=false"])
    assert code == 0, capsys.readouterr().err
    s, log, events = _read(out)
    assert s["saturated_fraction"] > 0.1
    assert s["saturated_fraction"] == pytest.approx(log["saturated"].mean())
    assert "saturation_start" in _kinds(events)
    assert np.max(np.abs(log["tau1"])) <= 1.0 + 1e-12  # clipped at the 3-RRR's limit


# ----------------------------------------------------------------------------- plant / model faults


class _Proxy:
    def __init__(self, inner):
        self._inner = inner

    def __getattr__(self, name):
        return getattr(self._inner, name)


class _NaNPlant(_Proxy):
    """The plant's state turns NaN from ``t_fail`` on (a diverged integrator)."""

    def __init__(self, inner, t_fail):
        super().__init__(inner)
        self.t_fail = t_fail

    @property
    def q(self):
        q = self._inner.q
        return q * np.nan if self._inner.t_s >= self.t_fail - 1e-12 else q

    def state_lists(self):   # what the runner reads (the Plant contract: the values of q, qd)
        q, qd = self._inner.state_lists()
        return ([x * float("nan") for x in q] if self._inner.t_s >= self.t_fail - 1e-12 else q), qd


class _SingularController(_Proxy):
    """The control law meets a singularity (SingularConfiguration from the model) at its ``n``-th step."""

    def __init__(self, inner, n):
        super().__init__(inner)
        self.calls, self.n = 0, n

    def reset(self):
        self.calls = 0
        self._inner.reset()

    def step(self, t_s, q, qd):
        self.calls += 1
        if self.calls > self.n:
            raise SingularConfiguration("parallel singularity: sin(θ3 − θ4) = 1e-9")
        return self._inner.step(t_s, q, qd)


class _Faulty(SquareExperiment):
    name = "square-faulty"

    def __init__(self, kind):
        self.kind = kind

    def build(self, cfg):
        setup = super().build(cfg)
        if self.kind == "nan":
            setup.plant = _NaNPlant(setup.plant, 0.1)
        else:
            setup.controller = _SingularController(setup.controller, 100)
        return setup


@pytest.mark.parametrize("kind, error", [("nan", "SimulationDiverged"), ("singular", "SingularConfiguration")])
def test_plant_divergence_and_singularity_stop_with_exit_4_and_the_log(tmp_path, kind, error):
    exp = _Faulty(kind)
    cfg = exp.resolve_config(None, ["duration_s=0.3", "camera.render=false"])
    o = execute(exp, cfg, tmp_path / kind, progress=False, echo=lambda s: None)
    assert o.exit_code == 4
    s, log, events = _read(tmp_path / kind)
    assert s["status"] == "fault" and s["error"].startswith(error)
    assert log.n_rows == 100 and log["t_s"][-1] == pytest.approx(0.099)  # ticks 0 ... 99 ms
    assert np.all(np.isfinite(log["q1"]))  # nothing invented after the fault
    assert events[-1]["kind"] == "error" and error in events[-1]["detail"]
    assert float(events[-1]["t_s"]) == pytest.approx(0.1)


def test_salt_and_pepper_with_the_median_prefilter_keeps_tracking(tmp_path):
    from vservo import experiment
    from vservo.session import execute
    exp = experiment.get("square")
    cfg = exp.resolve_config(None, ["duration_s=1.5", "faults.salt_pepper=0.05", "camera.tracker_median_px=3"])
    o = execute(exp, cfg, tmp_path / "r", progress=False, echo=lambda s: None)
    assert o.exit_code == 0 and o.summary["invalid_frames"] == 0
    assert o.summary["max_error_before_switch_px"] < 0.5



# ----------------------------------------------------------------------------- the fault table


def _travel_mm(log, events):
    """Largest distance [mm] of the end-effector from its start: every logged tick, and the position the
    safety region reported when it stopped the run (the tick that tripped it is not logged)."""
    x, y = log["x_m"], log["y_m"]
    d = float(np.max(np.hypot(x - x[0], y - y[0]))) * 1e3
    for e in events:
        if e["kind"] == "left_safe_region":
            d = max(d, float(e["detail"].split(" mm from")[0].rsplit(" ", 1)[-1]))
    return d


FAULT_TABLE = [
    ("salt-and-pepper 5 %", ["faults.salt_pepper=0.05"]),
    ("salt-and-pepper 5 %, decay", ["faults.salt_pepper=0.05", "controller.invalid_policy=decay"]),
    ("salt-and-pepper 5 %, stop", ["faults.salt_pepper=0.05", "controller.invalid_policy=stop"]),
    ("90 % dropped frames", ["faults.drop_prob=0.9"]),
    ("occlusion window, shorter than the timeout", ["faults.occlusion_start_s=0.3",
                                                   "faults.occlusion_duration_s=0.3"]),
    ("occlusion window, longer than the timeout", ["faults.occlusion_start_s=0.3",
                                                  "faults.occlusion_duration_s=2"]),
    ("random flicker (half the frames)", ["faults.drop_prob=0.5", "seed=7"]),
]


@pytest.mark.parametrize("case, sets", FAULT_TABLE, ids=[c for c, _ in FAULT_TABLE])
def test_fault_table_never_drives_the_robot_away_nor_ends_in_a_model_error(tmp_path, case, sets):
    # the end-effector stays within 20 mm of its start and the run completes, or stops with exit 4
    # naming tracking loss or the safety region (default safety.radius_m = 18 mm), never a model error
    from vservo import experiment
    exp = experiment.get("square")
    cfg = exp.resolve_config(None, ["duration_s=1.5", *sets])
    o = execute(exp, cfg, tmp_path / "r", progress=False, plots=False, echo=lambda s: None)
    s, log, events = _read(tmp_path / "r")
    assert o.exit_code in (0, 4), (case, s["error"])
    if o.exit_code == 4:
        assert s["error"].split(":")[0] in ("TrackingLost", "LeftSafeRegion"), (case, s["error"])
        if s["error"].startswith("LeftSafeRegion"):
            assert "left_safe_region" in _kinds(events)
    else:
        assert s["status"] == "ok" and s["simulated_s"] == pytest.approx(1.5)
    assert not any(k in (s["error"] or "") for k in ("UnreachablePoint", "SingularConfiguration"))
    assert _travel_mm(log, events) <= 20.0, case


class _Runaway(_Proxy):
    """The law, plus a constant torque that drives the end-effector away (a controller gone wrong)."""

    def step(self, t_s, q, qd):
        return np.asarray(self._inner.step(t_s, q, qd)) + np.array([0.4, -0.4, 0.4])


class _RunawayExperiment(SquareExperiment):
    name = "square-runaway"

    def build(self, cfg):
        setup = super().build(cfg)
        setup.controller = _Runaway(setup.controller)
        return setup


def test_safety_region_stops_a_runaway_before_the_model_fails(tmp_path):
    exp = _RunawayExperiment()
    cfg = exp.resolve_config(None, ["duration_s=1", "camera.render=false"])
    o = execute(exp, cfg, tmp_path / "fenced", progress=False, plots=False, echo=lambda s: None)
    s, log, events = _read(tmp_path / "fenced")
    assert o.exit_code == 4 and s["error"].startswith("LeftSafeRegion"), s["error"]
    assert _kinds(events)[-2:] == ["left_safe_region", "error"]
    assert float(events[-2]["t_s"]) == pytest.approx(s["simulated_s"])
    x, y = log["x_m"], log["y_m"]
    d = np.hypot(x - x[0], y - y[0])
    assert d.max() <= 0.018 and d[-1] > 0.015  # every logged tick inside; it was on its way out
    assert 18.0 < _travel_mm(log, events) < 20.0  # tripped within one control tick past the rim
    assert s["safety_region"] == {"shape": "disc", "center_m": pytest.approx([x[0], y[0]], abs=1e-6),
                                  "radius_m": 0.018}
    # without the fence the same run goes well past 20 mm, or ends in an error of the model or the plant
    cfg = exp.resolve_config(None, ["duration_s=1", "camera.render=false", "safety.enabled=false"])
    o = execute(exp, cfg, tmp_path / "open", progress=False, plots=False, echo=lambda s: None)
    s, log, events = _read(tmp_path / "open")
    assert "left_safe_region" not in _kinds(events)
    assert o.exit_code == 4 or _travel_mm(log, events) > 20.0
