"""The search of the certificate (d): where each failed condition passes in ``a``, and the ``a`` certifying everything.

Checked against references written here: predicates with known passing sets for the interval finder; the
eigenvalues of M at each region point for the points the search samples; for the certificate's own search,
re-certifying at the reported edges, brute-force grids of ``a`` judged by independent forms (Cholesky of P and
Q, the closed-form initial error of a level set, the python-control model of the sampled loop), the closed
forms of the two algebraic bounds, and the invariance of the whole certificate under a change of image units.
"""

import dataclasses
import math

import numpy as np
import pytest

from tests.vservo.certificate_models import ConstMass, grid
from vsbase.planar import PlanarCamera
from vservo.certificate import certify, loop_context
from vservo.certificate_lyapunov import lyapunov_matrices
from vservo.certificate_sampled import timing_schedule
from vservo.certificate_search import N_BISECT, N_GRID, _search_points, passing_intervals
from vservo.ibvs import IBVSPIDGains

PAPER = IBVSPIDGains()
M0 = np.diag([0.21, 0.25])
A_RANGE = (1.0, 1e4)
# the search's grid step and the width (in log a) of the last bisection bracket: the documented resolution
LOG_STEP = math.log(A_RANGE[1] / A_RANGE[0]) / (N_GRID - 1)
RES = LOG_STEP / 2 ** N_BISECT


def _on_lattice(a):
    """An inner edge is a grid point refined by N_BISECT halvings: log(a/a_min) is a whole number of RES."""
    u = math.log(a / A_RANGE[0]) / RES
    return abs(u - round(u)) < 1e-4


# ----------------------------------------------------------------------------- the interval finder


def test_passing_intervals_against_a_predicate_with_known_edges():
    """On the search's own grid, a predicate that passes on 10 known intervals: one starting at the first grid
    point, one ending at the last, one holding at a single (odd) grid point, two separated by a single failing
    grid point, the others with random edges.  Each reported interval is one of them; an end at the grid's
    border is that grid point; an inner end is the *passing* end of the last bisection bracket, so it passes
    and lies inside the true interval within the resolution log(step)/2^N_BISECT (in log a)."""
    g = list(np.geomspace(*A_RANGE, N_GRID))
    lg = np.log(g)
    rng = np.random.default_rng(4)

    def cell(i):   # a point strictly inside the grid cell (g[i], g[i+1])
        return float(np.exp(lg[i] + rng.uniform(0.05, 0.95) * LOG_STEP))

    true = [(g[0], cell(5)), (cell(6), cell(9)), (cell(14), cell(15)), (cell(20), cell(27)), (cell(30), cell(31)),
            (cell(40), cell(48)), (cell(52), cell(60)), (cell(63), cell(70)), (cell(77), cell(81)),
            (cell(90), g[-1])]

    def ok(a):
        return any(lo <= a <= hi for lo, hi in true)

    found = passing_intervals(ok, g)
    assert len(found) == len(true)
    assert found[0][0] == g[0] and found[-1][1] == g[-1]
    for (lo, hi), (tlo, thi) in zip(found, true, strict=True):
        assert ok(lo) and ok(hi)
        assert 0.0 <= math.log(lo / tlo) <= RES * (1 + 1e-9)
        assert 0.0 <= math.log(thi / hi) <= RES * (1 + 1e-9)
    assert passing_intervals(lambda a: False, g) == ()
    assert passing_intervals(lambda a: True, g) == ((g[0], g[-1]),)


# ----------------------------------------------------------------------------- the points the search samples


class TableMass:
    """M given per region point (the point's x coordinate in mm is its index)."""

    def __init__(self, Ms):
        self.Ms = [np.asarray(M, float) for M in Ms]

    def task_mass_matrix(self, p):
        return self.Ms[round(p[0] * 1e3)]


def _rot(t):
    return np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])


def _ctx(Ms):
    pts = np.array([[i * 1e-3, 0.0] for i in range(len(Ms))])
    return loop_context(TableMass(Ms), pts, PlanarCamera(1800.0), None, timing_schedule(1e-3, 1e-3))


def _expected_points(Ms):
    """The docstring's choice from the eigenvalues in closed form (2×2 symmetric): the first point, the smallest
    λmin, the largest λmax, the largest λmax/λmin, and the middle point (index N // 2)."""
    lo, hi = [], []
    for M in Ms:
        tr, det = np.trace(M), np.linalg.det(M)
        d = math.sqrt(tr * tr / 4 - det)
        lo.append(tr / 2 - d)
        hi.append(tr / 2 + d)
    ratio = [h / m for h, m in zip(hi, lo, strict=True)]
    return sorted({0, int(np.argmin(lo)), int(np.argmax(hi)), int(np.argmax(ratio)), len(Ms) // 2})


def test_search_points_are_the_extreme_eigenvalue_points():
    """Seven points whose special points are all different (smallest λmin at 2, largest λmax at 4, most
    anisotropic — a rotated M — at 5, the middle at 3), two points, one point."""
    Ms = [np.diag([0.20, 0.22]), np.diag([0.21, 0.23]), np.diag([0.10, 0.15]), np.diag([0.20, 0.21]),
          np.diag([0.30, 0.35]), _rot(0.7) @ np.diag([0.12, 0.30]) @ _rot(0.7).T, np.diag([0.20, 0.20])]
    assert _expected_points(Ms) == [0, 2, 3, 4, 5]
    assert _search_points(_ctx(Ms)) == [0, 2, 3, 4, 5]
    two = [np.diag([0.10, 0.50]), np.diag([0.20, 0.30])]       # the first is every extreme; the middle is 1
    assert _search_points(_ctx(two)) == _expected_points(two) == [0, 1]
    assert _search_points(_ctx([M0])) == [0]


# ----------------------------------------------------------------------------- the certificate's search


def _certify(gains=PAPER, model=None, h=1800.0, pts=None, **kw):
    kw = {"frame_period_s": 4e-3, "latency_s": 8e-3, "exposure_s": 1e-3, "blur_samples": 3} | kw
    return certify(gains, ConstMass(M0) if model is None else model, np.zeros((1, 2)) if pts is None else pts,
                   PlanarCamera(h), **kw)


@pytest.fixture(scope="module")
def sampled_bound():
    """250 frames/s, 2 frames of latency, 1 ms exposure: the sampled check fails at the paper's a = 150 and passes
    for a ≈ 12–139 1/s, the Lyapunov conditions from a ≈ 122: certified for a ≈ 122–139."""
    c = _certify()
    assert c.failures() == ["sampled_data_stable"]
    return c


def _is_certified(c, a):
    return certify(dataclasses.replace(c.gains, a=a), ConstMass(M0), c.context.region_points_m,
                   c.context.true_camera, schedule=c.context.schedule, required_error_px=c.context.required_error_px,
                   search_a=False).certified


def _inside(a, intervals, rel=1e-3):
    """True/False inside/outside the intervals; None within ``rel`` of an edge (left out of the comparison)."""
    for lo, hi in intervals:
        if abs(a / lo - 1) < rel or (math.isfinite(hi) and abs(a / hi - 1) < rel):
            return None
    return any(lo < a < hi for lo, hi in intervals)


def _brute(pred, intervals, lo=1.0, hi=1e4, n=30):
    """``pred(a)`` is ``a ∈ intervals`` on a log grid (points near an edge left out); at least one point inside."""
    inside = 0
    for a in np.geomspace(lo, hi, n):
        want = _inside(a, intervals)
        if want is None:
            continue
        assert pred(a) is want, a
        inside += want
    assert inside > 0


def test_the_smallest_certifying_a_passes_every_gating_condition_and_a_smaller_one_fails(sampled_bound):
    """Re-certifying with the reported edges: both ends certify everything, 0.01 % beyond either end does not
    (the edges are bisected to 6e-6 relative); the smallest a is the lower end of the first interval."""
    c = sampled_bound
    (lo, hi), = c.analysis.a_certified_intervals
    assert c.analysis.search_ran and c.analysis.smallest_a_certified == lo
    assert 115 < lo < 130 < hi < 145
    assert _is_certified(c, lo) and _is_certified(c, hi)
    assert not _is_certified(c, lo * (1 - 1e-4)) and not _is_certified(c, hi * (1 + 1e-4))


def _pd(S):
    try:
        np.linalg.cholesky(S)
        return True
    except np.linalg.LinAlgError:
        return False


@pytest.fixture(scope="module")
def lyapunov_bound():
    """h = 1000 px/m: V and V̇ fail at a = 150 and pass from a ≈ 2e2 (the sampled loop passes up to a ≈ 4e2)."""
    c = _certify(h=1000.0, frame_period_s=1e-3, latency_s=0.0, exposure_s=0.0, blur_samples=1)
    assert c.failures() == ["V_positive_definite", "Vdot_negative_definite"]
    return c


@pytest.mark.parametrize("name,which", [("V_positive_definite", 0), ("Vdot_negative_definite", 1)])
def test_the_lyapunov_intervals_are_where_P_and_Q_are_positive_definite(lyapunov_bound, name, which):
    """Each failed Lyapunov condition's intervals are where P (resp. Q) at both λm and λM has a Cholesky factor
    (a 30-point log grid); the lower edge is that predicate's, within the search's resolution and on the grid
    of N_GRID points refined by N_BISECT halvings; the note."""
    c = lyapunov_bound

    def pd(a):
        return all(_pd(lyapunov_matrices(a, PAPER.k1, PAPER.k2, PAPER.k3, 1000.0, lam)[which]) for lam in (0.21, 0.25))
    s = c.condition(name).search
    assert s.note == "searched 1–10000 1/s" and s.largest_a is None and s.smallest_a == s.intervals[0][0]
    assert s.intervals[-1][1] == A_RANGE[1]
    _brute(pd, s.intervals, n=30)
    lo, hi = math.log(100.0), math.log(1000.0)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if pd(math.exp(mid)) else (mid, hi)
    assert 0.0 <= math.log(s.smallest_a / math.exp(hi)) <= RES * (1 + 1e-6) and _on_lattice(s.smallest_a)
    a_min = c.analysis.smallest_a_certified
    assert _is_certified(c, a_min) and not _is_certified(c, a_min * (1 - 1e-4))


def test_the_region_of_attraction_interval_is_where_the_closed_form_initial_error_covers_the_requirement():
    """A required initial error of 17.9 px over a 2×2 region (half-width 18 px), constant M (k_c = 0: the level
    is the region cap ``c = w²/max_λ (P⁻¹)_YY``): the condition passes where the initial error at rest inside
    the level set, ``√(2hc/(k1a²))``, computed here, covers 17.9 px (and P, Q are positive definite)."""
    pts = grid(0.01, 2)
    c = _certify(pts=pts, frame_period_s=1e-3, latency_s=0.0, exposure_s=0.0, blur_samples=1,
                 required_error_px=17.9)
    assert c.failures() == ["region_of_attraction"]
    w, h = c.context.region_halfwidth_px, 1800.0

    def covers(a):
        mats = [lyapunov_matrices(a, PAPER.k1, PAPER.k2, PAPER.k3, h, lam) for lam in (0.21, 0.25)]
        if not all(_pd(P) and _pd(Q) for P, Q in mats):
            return False
        level = w * w / max(np.linalg.inv(P)[0, 0] for P, _ in mats)
        return math.sqrt(2 * h * level / (PAPER.k1 * a * a)) >= 17.9
    s = c.condition("region_of_attraction").search
    assert s.note == "searched 1–10000 1/s" and s.intervals
    _brute(covers, s.intervals, n=25)
    (lo, hi), = c.analysis.a_certified_intervals
    assert s.intervals[0][0] == lo and 150 < lo < hi
    assert _is_certified(c, lo) and not _is_certified(c, lo * (1 - 1e-4))


def test_the_algebraic_bounds_are_their_closed_forms():
    """a = 15 fails a²k2 > k1: it passes for every a > √(k1/k2); k3 = 2e-5 fails k1² > a·k2·k3: it passes only
    below k1²/(k2·k3).  Both checked on either side of the bound with the certificate itself."""
    vel = _certify(IBVSPIDGains(a=15.0), frame_period_s=1e-3, latency_s=0.0, exposure_s=0.0, blur_samples=1)
    assert "velocity_gain_bound" in vel.failures()
    a0 = math.sqrt(PAPER.k1 / PAPER.k2)
    s = vel.condition("velocity_gain_bound").search
    assert s.smallest_a == pytest.approx(a0, rel=1e-15) and s.largest_a is None
    assert s.intervals == ((s.smallest_a, math.inf),) and s.note == "passes for every a > √(k1/k2)"
    assert vel.analysis.smallest_a_certified > a0
    g = IBVSPIDGains(k3=2e-5)
    itg = _certify(g, frame_period_s=1e-3, latency_s=0.0, exposure_s=0.0, blur_samples=1)
    assert "integral_gain_bound" in itg.failures()
    a1 = g.k1 ** 2 / (g.k2 * g.k3)
    s = itg.condition("integral_gain_bound").search
    assert s.smallest_a is None and s.largest_a == pytest.approx(a1, rel=1e-15)
    assert s.intervals == ((0.0, s.largest_a),)
    assert s.note == "passes only for a < k1²/(k2·k3): increasing a cannot help"
    for gg, name, a in ((PAPER, "velocity_gain_bound", a0), (g, "integral_gain_bound", a1)):
        for f, ok in ((0.999, name == "integral_gain_bound"), (1.001, name == "velocity_gain_bound")):
            c = _certify(dataclasses.replace(gg, a=f * a), frame_period_s=1e-3, latency_s=0.0, exposure_s=0.0,
                         blur_samples=1, search_a=False)
            assert c.condition(name).passed is ok


def test_no_a_passes_and_a_failure_that_does_not_depend_on_a():
    """60 ms frames with a frame of latency: no a in the range stabilises the sampled loop; a flipped handedness
    does not depend on a (and the search then reports no a certifying everything)."""
    c = _certify(frame_period_s=60e-3, latency_s=60e-3, exposure_s=0.0, blur_samples=1)
    assert c.failures() == ["sampled_data_stable"]
    s = c.condition("sampled_data_stable").search
    assert s == type(s)(None, None, (), "no a in [1, 10000] 1/s passes at 1 of the region points")
    assert c.analysis.search_ran and c.analysis.smallest_a_certified is None and c.analysis.a_certified_intervals == ()
    f = certify(PAPER, ConstMass(M0), np.zeros((1, 2)), PlanarCamera(1800.0, handedness=-1),
                PlanarCamera(1800.0, handedness=1), frame_period_s=1e-3)
    s = f.condition("handedness").search
    assert s == type(s)(None, None, (), "does not depend on a")
    assert f.analysis.smallest_a_certified is None and f.analysis.a_certified_intervals == ()


def test_the_search_is_invariant_under_a_change_of_image_units(sampled_bound):
    """Measuring the image in units s = 1e9 times larger (h → h/s, every gain → s·gain) is the same loop: P, Q
    and the monodromy change by a diagonal similarity.  The certificate must find the same intervals (relative
    1e-9) although the algebraic bounds, written with the gains alone, now compare numbers of another size."""
    s = 1e9
    g = IBVSPIDGains(PAPER.a, PAPER.k1 * s, PAPER.k2 * s, PAPER.k3 * s)
    c = _certify(g, h=1800.0 / s)
    assert c.failures() == ["sampled_data_stable"]
    assert len(c.analysis.a_certified_intervals) == len(sampled_bound.analysis.a_certified_intervals) == 1
    assert c.analysis.a_certified_intervals[0] == pytest.approx(sampled_bound.analysis.a_certified_intervals[0],
                                                               rel=1e-9)
    assert c.analysis.smallest_a_certified == pytest.approx(sampled_bound.analysis.smallest_a_certified, rel=1e-9)


class HiddenSpring(ConstMass):
    """Constant M; an uncompensated gravity whose stiffness is −300 N/m (a destabilising spring) at the region
    point (1 mm, 0) only, zero at the others."""

    def task_gravity(self, p):
        d = np.asarray(p, float) - np.array([1e-3, 0.0])
        return -300.0 * d if np.max(np.abs(d)) < 1e-4 else np.zeros(2)


def test_an_interval_found_on_the_sampled_points_is_kept_only_if_it_holds_at_every_point():
    """Four points with the same M: the search samples the first and the middle one (index 2) and there finds
    a ≈ 122–139 1/s; at the unsampled point 1 the spring makes ρ ≈ 1.03–1.06 at those ends (the reference model
    says so too), so no interval certifies the region and none is reported."""
    pts = np.array([[i * 1e-3, 0.0] for i in range(4)])
    c = _certify(model=HiddenSpring(M0), pts=pts)
    assert _search_points(c.context) == [0, 2]
    assert c.condition("sampled_data_stable").search.note == "searched 1–10000 1/s at 2 of the region points"
    lo, hi = c.condition("sampled_data_stable").search.intervals[-1]
    assert 110 < hi < 150
    from tests.vservo.sampled_reference import reference_radius  # python-control: imported only here
    s, cam = c.context.schedule, c.context.true_camera
    offs = [t - s.n_exposure for t in s.sample_ticks(s.n_exposure)]
    rho = reference_radius(a=hi, k1=PAPER.k1, k2=PAPER.k2, k3=PAPER.k3, M=M0, A_cam=cam.h_px_per_m * cam.R_hat,
                           R_hat=cam.R_hat, tick_s=s.physics_dt_s, nc=s.n_control, nf=s.n_frame, nl=s.n_latency,
                           offsets=offs, K_g=-300.0 * np.eye(2))
    assert 1.0 < rho < 2.0
    assert c.analysis.search_ran and c.analysis.a_certified_intervals == () and c.analysis.smallest_a_certified is None


def test_the_sampled_interval_is_where_the_independent_model_is_stable(sampled_bound):
    """The failed sampled condition's intervals are where the python-control model (``sampled_reference``) has
    ρ < 1, on a 20-point log grid over 1–1e4 1/s; its upper edge is that model's ρ = 1 crossing (found here by
    30 bisection steps) within the search's resolution, its edges on the grid of N_GRID points refined by
    N_BISECT halvings; the note names the range and the points searched."""
    from tests.vservo.sampled_reference import reference_radius  # python-control: imported only here
    c = sampled_bound
    s, cam = c.context.schedule, c.context.true_camera
    offs = [t - s.n_exposure for t in s.sample_ticks(s.n_exposure)]

    def rho(a):
        return reference_radius(a=a, k1=PAPER.k1, k2=PAPER.k2, k3=PAPER.k3, M=M0, A_cam=cam.h_px_per_m * cam.R_hat,
                                R_hat=cam.R_hat, tick_s=s.physics_dt_s, nc=s.n_control, nf=s.n_frame,
                                nl=s.n_latency, offsets=offs)
    search = c.condition("sampled_data_stable").search
    assert search.note == "searched 1–10000 1/s at 1 of the region points"
    assert search.smallest_a == search.intervals[0][0] and search.largest_a is None
    _brute(lambda a: bool(rho(a) < 1.0), search.intervals, n=20)
    lo, hi = math.log(130.0), math.log(150.0)
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if rho(math.exp(mid)) < 1.0 else (lo, mid)
    edge = math.exp(lo)                                  # within 1e-10 (in log a) of the crossing
    assert -1e-9 <= math.log(edge / search.intervals[-1][1]) <= RES + 1e-9
    assert _on_lattice(search.intervals[0][0]) and _on_lattice(search.intervals[-1][1])
    assert c.analysis.a_certified_intervals[-1][1] == search.intervals[-1][1]
