"""IBVS-PID on an analytic stand-in robot: a point mass driven through a constant 3×2 S."""

import math

import numpy as np
import pytest

from vsbase.errors import ConfigurationRefused, ParameterError, TrackingLost
from vsbase.measurement import Measurement
from vsbase.planar import PlanarCamera
from vservo.ibvs import IBVSPID, IBVSPIDGains, IBVSPIDOptions
from vservo.references import ConstantReference

S3 = np.array([[7.0, 1.0], [-3.0, 6.0], [-4.0, -6.5]])   # rad/m, full rank
M0 = np.array([[0.22, 0.02], [0.02, 0.24]])               # kg


class PointMassRobot:
    """``M Ẍ = Sᵀ τ`` with constant M and S (and optional joint 'gravity' torques)."""

    def __init__(self, M=M0, S=S3, g=None):
        self.M, self.S = np.asarray(M, float), np.asarray(S, float)
        self.n_active = self.S.shape[0]
        self.g = np.zeros(self.n_active) if g is None else np.asarray(g, float)

    def actuation_jacobian(self, q):
        return self.S

    def actuation_rows(self, q):   # the contract's plain-float form of actuation_jacobian, which the law calls
        return self.S.tolist()

    def task_mass_matrix(self, p):
        return self.M

    def task_coriolis_matrix(self, p, v):
        return np.zeros((2, 2))

    def gravity(self, q):
        return self.g

    def gravity_floats(self, q):
        return self.g.tolist()


def simulate(ctrl, robot, cam, *, Tc=1e-3, Tf=1e-3, latency=0.0, T=3.0, x0=(0.01, -0.005),
             invalid=lambda k: False, force=None, v0=(0.0, 0.0), rates=False, vel=None):
    """Exact ZOH point mass; frames every Tf (instantaneous), delivered after `latency`; the runner's order
    (capture, arrivals, control).  ``rates``: give the controller the joint rates ``q̇ = S ẋ`` (else 0);
    ``vel``: a list that receives ẋ at the start of every tick.
    Returns positions [m] and torques."""
    nf, nL = round(Tf / Tc), round(latency / Tc)
    Minv = np.linalg.inv(robot.M)
    x, v = np.array(x0, float), np.array(v0, float)
    pending, xs, taus = [], [], []
    ctrl.reset()
    for j in range(int(round(T / Tc))):
        t = j * Tc
        if j % nf == 0:
            k = j // nf
            bad = invalid(k)
            uv = np.full(2, np.nan) if bad else cam.to_image(x)
            pending.append((j + nL, Measurement(t, uv, not bad, "no blob" if bad else "")))
        while pending and pending[0][0] <= j:
            ctrl.measure(t, pending.pop(0)[1])
        qd = robot.S @ v if rates else np.zeros(robot.n_active)
        if vel is not None:
            vel.append(v.copy())
        tau = ctrl.step(t, np.zeros(robot.n_active), qd)
        f = robot.S.T @ tau + (0 if force is None else force)
        acc = Minv @ f
        x, v = x + Tc * v + 0.5 * Tc * Tc * acc, v + Tc * acc
        xs.append(x.copy())
        taus.append(tau)
        if not np.all(np.isfinite(x)) or np.linalg.norm(x) > 1e3:
            break
    return np.array(xs), np.array(taus)


def make(h=1800.0, gains=None, target=(0.0, 0.0), options=None, Tf=1e-3,
         robot=None, estimate=None, theta=0.4):
    gains = IBVSPIDGains(k3=0.0) if gains is None else gains
    options = IBVSPIDOptions() if options is None else options
    cam = PlanarCamera(h_px_per_m=h, theta_rad=theta, handedness=-1, c_px=(64.0, 64.0))
    est = cam if estimate is None else estimate
    robot = PointMassRobot() if robot is None else robot
    ref = ConstantReference(cam.to_image(np.array(target)))
    ctrl = IBVSPID(gains, robot, est, ref, control_dt_s=1e-3, frame_period_s=Tf, options=options,
                   true_camera=cam)
    return ctrl, robot, cam


@pytest.mark.parametrize("name", ["a", "k1", "k2", "k3"])
@pytest.mark.parametrize("value", [0.0, -1.0, math.nan, math.inf])
def test_bad_gains_name_the_gain(name, value):
    if name == "k3" and value == 0.0:
        assert IBVSPIDGains(k3=0.0).k3 == 0.0      # k3 = 0: no integral action, allowed
        return
    with pytest.raises(ParameterError, match=rf"\b{name}\b"):
        IBVSPIDGains(**{name: value})


def test_mismatched_handedness_is_refused():
    cam = PlanarCamera(h_px_per_m=1800.0, handedness=-1)
    est = PlanarCamera(h_px_per_m=1800.0, handedness=1)
    with pytest.raises(ConfigurationRefused, match="handedness"):
        IBVSPID(IBVSPIDGains(), PointMassRobot(), est, ConstantReference((0, 0)), true_camera=cam)


def test_error_rotation_and_torque_map_in_the_log():
    ctrl, robot, cam = make()
    ctrl.reset()
    X = cam.to_image(np.array([0.003, -0.002]))
    ctrl.measure(0.0, Measurement(0.0, X, True))
    tau = ctrl.step(0.0, np.zeros(3), np.zeros(3))
    log = dict(zip(ctrl.log_columns, ctrl.log_values()))
    Y = cam.R_hat.T @ (cam.to_image(np.zeros(2)) - X)
    assert np.allclose([log["Y1_px"], log["Y2_px"]], Y, rtol=1e-12)
    assert np.allclose(Y, cam.h_px_per_m * (np.zeros(2) - [0.003, -0.002]), rtol=1e-12)  # Y = h (X* − X)
    g = ctrl.gains
    u = g.k1 * g.a ** 2 * Y                    # first frame: ϑ = 0 (filter starts at rest), ∫Y = 0
    assert np.allclose([log["ux_N"], log["uy_N"]], u, rtol=1e-12)
    assert np.allclose(robot.S.T @ tau, u, rtol=1e-12)       # Sᵀ τ = u
    assert log["sigma_min_S"] == pytest.approx(np.linalg.svd(S3, compute_uv=False)[-1])


@pytest.mark.parametrize("Tf", [1e-3, 5e-3])
def test_regulates_to_the_target(Tf):
    ctrl, robot, cam = make(Tf=Tf)
    xs, _ = simulate(ctrl, robot, cam, Tf=Tf, T=4.0)
    assert np.linalg.norm(xs[0]) > 5e-3
    assert np.linalg.norm(xs[-1]) < 1e-6        # 12 mm → below 1 µm in 4 s (slowest pole ≈ 5 1/s)


def test_rotation_estimate_error_is_tolerated_but_not_a_mirror():
    cam = PlanarCamera(h_px_per_m=1800.0, theta_rad=0.4, handedness=-1, c_px=(64.0, 64.0))
    est = PlanarCamera(h_px_per_m=1500.0, theta_rad=0.4 + math.radians(30), handedness=-1, c_px=(64.0, 64.0))
    ctrl, robot, cam = make(estimate=est)
    xs, _ = simulate(ctrl, robot, cam, T=4.0)
    assert np.linalg.norm(xs[-1]) < 1e-5


def test_flipped_lead_filter_diverges():
    ctrl, robot, cam = make()
    ctrl.filter.Gamma = -ctrl.filter.Gamma       # +2a³Y: the lead becomes a lag
    xs, _ = simulate(ctrl, robot, cam, T=2.0)
    assert not np.all(np.isfinite(xs[-1])) or np.linalg.norm(xs[-1]) > 1.0


def test_integral_removes_a_constant_force():
    gains = IBVSPIDGains(k3=5.73e-6)           # 100× the paper's k3 so the test is short (k1/k3 = 0.67 s)
    force = np.array([0.5, -0.3])
    ctrl, robot, cam = make(gains=gains)
    xs, _ = simulate(ctrl, robot, cam, T=8.0, force=force, x0=(0, 0))
    ctrl0, _, _ = make(gains=IBVSPIDGains(k3=0.0))
    xs0, _ = simulate(ctrl0, robot, cam, T=8.0, force=force, x0=(0, 0))
    assert np.linalg.norm(xs0[-1]) > 1e-4       # P-only: a steady offset
    assert np.linalg.norm(xs[-1]) < 1e-2 * np.linalg.norm(xs0[-1])


def test_invalid_frames_hold_decay_stop_and_lost():
    def run(policy, invalid, T=0.3, **kw):
        opts = IBVSPIDOptions(invalid_policy=policy, decay_tau_s=0.01, lost_timeout_s=0.1, **kw)
        ctrl, robot, cam = make(options=opts)
        return ctrl, *simulate(ctrl, robot, cam, T=T, invalid=invalid)

    gap = lambda k: 100 <= k < 150                       # 50 ms without a valid frame
    # (issue 14) tracking is re-established by the 3rd consecutive valid frame (k = 152), not the 1st
    ctrl, xs, taus = run("stop", gap)
    assert np.all(taus[100:152] == 0.0) and np.any(taus[152] != 0.0)
    ctrl, xs, taus = run("decay", gap)
    ratio = np.linalg.norm(taus[140]) / np.linalg.norm(taus[100])
    assert ratio == pytest.approx(math.exp(-40e-3 / 0.01), rel=1e-6)
    ctrl, xs, taus = run("hold", gap)
    # (issue 14) feature and ϑ held, integral frozen (k3 = 0), and the held force fades with decay_tau_s
    fade = np.exp(-np.arange(50) * 1e-3 / 0.01)[:, None]
    assert np.allclose(taus[100:150], fade * taus[100], rtol=1e-9, atol=1e-15)
    assert np.allclose(taus[100], taus[99], rtol=1e-12)
    with pytest.raises(TrackingLost):
        run("hold", lambda k: k >= 100)
    # no frame yet: no torque
    ctrl, robot, cam = make()
    assert np.all(ctrl.step(0.0, np.zeros(3), np.zeros(3)) == 0.0)


def test_anti_windup_and_gravity_compensation():
    gains = IBVSPIDGains(k3=5.73e-6)
    opts = IBVSPIDOptions(anti_windup=True, tau_max_Nm=(1e-3, 1e-3, 1e-3))
    ctrl, robot, cam = make(gains=gains, options=opts)
    simulate(ctrl, robot, cam, T=0.2, x0=(0.01, 0.01))
    assert np.all(ctrl.integral == 0.0)               # saturated from the start: nothing integrated
    g = np.array([0.1, -0.2, 0.05])
    ctrl, robot, cam = make(options=IBVSPIDOptions(gravity_compensation=True), robot=PointMassRobot(g=g))
    ctrl.reset()
    assert np.allclose(ctrl.step(0.0, np.zeros(3), np.zeros(3)), g)   # before any frame: gravity only
    with pytest.raises(ParameterError, match="tau_max_Nm"):
        IBVSPIDOptions(anti_windup=True)


def test_protocol_conformance():
    from vservo.contracts import Controller
    ctrl, _, _ = make()
    assert isinstance(ctrl, Controller)
    assert len(ctrl.log_values()) == len(ctrl.log_columns)


def test_filter_restarts_after_a_gap_instead_of_differencing_across_it():
    # a 20 ms gap during which the feature moved 10 px: the first valid frame after it must not
    # read 10 px in one frame period (a ≈ 2e6 px/s² kick), it restarts the filter at rest
    model = PointMassRobot()
    cam = PlanarCamera(h_px_per_m=1000.0, theta_rad=0.0, handedness=1, c_px=(64.0, 64.0))
    ctrl = IBVSPID(IBVSPIDGains(), model, cam, ConstantReference((64.0, 64.0)), frame_period_s=1e-3)
    ctrl.reset()
    t = 0.0
    for k in range(10):
        t = k * 1e-3
        ctrl.measure(t, Measurement(t, np.array([60.0, 64.0]), True))
        ctrl.step(t, np.zeros(3), np.zeros(3))
    for k in range(10, 30):
        t = k * 1e-3
        ctrl.measure(t, Measurement(t, np.array([np.nan, np.nan]), False, "occluded"))
        ctrl.step(t, np.zeros(3), np.zeros(3))
    t = 0.030
    ctrl.measure(t, Measurement(t, np.array([50.0, 64.0]), True))
    ctrl.step(t, np.zeros(3), np.zeros(3))
    np.testing.assert_allclose(ctrl.velocity_estimate, 0.0, atol=1e-9)
    t = 0.031
    ctrl.measure(t, Measurement(t, np.array([50.1, 64.0]), True))
    ctrl.step(t, np.zeros(3), np.zeros(3))
    assert ctrl.velocity_estimate[0] != 0.0  # and the next frame differences normally


def test_anti_windup_counts_gravity_compensation_in_the_saturation_test():
    # the IBVS torque alone is inside the limit, gravity compensation pushes the total past it:
    # the runner clips the total, so the integral must freeze
    g = np.array([1.68, -1.68, 0.0])
    robot = PointMassRobot(g=g)
    cam = PlanarCamera(h_px_per_m=1000.0, theta_rad=0.0, handedness=1, c_px=(64.0, 64.0))
    opts = IBVSPIDOptions(anti_windup=True, tau_max_Nm=(1.7, 1.7, 1.7), gravity_compensation=True)
    ctrl = IBVSPID(IBVSPIDGains(), robot, cam, ConstantReference((70.0, 64.0)), frame_period_s=1e-3,
                   options=opts)
    ctrl.reset()
    for k in range(5):
        t = k * 1e-3
        ctrl.measure(t, Measurement(t, np.array([64.0, 64.0]), True))
        tau = ctrl.step(t, np.zeros(3), np.zeros(3))
    assert np.max(np.abs(tau) - 1.7) > 0.0  # saturating in total
    np.testing.assert_array_equal(ctrl.integral, 0.0)  # so no increment was kept


# ----------------------------------------------------------------------------- lost marker (issue 14)


def _blind_run(policy="hold", invalid=lambda k: False, T=0.6, timeout=0.1, **kw):
    """Point mass moving at 0.2 m/s when the marker starts to flicker; returns what was stepped."""
    opts = IBVSPIDOptions(invalid_policy=policy, decay_tau_s=0.01, lost_timeout_s=timeout, **kw)
    ctrl, robot, cam = make(options=opts)
    steps = []

    class Recorder:  # wraps step to record the ticks that returned
        def __getattr__(self, name):
            return getattr(ctrl, name)

        def step(self, t, q, qd):
            tau = ctrl.step(t, q, qd)
            steps.append(t)
            return tau

    try:
        xs, taus = simulate(Recorder(), robot, cam, T=T, invalid=invalid, rates=True, v0=(0.2, -0.1))
        exc = None
    except TrackingLost as e:
        xs = taus = None
        exc = e
    return ctrl, steps, exc, xs, taus


@pytest.mark.parametrize("every", [2, 3, 10])
def test_intermittent_valid_frames_do_not_reset_the_lost_clock(every):
    # from frame 100 on only one frame in `every` is valid: never 3 in a row, so tracking is never
    # re-established and the lost clock runs from the last valid frame before the first invalid one
    inval = lambda k: k >= 100 and k % every != 0
    ctrl, steps, exc, _, _ = _blind_run(invalid=inval)
    assert isinstance(exc, TrackingLost) and "lost_timeout_s = 0.1" in str(exc)
    assert ctrl.tracking is False   # a bool
    last_valid = (min(k for k in range(100, 200) if inval(k)) - 1) * 1e-3
    assert steps[-1] == pytest.approx(last_valid + 0.1, abs=1e-12)   # exactly 0.1 s is not yet past it
    assert ctrl.lost and not ctrl.tracking


def test_whole_tick_timeout_fires_on_time_not_a_tick_early():
    for timeout, last in ((0.05, 0.149), (0.2, 0.299), (0.013, 0.112)):
        _, steps, exc, _, _ = _blind_run(invalid=lambda k: k >= 100, timeout=timeout)
        assert isinstance(exc, TrackingLost)
        assert steps[-1] == pytest.approx(last, abs=1e-12)


def test_reacquisition_needs_n_consecutive_valid_frames():
    # a 30-frame gap with two valid frames inside (not enough), then valid from 140 on
    inval = lambda k: 100 <= k < 140 and k not in (120, 121)
    for n, lost in ((3, False), (1, False)):
        ctrl, steps, exc, _, taus = _blind_run(invalid=inval, timeout=0.05, reacquire_frames=n)
        assert (exc is not None) == lost and ctrl.tracking
    # with N = 3 the clock kept running through frames 120-121: a 40 ms timeout fires
    _, _, exc, _, _ = _blind_run(invalid=inval, timeout=0.04, reacquire_frames=3)
    assert isinstance(exc, TrackingLost)
    # with N = 1 the two frames re-established tracking at 0.120: the clock restarted, no timeout
    _, _, exc, _, _ = _blind_run(invalid=inval, timeout=0.04, reacquire_frames=1)
    assert exc is None


def test_force_while_blind_decays_and_the_robot_brakes():
    # one valid frame in 10 from frame 100 (a long timeout): the Cartesian force fades as e^{−t/τ_d}
    # and the joint damping brings the moving point mass to rest
    inval = lambda k: k >= 100 and k % 10 != 0
    for policy in ("hold", "decay", "brake"):
        ctrl, robot, cam = make(options=IBVSPIDOptions(invalid_policy=policy, decay_tau_s=0.01,
                                                       lost_timeout_s=5.0))
        vel = []
        xs, taus = simulate(ctrl, robot, cam, T=1.0, invalid=inval, rates=True, vel=vel)
        assert not ctrl.tracking
        D = ctrl.options.brake_damping_Nms_per_rad
        v = np.array(vel)
        u = robot.S.T @ taus[150] + D * robot.S.T @ robot.S @ v[150]   # the visual force at 50 ms blind
        assert np.linalg.norm(u) < 1.01 * math.exp(-5.0) * np.max(np.linalg.norm(taus[:100] @ robot.S, axis=1))
        assert np.linalg.norm(v[-1]) < 1e-3 * np.max(np.linalg.norm(v[:100], axis=1)) + 1e-9


def test_brake_is_joint_damping_against_the_exact_recurrence():
    """brake: τ = −D q̇ with q̇ = S ẋ, so ẋ_{k+1} = (I − T_c M⁻¹ D SᵀS) ẋ_k in the ZOH point mass."""
    D, Tc = 0.05, 1e-3
    ctrl, robot, cam = make(options=IBVSPIDOptions(invalid_policy="brake", brake_damping_Nms_per_rad=D,
                                                   lost_timeout_s=5.0))
    xs, taus = simulate(ctrl, robot, cam, T=0.3, invalid=lambda k: k >= 1, rates=True, v0=(0.2, -0.1))
    A = np.eye(2) - Tc * np.linalg.solve(robot.M, D * robot.S.T @ robot.S)
    v = np.array([0.2, -0.1])
    vs = []
    x = np.array([0.01, -0.005])
    for k in range(len(xs)):
        if k >= 1:   # tick 0 is tracking (first frame valid): the PD law
            a = np.linalg.solve(robot.M, robot.S.T @ taus[k])
            np.testing.assert_allclose(taus[k], -D * robot.S @ v, rtol=1e-12, atol=1e-15)
        else:
            a = np.linalg.solve(robot.M, robot.S.T @ taus[0])
        x, v = x + Tc * v + 0.5 * Tc * Tc * a, v + Tc * a
        vs.append(v)
    # and the velocity decays geometrically with the damping matrix's spectral radius
    assert np.linalg.norm(vs[-1]) <= np.linalg.norm(np.linalg.matrix_power(A, len(xs) - 1), 2) * np.linalg.norm(
        vs[0]) * (1 + 1e-9)


def test_stop_safely_without_raise_and_flags_after_reset():
    inval = lambda k: 100 <= k < 400
    for policy in ("hold", "brake", "stop"):
        opts = IBVSPIDOptions(invalid_policy=policy, lost_timeout_s=0.05, raise_on_lost=False)
        ctrl, robot, cam = make(options=opts)
        vel = []
        xs, taus = simulate(ctrl, robot, cam, T=0.6, invalid=inval, rates=True, v0=(0.2, -0.1), vel=vel)
        after = slice(150, 402)   # past the timeout (0.099 + 0.05 s) until tracking is back (frame 402)
        if policy == "stop":
            assert np.all(taus[after] == 0.0)
        else:   # the brake: −D q̇ (q̇ = S ẋ at the start of the tick)
            qd = np.array(vel[after]) @ robot.S.T
            np.testing.assert_allclose(taus[after], -opts.brake_damping_Nms_per_rad * qd, rtol=1e-9, atol=1e-12)
        assert not ctrl.lost and ctrl.tracking    # re-established at frame 402: lost cleared
        assert np.any(taus[-1] != 0.0)
        ctrl2, robot2, cam2 = make(options=opts)
        simulate(ctrl2, robot2, cam2, T=0.3, invalid=lambda k: k >= 100)
        assert ctrl2.lost and ctrl2.lost_reason and not ctrl2.tracking
        ctrl2.reset()
        assert not ctrl2.lost and ctrl2.lost_reason == "" and not ctrl2.tracking and ctrl2.n_invalid == 0


def test_no_integral_with_k3_zero_and_rectangle_rule_otherwise():
    for k3 in (0.0, 5.73e-6):
        ctrl, robot, cam = make(gains=IBVSPIDGains(k3=k3))
        ctrl.reset()
        X = cam.to_image(np.array([0.003, -0.002]))
        Ysum = np.zeros(2)
        for k in range(20):
            t = k * 1e-3
            ctrl.measure(t, Measurement(t, X, True))
            ctrl.step(t, np.zeros(3), np.zeros(3))
            log = dict(zip(ctrl.log_columns, ctrl.log_values()))
            Ysum += 1e-3 * np.array([log["Y1_px"], log["Y2_px"]])
        expect = Ysum if k3 > 0 else np.zeros(2)
        np.testing.assert_allclose(ctrl.integral, expect, rtol=1e-12, atol=0.0)


def test_filter_after_a_gap_equals_a_fresh_filter_and_is_not_stuck_at_zero():
    """Issue 18: after a gap the velocity estimate is nonzero a few frames later and equals a fresh filter's
    started at rest on the first frame after the gap (a restart flag never cleared would keep ϑ = 0)."""
    from vservo.filters import LeadFilter
    ctrl, robot, cam = make()
    xs, taus = simulate(ctrl, robot, cam, T=0.100, invalid=lambda k: 50 <= k < 100)   # gap: frames 50-99
    assert not ctrl.tracking
    Ys, vts = [], []
    f = LeadFilter(ctrl.gains.a, 1e-3, ctrl.options.discretization)
    for k in range(100, 110):   # the feature moves 0.5 px per frame after the gap
        t = k * 1e-3
        uv = cam.to_image(xs[99]) + np.array([0.5, -0.25]) * (k - 100)
        ctrl.measure(t, Measurement(t, uv, True))
        ctrl.step(t, np.zeros(3), np.zeros(3))
        log = dict(zip(ctrl.log_columns, ctrl.log_values()))
        Ys.append((log["Y1_px"], log["Y2_px"]))
        vts.append((log["vt1"], log["vt2"]))
        if k == 100:
            f.reset(Ys[0])
        np.testing.assert_allclose(vts[-1], f.step(Ys[-1]), rtol=1e-12, atol=1e-9)
    assert np.all(np.abs(np.array(vts[3:])) > 1.0)   # [px/s²]
    assert ctrl.tracking


@pytest.mark.parametrize("kw,name", [({"reacquire_frames": 0}, "reacquire_frames"),
                                     ({"reacquire_frames": 1.5}, "reacquire_frames"),
                                     ({"brake_damping_Nms_per_rad": -1.0}, "brake_damping_Nms_per_rad"),
                                     ({"invalid_policy": "coast"}, "invalid_policy"),
                                     ({"damping_threshold": -1.0}, "damping_threshold")])
def test_bad_options_name_the_field(kw, name):
    with pytest.raises(ParameterError, match=name):
        IBVSPIDOptions(**kw)


def test_force_fades_back_in_after_reacquisition():
    """After re-acquisition at t_r: u = φ u_law with φ = 1 − (1 − φ_r) e^{−(t−t_r)/τ_d} (no kick)."""
    opts = IBVSPIDOptions(invalid_policy="hold", decay_tau_s=0.01, lost_timeout_s=1.0)
    ctrl, robot, cam = make(options=opts)
    simulate(ctrl, robot, cam, T=0.123, invalid=lambda k: 100 <= k < 120)   # valid again 120, 121, 122
    assert ctrl.tracking
    log = dict(zip(ctrl.log_columns, ctrl.log_values()))
    g = ctrl.gains
    a2 = g.a ** 2
    law = g.k1 * a2 * np.array([log["Y1_px"], log["Y2_px"]]) + g.k2 * a2 * np.array([log["vt1"], log["vt2"]])
    phi_r = math.exp(-(0.122 - 0.100) / 0.01)   # the blind weight reached at t_r = 0.122 s
    phi = 1.0 - (1.0 - phi_r) * math.exp(-(0.122 - 0.122) / 0.01)
    np.testing.assert_allclose([log["ux_N"], log["uy_N"]], phi * law, rtol=1e-9)
    assert log["tracking"] == 1.0


# --- gaps found by mutation testing (docs/development.md, "Mutation testing") ---

@pytest.mark.parametrize("name", ["a", "k1", "k2", "k3"])
def test_bad_gain_is_refused_under_its_own_key(name):
    with pytest.raises(ParameterError) as info:
        IBVSPIDGains(**{name: -1.0})
    assert info.value.key == name and str(info.value).startswith(f"{name} = -1.0 is not allowed")


@pytest.mark.parametrize("kw,key", [
    ({"discretization": "euler"}, "discretization"),
    ({"invalid_policy": "coast"}, "invalid_policy"),
    ({"decay_tau_s": 0.0}, "decay_tau_s"),
    ({"lost_timeout_s": 0.0}, "lost_timeout_s"),
    ({"reacquire_frames": 0}, "reacquire_frames"),
    ({"reacquire_frames": 1001}, "reacquire_frames"),
    ({"brake_damping_Nms_per_rad": -1.0}, "brake_damping_Nms_per_rad"),
    ({"damping_threshold": -1.0}, "damping_threshold"),
    ({"tau_max_Nm": (1.0, 0.0, 1.0)}, "tau_max_Nm[1]"),
    ({"tau_max_Nm": (-1.0,)}, "tau_max_Nm[0]"),
])
def test_bad_option_is_refused_under_its_own_key(kw, key):
    with pytest.raises(ParameterError) as info:
        IBVSPIDOptions(**kw)
    assert info.value.key == key and str(info.value).startswith(f"{key} = ")


def test_option_limits_that_are_allowed_and_the_anti_windup_message():
    o = IBVSPIDOptions(reacquire_frames=1000, brake_damping_Nms_per_rad=0.0, damping_threshold=0.0,
                       anti_windup=True, tau_max_Nm=(1.0, 2.0))
    assert o.reacquire_frames == 1000 and o.tau_max_Nm == (1.0, 2.0)
    assert IBVSPIDOptions(reacquire_frames=1).reacquire_frames == 1
    with pytest.raises(ParameterError) as info:
        IBVSPIDOptions(anti_windup=True)
    assert str(info.value) == "anti_windup = True is not allowed without tau_max_Nm (the torque limits)"


def test_constructor_refusals_in_full():
    cam = PlanarCamera(h_px_per_m=1800.0, handedness=-1)
    ref = ConstantReference((0, 0))
    with pytest.raises(ParameterError) as info:
        IBVSPID((150.0, 1e-6, 1e-8, 0.0), PointMassRobot(), cam, ref)
    assert str(info.value) == "gains = (150.0, 1e-06, 1e-08, 0.0) is not allowed: expected IBVSPIDGains"
    with pytest.raises(ParameterError) as info:
        IBVSPID(IBVSPIDGains(), PointMassRobot(), "camera", ref)
    assert str(info.value) == "camera_estimate = 'camera' is not allowed: expected PlanarCamera"
    for kw, key in (({"control_dt_s": 0.0}, "control_dt_s"), ({"frame_period_s": -1e-3}, "frame_period_s")):
        with pytest.raises(ParameterError) as info:
            IBVSPID(IBVSPIDGains(), PointMassRobot(), cam, ref, **kw)
        assert info.value.key == key
    with pytest.raises(ParameterError) as info:
        IBVSPID(IBVSPIDGains(), PointMassRobot(), cam, ref,
                options=IBVSPIDOptions(anti_windup=True, tau_max_Nm=(1.0, 1.0)))
    assert str(info.value) == "tau_max_Nm has 2 entries: expected n_active = 3"
    # one limit per joint is accepted; the frame period defaults to the control period (the filter's dt)
    ctrl = IBVSPID(IBVSPIDGains(), PointMassRobot(), cam, ref, control_dt_s=2e-3,
                   options=IBVSPIDOptions(anti_windup=True, tau_max_Nm=(1.0, 1.0, 1.0)))
    assert ctrl.frame_period_s == 2e-3 and ctrl.filter.dt == 2e-3

    # a model that does not say how many joints it drives (n_active None or absent): the limits are not counted
    robot = PointMassRobot()
    robot.n_active = None
    IBVSPID(IBVSPIDGains(), robot, cam, ref, options=IBVSPIDOptions(anti_windup=True, tau_max_Nm=(1.0, 1.0)))

    class Bare:
        actuation_rows = PointMassRobot().actuation_rows
    ctrl = IBVSPID(IBVSPIDGains(), Bare(), cam, ref, options=IBVSPIDOptions(anti_windup=True, tau_max_Nm=(1.0, 1.0)))
    assert ctrl.filter.method == "zoh_mean"
    # the lead filter uses the options' discretisation
    zoh = IBVSPID(IBVSPIDGains(), Bare(), cam, ref, options=IBVSPIDOptions(discretization="zoh"))
    assert zoh.filter.method == "zoh"
    assert IBVSPID(IBVSPIDGains(), PointMassRobot(), cam, ref, frame_period_s=5e-3).filter.dt == 5e-3


def test_handedness_refusal_message_in_full():
    from vservo.ibvs import check_handedness, same_handedness
    cam = PlanarCamera(h_px_per_m=1800.0, handedness=-1)
    est = PlanarCamera(h_px_per_m=1800.0, handedness=1)
    assert same_handedness(cam, cam) and not same_handedness(est, cam)
    check_handedness(cam, cam)   # the same handedness: nothing raised
    tail = ("camera estimate handedness = 1 differs from the camera's -1: with a mirrored R̂ the IBVS loop "
            "diverges for every rotation estimate (the image handedness F enters R̂ = R(θ̂)F̂); give the "
            "controller an estimate with the camera's handedness")
    with pytest.raises(ConfigurationRefused) as info:
        check_handedness(est, cam)
    assert str(info.value) == tail
    with pytest.raises(ConfigurationRefused) as info:
        check_handedness(est, cam, key="camera.handedness_error = true", certificate="cert")
    assert str(info.value) == "camera.handedness_error = true: " + tail
    assert info.value.certificate == "cert"


def test_lost_too_long_allows_1e_9_s_of_round_off():
    from vservo.ibvs import lost_too_long
    assert not lost_too_long(0.6, 0.1, 0.5)                 # exactly the timeout: not past it
    assert not lost_too_long(0.5 + 1e-9, 0.0, 0.5)          # exactly the timeout and the allowance: not yet
    assert not lost_too_long(0.6 + 0.9e-9, 0.1, 0.5)        # within the allowance
    assert lost_too_long(0.6 + 1.1e-9, 0.1, 0.5)
    assert lost_too_long(0.7, 0.1, 0.5) and not lost_too_long(0.5, 0.1, 0.5)


def test_lost_reason_in_full():
    opts = IBVSPIDOptions(lost_timeout_s=0.05, raise_on_lost=False, reacquire_frames=4)
    ctrl, robot, cam = make(options=opts)
    simulate(ctrl, robot, cam, T=0.2, invalid=lambda k: k >= 100)
    assert ctrl.lost   # the reason is updated on every tick: at t = 0.199 s, 0.100 s after the last valid frame
    assert ctrl.lost_reason == ("tracking not re-established for 0.100 s (lost_timeout_s = 0.05 s, "
                                "reacquire_frames = 4)")


def test_force_and_brake_fade_over_the_ticks_after_reacquisition():
    """After re-acquisition at t_r the weight φ(t) = 1 − (1 − φ_r) e^{−(t−t_r)/τ_d} grows tick by tick: the force
    is φ·u_law and the brake (1 − φ)·D·q̇ fades out (checked on the ticks after t_r, where e^{…} ≠ 1)."""
    from vservo.torque_map import torque_map
    tau_d = 0.01
    opts = IBVSPIDOptions(invalid_policy="hold", decay_tau_s=tau_d, lost_timeout_s=1.0)
    ctrl, robot, cam = make(options=opts)
    xs, _ = simulate(ctrl, robot, cam, T=0.123, invalid=lambda k: 100 <= k < 120)   # re-acquired at 0.122 s
    assert ctrl.tracking
    phi_r = math.exp(-(0.122 - 0.100) / tau_d)
    g, D = ctrl.gains, opts.brake_damping_Nms_per_rad
    qd = np.array([0.3, -0.2, 0.1])
    for k in range(123, 140):
        t = k * 1e-3
        ctrl.measure(t, Measurement(t, cam.to_image(xs[-1]), True))
        tau = ctrl.step(t, np.zeros(3), qd)
        log = dict(zip(ctrl.log_columns, ctrl.log_values()))
        a2 = g.a ** 2
        law = g.k1 * a2 * np.array([log["Y1_px"], log["Y2_px"]]) + g.k2 * a2 * np.array([log["vt1"], log["vt2"]])
        phi = 1.0 - (1.0 - phi_r) * math.exp(-(t - 0.122) / tau_d)
        np.testing.assert_allclose([log["ux_N"], log["uy_N"]], phi * law, rtol=1e-9)
        np.testing.assert_allclose(tau, torque_map(robot.S, phi * law) - (1.0 - phi) * D * qd, rtol=1e-9, atol=1e-15)


def test_gains_are_stored_as_the_checked_floats():
    # integers and numpy scalars are stored as Python floats (the checkers' return values), k3 = 0 included
    g = IBVSPIDGains(a=150, k1=np.float32(0.5), k2=2, k3=0)
    assert [type(v) for v in (g.a, g.k1, g.k2, g.k3)] == [float] * 4
    assert (g.a, g.k1, g.k2, g.k3) == (150.0, 0.5, 2.0, 0.0)


class _MovingRef:
    """An image reference that moves 2 px per tick along u (so hold, which recomputes the law with the held
    feature, and decay, which fades the force of the gap, give different forces while blind)."""

    def reset(self):
        pass

    def xy(self, t_s):
        return (64.0 + 2000.0 * t_s, 60.0 - 500.0 * t_s)


class _SlopedGravity(PointMassRobot):
    """Joint 'gravity' torques that depend on the joint angles: g + 10 q."""

    def gravity_floats(self, q):
        return (self.g + 10.0 * np.asarray(q)).tolist()


def _blind_law(policy, k3=5.73e-6, damping_threshold=0.0, g=None):
    """10 valid frames (ticks 0–9), then invalid frames from tick 10: the log and torques of ticks 10–19."""
    robot = PointMassRobot(g=g) if g is None else _SlopedGravity(g=g)
    cam = PlanarCamera(h_px_per_m=1000.0, theta_rad=0.3, handedness=1, c_px=(64.0, 64.0))
    opts = IBVSPIDOptions(invalid_policy=policy, decay_tau_s=0.004, lost_timeout_s=1.0,
                          damping_threshold=damping_threshold, gravity_compensation=g is not None)
    ctrl = IBVSPID(IBVSPIDGains(k3=k3), robot, cam, _MovingRef(), frame_period_s=1e-3, options=opts)
    ctrl.reset()
    qd = np.array([0.3, -0.2, 0.1])
    out = []
    for k in range(20):
        t = k * 1e-3
        valid = k < 10
        uv = np.array([60.0 + 0.3 * k, 62.0 - 0.1 * k]) if valid else np.full(2, np.nan)
        ctrl.measure(t, Measurement(t, uv, valid, "" if valid else "occluded"))
        tau = ctrl.step(t, np.zeros(3), qd)
        out.append((t, dict(zip(ctrl.log_columns, ctrl.log_values())), tau))
    return ctrl, robot, qd, out


@pytest.mark.parametrize("policy", ["hold", "decay"])
def test_blind_force_of_hold_and_decay_by_hand(policy):
    """While blind from t_b = 10 ms: decay fades the force of the gap, u = e^{−(t−t_b)/τ_d} u_gap (both axes);
    hold fades the law recomputed with the held feature, filter output and frozen integral,
    u = e^{−(t−t_b)/τ_d} (g1 Y + g2 ϑ + g3 I), Y from the moving reference.  The torque is the map of u
    less the brake D q̇."""
    from vservo.torque_map import torque_map
    ctrl, robot, qd, out = _blind_law(policy)
    g = ctrl.gains
    a2 = g.a * g.a
    _, last, _ = out[9]
    u_gap = np.array([last["ux_N"], last["uy_N"]])
    I = np.array([last["intY1_px_s"], last["intY2_px_s"]])
    assert np.all(np.abs(I) > 0) and I[0] != I[1]          # the integral term matters on both axes
    vt = np.array([last["vt1"], last["vt2"]])
    X = np.array([60.0 + 2.7, 62.0 - 0.9])                 # the held feature (frame 9)
    Rh = ctrl.camera_estimate.R_hat
    for t, log, tau in out[10:]:
        f = math.exp(-(t - 0.010) / 0.004)
        if policy == "decay":
            u = f * u_gap
        else:
            Y = Rh.T @ (np.array(_MovingRef().xy(t)) - X)
            u = f * (g.k1 * a2 * Y + g.k2 * a2 * vt + g.k3 * a2 * I)
            np.testing.assert_allclose([log["Y1_px"], log["Y2_px"]], Y, rtol=1e-12)
        np.testing.assert_allclose([log["ux_N"], log["uy_N"]], u, rtol=1e-9)
        np.testing.assert_allclose(tau, torque_map(robot.S, u) - ctrl.options.brake_damping_Nms_per_rad * qd,
                                   rtol=1e-9, atol=1e-15)
        np.testing.assert_array_equal([log["intY1_px_s"], log["intY2_px_s"]], I)   # frozen while blind
        assert log["tracking"] == 0.0 and log["meas_valid"] == 0.0
        assert (log["u_ref_px"], log["v_ref_px"]) == _MovingRef().xy(t)


def test_blind_log_while_reacquiring_and_a_gap_right_after_reacquisition():
    """Valid frames while blind (fewer than reacquire_frames) are logged as valid measurements, not tracking;
    a frame lost again right after re-acquisition, before any tracking tick, fades the last blind force."""
    ctrl, robot, cam = make(options=IBVSPIDOptions(invalid_policy="decay", decay_tau_s=0.01, lost_timeout_s=1.0,
                                                   reacquire_frames=3))
    X = cam.to_image(np.array([0.003, -0.002]))
    bad = Measurement(0.0, np.full(2, np.nan), False, "occluded")
    for k in range(15):
        t = k * 1e-3
        ctrl.measure(t, Measurement(t, X, True) if k < 5 or k >= 13 else bad)
        ctrl.step(t, np.zeros(3), np.zeros(3))
    log = dict(zip(ctrl.log_columns, ctrl.log_values()))
    assert not ctrl.tracking and log["meas_valid"] == 1.0 and log["tracking"] == 0.0   # 2 of 3 frames
    u_blind = np.array([log["ux_N"], log["uy_N"]])
    assert np.all(u_blind != 0.0)
    t = 0.015
    ctrl.measure(t, Measurement(t, X, True))      # the third: re-acquired ...
    assert ctrl.tracking
    ctrl.measure(t, bad)                          # ... and lost again before the next tick
    ctrl.step(t, np.zeros(3), np.zeros(3))
    log = dict(zip(ctrl.log_columns, ctrl.log_values()))
    np.testing.assert_allclose([log["ux_N"], log["uy_N"]], u_blind, rtol=1e-12)   # e^0 × the last force


def test_blind_torque_map_uses_the_damping_threshold():
    eps = 2.0 * np.linalg.svd(S3, compute_uv=False)[-1]    # above σ_min(S): damped, blind or not
    _, _, _, out = _blind_law("hold", damping_threshold=eps)
    assert all(log["damped"] == 1.0 for _, log, _ in out)


@pytest.mark.parametrize("policy", ["hold", "decay", "brake", "stop"])
def test_gravity_compensation_while_blind_and_before_the_first_frame(policy):
    """Gravity is compensated while blind except under stop (zero torque), and before the first frame for
    every policy (the robot is held at rest)."""
    from vservo.torque_map import torque_map
    grav = np.array([0.1, -0.2, 0.05])
    ctrl, robot, qd, out = _blind_law(policy, g=grav)
    for _t, log, tau in out[10:]:
        if policy == "stop":
            np.testing.assert_array_equal(tau, 0.0)
        else:
            u = np.array([log["ux_N"], log["uy_N"]])
            np.testing.assert_allclose(tau, torque_map(robot.S, u) - 0.2 * qd + grav, rtol=1e-9, atol=1e-15)
    # the gravity torques are those at the joint angles of the tick
    q = np.array([0.01, 0.02, -0.03])
    tau = ctrl.step(0.020, q, qd)
    if policy != "stop":
        u = ctrl.log_values()[8:10]
        np.testing.assert_allclose(tau, torque_map(robot.S, u) - 0.2 * qd + grav + 10.0 * q, rtol=1e-9, atol=1e-15)
    fresh = IBVSPID(IBVSPIDGains(), robot, ctrl.camera_estimate, _MovingRef(),
                    options=IBVSPIDOptions(invalid_policy=policy, gravity_compensation=True))
    fresh.reset()
    np.testing.assert_array_equal(fresh.step(0.0, np.zeros(3), qd), grav)      # no frame yet: gravity only
    log = dict(zip(fresh.log_columns, fresh.log_values()))
    assert math.isnan(log["Y1_px"]) and math.isnan(log["Y2_px"]) and log["meas_valid"] == 0.0


def test_a_frame_with_one_nan_coordinate_is_invalid():
    ctrl, robot, cam = make()
    ctrl.measure(0.0, Measurement(0.0, np.array([np.nan, 64.0]), True))
    assert not ctrl.tracking and ctrl.n_invalid == 1
    ctrl.measure(0.0, Measurement(0.0, np.array([64.0, np.inf]), True))
    assert not ctrl.tracking and ctrl.n_invalid == 2


def test_blind_from_the_start_needs_n_valid_frames_like_a_gap():
    ctrl, robot, cam = make(options=IBVSPIDOptions(reacquire_frames=3, lost_timeout_s=1.0))
    X = cam.to_image(np.array([0.003, -0.002]))
    ctrl.measure(0.0, Measurement(0.0, np.full(2, np.nan), False, "no blob"))   # invalid before any valid one
    for k, tracking in ((1, False), (2, False), (3, True)):
        ctrl.measure(k * 1e-3, Measurement(k * 1e-3, X, True))
        assert ctrl.tracking == tracking


def test_after_a_timeout_without_raise_the_force_fades_in_from_zero():
    """Re-acquired after the lost timeout (raise_on_lost False): φ_r = 0, so the first tracking tick applies no
    visual force (only the brake), and the lost flag is False again (a bool)."""
    opts = IBVSPIDOptions(invalid_policy="hold", lost_timeout_s=0.02, raise_on_lost=False, reacquire_frames=1)
    ctrl, robot, cam = make(options=opts)
    simulate(ctrl, robot, cam, T=0.060, invalid=lambda k: 10 <= k < 59)
    assert ctrl.tracking and ctrl.lost is False and ctrl.lost_reason == ""
    log = dict(zip(ctrl.log_columns, ctrl.log_values()))
    assert log["ux_N"] == 0.0 and log["uy_N"] == 0.0 and log["tracking"] == 1.0


def test_the_fade_in_ticks_use_the_damping_threshold():
    eps = 2.0 * np.linalg.svd(S3, compute_uv=False)[-1]    # above σ_min(S): every map is damped
    opts = IBVSPIDOptions(invalid_policy="hold", decay_tau_s=0.01, lost_timeout_s=1.0, damping_threshold=eps)
    ctrl, robot, cam = make(options=opts)
    simulate(ctrl, robot, cam, T=0.123, invalid=lambda k: 100 <= k < 120)   # fading back in from 0.122 s
    log = dict(zip(ctrl.log_columns, ctrl.log_values()))
    assert ctrl.tracking and log["damped"] == 1.0


def test_limits_without_anti_windup_do_not_freeze_the_integral():
    # tau_max_Nm given but anti_windup off: the integral keeps integrating while the torques exceed the limits
    gains = IBVSPIDGains(k3=5.73e-6)
    ctrl, robot, cam = make(gains=gains, options=IBVSPIDOptions(tau_max_Nm=(1e-3, 1e-3, 1e-3)))
    simulate(ctrl, robot, cam, T=0.05, x0=(0.01, 0.01))
    assert np.all(ctrl.integral != 0.0)


def test_after_the_fade_in_the_force_is_the_law_itself():
    """Once φ > 1 − 1e-9 the fade-in ends: the force is the law's sum itself, to the bit (not φ times it with a φ
    that stays below 1 by less than 1e-9 for many more ticks)."""
    opts = IBVSPIDOptions(invalid_policy="hold", decay_tau_s=0.01, lost_timeout_s=1.0)
    ctrl, robot, cam = make(options=opts)
    simulate(ctrl, robot, cam, T=0.400, invalid=lambda k: 100 <= k < 120)   # fading in from 0.122 s
    log = dict(zip(ctrl.log_columns, ctrl.log_values()))
    g = ctrl.gains
    a2 = g.a * g.a
    g1, g2, g3 = g.k1 * a2, g.k2 * a2, g.k3 * a2
    assert log["ux_N"] == g1 * log["Y1_px"] + g2 * log["vt1"] + g3 * log["intY1_px_s"]
    assert log["uy_N"] == g1 * log["Y2_px"] + g2 * log["vt2"] + g3 * log["intY2_px_s"]


def test_tracking_log_has_the_reference_and_a_valid_measurement():
    ctrl, robot, cam = make(target=(0.004, -0.006))
    simulate(ctrl, robot, cam, T=0.01)
    log = dict(zip(ctrl.log_columns, ctrl.log_values()))
    ref = cam.to_image(np.array([0.004, -0.006]))
    assert ref[0] != ref[1] and (log["u_ref_px"], log["v_ref_px"]) == (ref[0], ref[1])
    assert log["meas_valid"] == 1.0 and log["tracking"] == 1.0


def test_blind_torques_are_float64_for_float32_joint_rates():
    # the brake −D q̇ with float32 rates gives numpy float32 terms; the torques come back as float64
    ctrl, robot, cam = make(options=IBVSPIDOptions(invalid_policy="brake", lost_timeout_s=1.0))
    ctrl.measure(0.0, Measurement(0.0, cam.to_image(np.array([0.003, 0.0])), True))
    ctrl.step(0.0, np.zeros(3), np.zeros(3))
    ctrl.measure(1e-3, Measurement(1e-3, np.full(2, np.nan), False, "occluded"))
    tau = ctrl.step(1e-3, np.zeros(3), np.array([0.5, -0.25, 0.125], dtype=np.float32))
    assert tau.dtype == np.float64
    np.testing.assert_allclose(tau, -0.2 * np.array([0.5, -0.25, 0.125]), rtol=1e-7)


def test_fade_in_torques_are_float64_for_float32_joint_rates():
    # after re-acquisition the fade-in subtracts (1 − φ) D q̇: with float32 rates those terms are float32,
    # and the torques still come back as float64 (as the blind branch's do)
    ctrl, robot, cam = make(options=IBVSPIDOptions(invalid_policy="brake", lost_timeout_s=1.0))
    X = cam.to_image(np.array([0.003, 0.0]))
    ctrl.measure(0.0, Measurement(0.0, X, True))
    ctrl.step(0.0, np.zeros(3), np.zeros(3))
    ctrl.measure(1e-3, Measurement(1e-3, np.full(2, np.nan), False, "occluded"))
    ctrl.step(1e-3, np.zeros(3), np.zeros(3))
    t = 2e-3
    while not ctrl.tracking:                      # the valid frames that re-establish tracking
        ctrl.measure(t, Measurement(t, X, True))
        ctrl.step(t, np.zeros(3), np.zeros(3))
        t += 1e-3
    qd = np.array([0.5, -0.25, 0.125], dtype=np.float32)
    tau = ctrl.step(t, np.zeros(3), qd)
    assert ctrl._fade_in is not None and tau.dtype == np.float64   # still fading in, torques in float64


def test_before_the_first_frame_the_log_has_zero_filter_output():
    ctrl, robot, cam = make()
    assert ctrl.lost is False and ctrl.tracking is False   # flags are bools from the start
    ctrl.step(0.0, np.zeros(3), np.zeros(3))
    log = dict(zip(ctrl.log_columns, ctrl.log_values()))
    assert (log["vt1"], log["vt2"], log["ux_N"], log["uy_N"]) == (0.0, 0.0, 0.0, 0.0)


def test_a_gap_before_the_first_tick_fades_a_zero_force():
    # a valid then an invalid frame before any control tick: the force of the gap is the initial zero force
    ctrl, robot, cam = make(options=IBVSPIDOptions(invalid_policy="decay", lost_timeout_s=1.0))
    ctrl.measure(0.0, Measurement(0.0, cam.to_image(np.array([0.003, 0.0])), True))
    ctrl.measure(0.0, Measurement(0.0, np.full(2, np.nan), False, "occluded"))
    np.testing.assert_array_equal(ctrl.step(0.0, np.zeros(3), np.zeros(3)), 0.0)


def test_reacquisition_after_blind_from_the_start_fades_in_from_the_blind_weight():
    """Blind from the first frame (t_b = 0), re-acquired with the third valid frame at t_r: φ_r = e^{−t_r/τ_d}
    (a weight that starts at 1), so the first tracking tick applies φ_r times the law."""
    opts = IBVSPIDOptions(invalid_policy="hold", decay_tau_s=0.01, lost_timeout_s=1.0, reacquire_frames=3)
    ctrl, robot, cam = make(options=opts)
    simulate(ctrl, robot, cam, T=0.013, invalid=lambda k: k < 10)      # frames 10, 11, 12 valid: t_r = 0.012
    assert ctrl.tracking
    log = dict(zip(ctrl.log_columns, ctrl.log_values()))
    g = ctrl.gains
    a2 = g.a ** 2
    law = g.k1 * a2 * np.array([log["Y1_px"], log["Y2_px"]]) + g.k2 * a2 * np.array([log["vt1"], log["vt2"]])
    np.testing.assert_allclose([log["ux_N"], log["uy_N"]], math.exp(-0.012 / 0.01) * law, rtol=1e-9)


def test_decay_while_reacquiring_blind_from_the_start_applies_no_force():
    # never tracked, so there is no force of a gap to fade: zero force (only the brake) until re-acquired
    opts = IBVSPIDOptions(invalid_policy="decay", lost_timeout_s=1.0, reacquire_frames=3)
    ctrl, robot, cam = make(options=opts)
    X = cam.to_image(np.array([0.003, 0.0]))
    ctrl.measure(0.0, Measurement(0.0, np.full(2, np.nan), False, "no blob"))
    ctrl.measure(1e-3, Measurement(1e-3, X, True))
    np.testing.assert_array_equal(ctrl.step(1e-3, np.zeros(3), np.zeros(3)), 0.0)
    assert not ctrl.tracking
