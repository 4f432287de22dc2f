"""The Gymnasium environments against the lab they wrap: the same loop as ``vservo run``."""

from __future__ import annotations

import re
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from vsbase import errors
from vsbase.errors import ParameterError, RunInterrupted, TrackingLost, VServoError
from vservo import experiment
from vservo.envs import IBVSPIDPolicy
from vservo.loop import run_loop
from vservo.runlog import RunLog

ROOT = Path(__file__).resolve().parents[3]


def _episode(env, policy, seed=None, max_steps=None):
    """Run an episode; the observations, rewards and the last step's flags and info."""
    obs, info = env.reset(seed=seed)
    out, rewards, n = [obs], [], 0
    while True:
        obs, r, term, trunc, info = env.step(policy(obs, info))
        out.append(obs)
        rewards.append(r)
        n += 1
        if term or trunc or (max_steps is not None and n >= max_steps):
            return out, rewards, term, trunc, info


def _runner(name, sets):
    """``vservo run``'s loop (in memory) at the configuration ``sets``."""
    exp = experiment.get(name)
    s = exp.build(exp.resolve_config(None, sets))
    return run_loop(s.plant, s.controller, s.sensor, s.options, np.random.default_rng(s.seed), q0=s.q0, qd0=s.qd0)


def test_observation_is_the_lab_at_the_pause(make_env):
    env = make_env(duration_s=0.3, action_type="torque")
    obs, info = env.reset(seed=0)
    sim = env.unwrapped.simulator
    assert info["t_s"] == 0.0 and obs["valid"] == 0 and np.all(obs["features_px"] == 0.0)
    np.testing.assert_array_equal(obs["q_rad"], sim.q_meas)
    # default latency: one frame (2 ms) — the frame captured at 0 arrives at t = 2 ms
    for k in range(1, 6):
        obs, r, term, trunc, info = env.step(np.zeros(3))
        assert info["t_s"] == pytest.approx(1e-3 * k, abs=1e-15) and not (term or trunc)
        m = sim.measurement
        if k < 2:
            assert m is None and info["frames"] == 0
        else:
            assert obs["valid"] == 1
            np.testing.assert_array_equal(obs["features_px"], m.uv_px)
            assert obs["age_s"][0] == pytest.approx(info["t_s"] - m.t_capture_s)
            assert info["frames"] == (1 if k % 2 == 0 else 0)
        np.testing.assert_array_equal(obs["reference_px"], env.unwrapped.reference.xy(info["t_s"]))
        assert r == pytest.approx(-np.hypot(*(obs["reference_px"] - obs["features_px"])) if k >= 2 else 0.0)


@pytest.mark.parametrize("action_type", ["torque", "force"])
def test_reference_policy_reproduces_the_runner_exactly(make_env, action_type):
    # torque: through gaps too; force: while tracked (the blind policies brake in joint space, see IBVSPIDPolicy)
    sets = {"duration_s": 0.4, "camera.noise_std": 2.0, **({"faults.drop_prob": 0.2} if action_type == "torque"
                                                          else {})}
    env = make_env(action_type=action_type, **sets)
    _, _, term, trunc, _ = _episode(env, IBVSPIDPolicy(env))
    assert trunc and not term
    ref = _runner("square", [f"{k}={v}" for k, v in sets.items()])
    log, rlog = env.unwrapped.log, ref.log
    assert log.n_rows == rlog.n_rows - 1   # the runner's last row: the torque at t = duration, never applied
    for col in log.columns:   # bit-identical: the same loop, the same generator, the same law
        np.testing.assert_array_equal(log[col], rlog[col][:-1], err_msg=col)
    if action_type == "torque":
        assert sum(e["kind"] == "marker_lost" for e in env.unwrapped.simulator.result.events) > 3


def test_reference_policy_reproduces_vservo_run_log_csv(make_env, tmp_path):
    from vservo.cli import main
    out = tmp_path / "run"
    assert main(["run", "square", "--set", "duration_s=0.4", "--no-plots", "--quiet", "--out", str(out)]) == 0
    csv = RunLog.from_csv(out / "log.csv")
    env = make_env(duration_s=0.4, action_type="torque")
    _episode(env, IBVSPIDPolicy(env), seed=None)   # the first reset without a seed: the config's seed
    log = env.unwrapped.log
    for col in log.columns:   # log.csv holds 10 significant digits
        np.testing.assert_allclose(log[col], csv[col][:-1], rtol=1e-9, atol=1e-300, err_msg=col)


def test_reference_policy_on_the_five_bar(make_env):
    env = make_env("vservo/SquareFiveBar-v0", duration_s=0.3)   # force action, gravity compensation on
    _episode(env, IBVSPIDPolicy(env))
    ref = _runner("square-fivebar", ["duration_s=0.3"])
    for col in env.unwrapped.log.columns:
        np.testing.assert_array_equal(env.unwrapped.log[col], ref.log[col][:-1], err_msg=col)


def test_same_seed_same_observations_other_seed_differs(make_env):
    env = make_env(duration_s=0.05, **{"faults.drop_prob": 0.3, "camera.noise_std": 3.0})
    actions = np.random.default_rng(1).uniform(-1.0, 1.0, (40, 2))

    def run(seed):
        it = iter(actions)
        obs, rewards, *_ = _episode(env, lambda o, i: next(it), seed=seed, max_steps=40)
        return obs, rewards

    (a, ra), (b, rb), (c, _) = run(3), run(3), run(4)
    for oa, ob in zip(a, b):
        for k in oa:
            np.testing.assert_array_equal(oa[k], ob[k])
    assert ra == rb
    assert any(not np.array_equal(oa["features_px"], oc["features_px"]) for oa, oc in zip(a, c))


def test_terminates_when_tracking_is_lost_where_the_runner_stops(make_env):
    sets = {"duration_s": 0.5, "faults.occlusion_start_s": 0.1, "faults.occlusion_duration_s": 1.0,
            "controller.lost_timeout_s": 0.05}
    env = make_env(action_type="torque", **sets)
    _, _, term, trunc, info = _episode(env, IBVSPIDPolicy(env))
    assert term and not trunc and info["error"].startswith("TrackingLost")
    assert [e["kind"] for e in info["events"]] == ["error"]
    ref = _runner("square", [f"{k}={v}" for k, v in sets.items()])
    assert isinstance(ref.error, TrackingLost)
    assert env.unwrapped.log.n_rows == ref.log.n_rows   # the same last tick
    assert info["t_s"] == pytest.approx(ref.sim_s)
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros(3))


@pytest.mark.parametrize("action_type,action", [("force", [30.0, 0.0]), ("torque", [-1.0, 0.0, 1.0])])
def test_terminates_when_the_robot_leaves_its_safe_region(make_env, action_type, action):
    # A constant push drives the robot out of its workspace: the run stops on a lab fault, one that
    # `vservo run` maps to exit 4.  With vsbase.errors.LeftSafeRegion (the runner's safe-region
    # check) that check ends the run first; without it, the model's or the plant's error does.
    env = make_env(duration_s=2.0, action_type=action_type)
    _, _, term, trunc, info = _episode(env, lambda o, i: np.array(action))
    err = env.unwrapped.simulator.result.error
    assert term and not trunc and info["t_s"] < 1.0
    assert isinstance(err, VServoError) and not isinstance(err, RunInterrupted)
    assert info["error"] == f"{type(err).__name__}: {err}"
    left = getattr(errors, "LeftSafeRegion", None)
    if left is not None:
        assert isinstance(err, left)


def test_a_bug_in_the_loop_propagates(make_env, monkeypatch):
    env = make_env(duration_s=0.05, action_type="torque")
    env.reset(seed=0)
    sim = env.unwrapped.simulator

    def broken(t, q, qd):
        raise ZeroDivisionError("not a lab fault")
    monkeypatch.setattr(env.unwrapped._actor, "step", broken)
    with pytest.raises(ZeroDivisionError):
        env.step(np.zeros(3))
    assert sim.finished


@pytest.mark.parametrize("kwargs,match", [
    ({"camera.fsp": 250.0}, "did you mean 'camera.fps'"),
    ({"action_typ": "torque"}, "environment's own arguments: .*action_type"),
    ({"camera.fps": -5.0}, r"camera.fps = -5.0 is not allowed"),
    ({"camera.fps": 300.0}, "multiple of physics_dt_s"),
    ({"faults.drop_prob": 1.5}, r"faults.drop_prob = 1.5 is not allowed"),
    ({"action_type": "velocity"}, "action_type = 'velocity' is not allowed: expected one of 'force', 'torque'"),
    ({"obs_type": "pixels"}, "obs_type = 'pixels' is not allowed"),
    ({"agent_dt_s": 1.5e-3}, "agent_dt_s = 0.0015 s is not allowed: .*multiple of control_dt_s"),
    ({"agent_dt_s": -1.0}, "agent_dt_s = -1.0 is not allowed"),
    ({"render_mode": "ansi"}, "render_mode = 'ansi' is not allowed"),
    ({"obs_type": "image", "camera.render": False}, "obs_type = 'image' is not allowed with camera.render = false"),
    ({"torque_penalty": -1.0}, "torque_penalty = -1.0 is not allowed"),
])
def test_bad_keyword_arguments_give_clear_errors(kwargs, match):
    with warnings.catch_warnings():   # gymnasium.make warns of an unlisted render_mode before the env refuses it
        warnings.simplefilter("ignore", UserWarning)
        with pytest.raises(ParameterError, match=match):
            gym.make("vservo/Square-v0", **kwargs)


def test_bad_actions_are_refused(make_env):
    env = make_env(duration_s=0.05)
    env.reset(seed=0)
    with pytest.raises(ParameterError, match=r"shape \(3,\) is not allowed: expected a Cartesian force"):
        env.step(np.zeros(3))
    with pytest.raises(ParameterError, match="expected finite numbers"):
        env.step(np.array([np.nan, 0.0]))


def test_agent_step_holds_the_action_over_control_ticks(make_env):
    env = make_env(duration_s=0.1, action_type="torque", agent_dt_s=5e-3)
    obs, info = env.reset(seed=0)
    a = np.array([0.02, -0.01, 0.005])   # small: the robot stays inside its safety region for the 0.1 s
    obs, _, _, _, info = env.step(a)
    assert info["t_s"] == pytest.approx(5e-3)
    log = env.unwrapped.log
    assert log.n_rows == 5   # five control ticks, each with the held action
    np.testing.assert_array_equal(np.stack([log["tau1"], log["tau2"], log["tau3"]], axis=1), np.tile(a, (5, 1)))
    n = 1
    while True:
        n += 1
        if env.step(a)[3]:   # truncated
            break
    assert n == 20   # 0.1 s in steps of 5 ms


def test_image_observation_is_the_delivered_frame(make_env):
    from camera import Tracker
    env = make_env(duration_s=0.02, obs_type="image")
    obs, info = env.reset(seed=0)
    assert obs["image"].shape == (128, 128) and obs["image"].dtype == np.uint8 and not obs["image"].any()
    checked = 0
    while True:
        obs, _, term, trunc, info = env.step(np.zeros(2))
        if info["frames"]:
            res = Tracker().track(obs["image"])   # the tracker on the observed image: the observed feature
            assert res.valid == bool(obs["valid"])
            np.testing.assert_allclose(res.uv_px, obs["features_px"], atol=1e-9)
            checked += 1
        if term or trunc:
            break
    assert checked == 10


def test_render_is_the_video_overlay(make_env):
    env = make_env(duration_s=0.05, render_mode="rgb_array")
    obs, info = env.reset(seed=0)
    for _ in range(10):
        obs, *_ = env.step(np.zeros(2))
    img = env.render()
    assert img.shape == (512, 512, 3) and img.dtype == np.uint8
    u, v = obs["reference_px"]
    cu, cv = int(round((u + 0.5) * 4 - 0.5)), int(round((v + 0.5) * 4 - 0.5))
    assert tuple(img[cv, cu + 3]) == (0, 220, 0)   # the reference's green cross (RGB)
    fu, fv = obs["features_px"]
    ring = img[int(round((fv + 0.5) * 4 - 0.5)) - 8, int(round((fu + 0.5) * 4 - 0.5))]
    assert ring[0] > 150 and ring[2] < 100   # the measured centroid's red circle


def test_the_readmes_cartesian_pd_reaches_the_target(monkeypatch):
    # the README's own Gymnasium example, run as written (a user's Cartesian PD on the image features);
    # gym.make is wrapped only to record each step's image error
    readme = (Path(__file__).resolve().parents[3] / "README.md").read_text()
    block = next(b for b in re.findall(r"```python\n(.*?)```", readme, flags=re.DOTALL) if "gymnasium" in b)
    errors_px = []

    class Record(gym.Wrapper):
        def step(self, action):
            out = self.env.step(action)
            errors_px.append((out[4]["t_s"], out[4]["image_error_px"]))
            return out
    real_make = gym.make
    monkeypatch.setattr(gym, "make", lambda *a, **k: Record(real_make(*a, **k)))
    ns: dict = {}
    exec(compile(block, "README.md", "exec"), ns)
    assert ns["truncated"] and not ns["terminated"]
    t, err = np.array(errors_px).T
    assert err.max() > 5.0                                     # the reference moved away first ...
    assert err[(t > 1.0) & (t < 1.25)].max() < 0.01            # ... and the marker is on it before v switches


def test_module_colon_id_needs_no_import(make_env):
    # a fresh interpreter: gymnasium imports vservo.envs itself to find the id, and the environment's
    # own validation answers (a bad action_type: refused before the experiment is loaded, so this is quick)
    code = ("import gymnasium as gym\ntry:\n    gym.make('vservo.envs:Square-v0', action_type='velocity')\n"
            "except Exception as exc:\n    print(type(exc).__name__, exc)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         env={"PYTHONPATH": str(ROOT), "PATH": ""}, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("ParameterError action_type = 'velocity' is not allowed")
    env = make_env("vservo.envs:Square-v0", duration_s=0.05)
    assert type(env.unwrapped).__name__ == "VServoEnv" and env.unwrapped.experiment.name == "square"


def test_async_vector_env_matches_single_envs(make_env):
    vec = gym.make_vec("vservo/Square-v0", num_envs=2, vectorization_mode="async", duration_s=0.05)
    try:
        obs, info = vec.reset(seed=[5, 5])
        actions = np.random.default_rng(0).uniform(-2.0, 2.0, (20, 2, 2))
        got = []
        for a in actions:
            obs, r, term, trunc, info = vec.step(a)
            got.append(obs)
    finally:
        vec.close()
    single = make_env(duration_s=0.05)
    for j in range(2):
        o, _ = single.reset(seed=5)
        for k, a in enumerate(actions):
            o, *_ = single.step(a[j])
            for key in o:
                np.testing.assert_array_equal(got[k][key][j], o[key], err_msg=key)
