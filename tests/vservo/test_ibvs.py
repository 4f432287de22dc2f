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

    def task_mass_matrix(self, p):
        return self.M

    def task_coriolis_matrix(self, p, v):
        return np.zeros((2, 2))

    def gravity(self, q):
        return self.g


def simulate(ctrl, robot, cam, *, Tc=1e-3, Tf=1e-3, latency=0.0, T=3.0, x0=(0.01, -0.005),
             invalid=lambda k: False, force=None):
    """Exact ZOH point mass; frames every Tf (instantaneous), delivered after `latency`; the runner's order
    (capture, arrivals, control).  Returns times, positions [m] and torques."""
    nf, nL = round(Tf / Tc), round(latency / Tc)
    Minv = np.linalg.inv(robot.M)
    x, v = np.array(x0, float), np.zeros(2)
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
        tau = ctrl.step(t, np.zeros(robot.n_active), np.zeros(robot.n_active))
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
    ctrl, xs, taus = run("stop", gap)
    assert np.all(taus[100:150] == 0.0) and np.any(taus[150] != 0.0)
    ctrl, xs, taus = run("decay", gap)
    ratio = np.linalg.norm(taus[140]) / np.linalg.norm(taus[100])
    assert ratio == pytest.approx(math.exp(-40e-3 / 0.01), rel=1e-6)
    ctrl, xs, taus = run("hold", gap)
    assert np.allclose(taus[100:150], taus[100])          # feature and ϑ held, integral frozen (k3 = 0)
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
    from vservo.interfaces import Controller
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
