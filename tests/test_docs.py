"""The documentation: self-contained, links that resolve, and the equations of docs/theory.md checked.

Every equation below is typed again from ``docs/theory.md`` (not imported from the code) and compared with an
independent reference: numpy.roots / numpy.linalg, scipy.signal, OpenCV, finite differences of the robot
models' inverse kinematics.  Where the code implements the same equation, it is compared too.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import cv2
import numpy as np
import pytest
import scipy.integrate
import scipy.signal

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
OUTSIDE = ("DESIGN.md", "../shared", "seeds/")
CODE_DIRS = ("vsbase", "vservo", "camera", "robots", "experiments", "tests")


# ----------------------------------------------------------------------------- self-contained, links


def _hits(paths) -> list[str]:
    out = []
    for path in paths:
        if path == Path(__file__).resolve():
            continue
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if any(s in line for s in OUTSIDE):
                out.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    return out


def _doc_files() -> list[Path]:
    return sorted(p for p in DOCS.rglob("*") if p.suffix in (".md", ".py", ".rst")
                  and "_build" not in p.parts and "generated" not in p.parts)


def test_docs_point_at_nothing_outside_the_repository():
    """docs/ cites the papers by authors and title, never notes or files that a clone does not have."""
    assert _doc_files(), "no documentation found"
    hits = _hits(_doc_files())
    assert not hits, "docs/ refers to files outside the repository:\n" + "\n".join(hits)


def test_code_points_at_nothing_outside_the_repository():
    """The code, the tests and pyproject.toml cite the papers by authors and title, never notes outside the clone."""
    files = [ROOT / "pyproject.toml"]
    for d in CODE_DIRS:
        files += sorted((ROOT / d).rglob("*.py"))
    assert len(files) > 50, "no code found: the check would pass vacuously"
    hits = _hits(files)
    assert not hits, f"{len(hits)} references to files outside the repository:\n" + "\n".join(hits)


def test_readme_points_at_nothing_outside_the_repository():
    hits = _hits([ROOT / "README.md"])
    assert not hits, f"{len(hits)} references to files outside the repository:\n" + "\n".join(hits)


_LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")


def test_every_relative_link_in_docs_resolves():
    mds = sorted(DOCS.glob("*.md")) + sorted((DOCS / "api").glob("*.md"))
    assert (DOCS / "theory.md") in mds and (DOCS / "development.md") in mds
    bad = []
    n_links = 0
    for md in mds:
        text = re.sub(r"```.*?```", "", md.read_text(encoding="utf-8"), flags=re.S)  # not code blocks
        for target in _LINK.findall(text):
            if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
                continue  # a URL, or an anchor in the same page
            n_links += 1
            path = (md.parent / target.split("#", 1)[0]).resolve()
            if not path.exists() or ROOT not in path.parents:
                bad.append(f"{md.relative_to(ROOT)}: {target}")
    assert not bad, "links that do not resolve inside the repository:\n" + "\n".join(bad)
    assert n_links > 0, "no relative link found: the link check would pass vacuously"


def test_every_public_module_has_an_api_page():
    """The API reference lists every public module of the five packages (one line per module)."""
    listed = set()
    for md in (DOCS / "api").glob("*.md"):
        listed |= set(re.findall(r"^\s{3}([a-z_][\w.]*)\s*$", md.read_text(encoding="utf-8"), flags=re.M))
    missing = []
    for pkg in ("vsbase", "vservo", "camera", "robots", "experiments"):
        for f in sorted((ROOT / pkg).rglob("*.py")):   # modules and subpackages (vservo.envs and its modules)
            parts = f.relative_to(ROOT).with_suffix("").parts
            if any(p.startswith("_") for p in parts if p != "__init__"):
                continue   # private: _name.py, __main__.py, or under a private package
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            if name not in listed:
                missing.append(name)
    assert not missing, "add these modules to their package's list in docs/api/<package>.md:\n" + "\n".join(missing)


# ----------------------------------------------------------------------------- §1 camera, handedness


def _rot(t):
    return np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])


@pytest.mark.parametrize("looking_down", [True, False])
def test_pinhole_with_perpendicular_axis_is_the_planar_model(looking_down):
    """X_i = h R(θ) F (X − O) + C_i with h = f/Z, A = R(θ)F, F = diag(1, det A), against cv2.projectPoints."""
    rng = np.random.default_rng(1)
    theta, Z, f, c = 0.7, 0.8, 900.0, np.array([63.5, 70.5])
    Rz = cv2.Rodrigues(np.array([0.0, 0.0, theta]))[0]
    R = Rz @ cv2.Rodrigues(np.array([math.pi, 0.0, 0.0]))[0] if looking_down else Rz
    t = np.array([0.03, -0.02, Z])
    K = np.array([[f, 0.0, c[0]], [0.0, f, c[1]], [0.0, 0.0, 1.0]])
    X = rng.uniform(-0.1, 0.1, (20, 2))
    uv = cv2.projectPoints(np.hstack([X, np.zeros((20, 1))]), cv2.Rodrigues(R)[0], t, K, None)[0].reshape(-1, 2)
    A = R[:2, :2]
    F = np.diag([1.0, np.sign(np.linalg.det(A))])
    th = math.atan2(A[1, 0], A[0, 0])
    np.testing.assert_allclose(_rot(th) @ F, A, atol=1e-12)
    O = -np.linalg.solve(A, t[:2])          # foot of the optical axis: A O + t_xy = 0
    model = (f / Z) * (X - O) @ (_rot(th) @ F).T + c
    np.testing.assert_allclose(model, uv, atol=1e-9)
    assert F[1, 1] == (-1.0 if looking_down else 1.0)   # looking down: a mirror image


@pytest.mark.parametrize("phi", np.linspace(-3.0, 3.0, 13))
def test_mismatched_handedness_is_a_reflection_for_every_rotation(phi):
    """G = F̂ R(φ) F: a reflection (eigenvalues ±1) when F̂ ≠ F, a rotation by ±φ when F̂ = F."""
    mirror, ident = np.diag([1.0, -1.0]), np.eye(2)
    for Fh, F in ((ident, mirror), (mirror, ident)):
        np.testing.assert_allclose(np.sort(np.linalg.eigvals(Fh @ _rot(phi) @ F).real), [-1.0, 1.0], atol=1e-12)
    for F in (ident, mirror):
        G = F @ _rot(phi) @ F
        np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(G)),
                                   np.sort_complex(np.exp([1j * phi, -1j * phi])), atol=1e-12)


# ----------------------------------------------------------------------------- §3 lead filter


def _table(a, T, method):
    """docs/theory.md §3, the table of discretisations."""
    e = math.exp(-2 * a * T)
    if method == "zoh":
        return e, -a * a * (1 - e), 1.0, a * a
    if method == "zoh_mean":
        m = (1 - e) / (2 * a * T)
        return e, -a * a * (1 - e), m, a * a * m
    return (1 - a * T) / (1 + a * T), -2 * a ** 3 * T / (1 + a * T), 1 / (1 + a * T), a * a / (1 + a * T)


@pytest.mark.parametrize("a,T", [(150.0, 1e-3), (150.0, 1 / 70), (40.0, 2e-3)])
def test_lead_filter_discretisations(a, T):
    from vservo.filters import lead_filter_ss
    cont = (np.array([[-2 * a]]), np.array([[-2 * a ** 3]]), np.array([[1.0]]), np.array([[a * a]]))
    for method, scipy_method in (("zoh", "zoh"), ("tustin", "bilinear")):
        Phi, Gam, C, D, _ = scipy.signal.cont2discrete(cont, T, method=scipy_method)
        np.testing.assert_allclose(_table(a, T, method), [Phi[0, 0], Gam[0, 0], C[0, 0], D[0, 0]], rtol=1e-12)
    # zoh_mean: the mean of the continuous output over one period, input held, from a random state
    xi0, Y = -3.0e4, 0.7
    t = np.linspace(0.0, T, 20001)
    _, y, _ = scipy.signal.lsim(cont, np.full_like(t, Y), t, X0=[xi0])
    mean = scipy.integrate.trapezoid(y, t) / T
    Phi, Gam, C, D = _table(a, T, "zoh_mean")
    assert C * xi0 + D * Y == pytest.approx(mean, rel=1e-7)
    for method in ("zoh", "zoh_mean", "tustin"):
        ref = _table(a, T, method)
        np.testing.assert_allclose(lead_filter_ss(a, T, method), ref, rtol=1e-12)
        Phi, Gam, C, D = ref
        assert D + C * Gam / (1 - Phi) == pytest.approx(0.0, abs=1e-9 * a * a)   # zero gain at z = 1


def test_lead_filter_ramp_and_the_wrong_sign():
    """ϑ → a r/2 for Y = r t; with +2a³Y the transfer function is a²(s + 4a)/(s + 2a) (a lag)."""
    a, r = 150.0, 3.0
    t = np.linspace(0.0, 0.2, 4001)
    _, y, _ = scipy.signal.lsim(([[-2 * a]], [[-2 * a ** 3]], [[1.0]], [[a * a]]), r * t, t)
    assert y[-1] == pytest.approx(a * r / 2, rel=1e-6)
    num, den = scipy.signal.ss2tf([[-2 * a]], [[2 * a ** 3]], [[1.0]], [[a * a]])
    np.testing.assert_allclose(num[0], [a * a, 4 * a ** 3], rtol=1e-12)
    np.testing.assert_allclose(den, [1.0, 2 * a], rtol=1e-12)


def test_lead_filter_start_and_restart():
    """§3: ξ* = Γ Y0/(1 − Φ) = −a² Y0 and ϑ = 0 at rest for every method; reset() is dlsim's zero state."""
    from vservo.filters import METHODS, LeadFilter
    a, T, Y0 = 150.0, 1 / 250, 1.7
    rng = np.random.default_rng(12)
    Y = rng.normal(size=(30, 2))
    for method in METHODS:
        Phi, Gam, C, D = _table(a, T, method)
        assert Gam / (1 - Phi) == pytest.approx(-a * a, rel=1e-12)
        assert D == pytest.approx(a * a * C, rel=1e-12)
        f = LeadFilter(a, T, method)
        f.reset([Y0, -Y0])
        np.testing.assert_allclose(f.state, [-a * a * Y0, a * a * Y0], rtol=1e-12)
        assert f.update([Y0, -Y0]) == pytest.approx([0.0, 0.0], abs=1e-9 * a * a)
        f.reset()
        out = np.array([f.update(y) for y in Y])
        sys_d = (np.array([[Phi]]), np.array([[Gam]]), np.array([[C]]), np.array([[D]]), T)
        for ch in range(2):
            _, ref, _ = scipy.signal.dlsim(sys_d, Y[:, ch], x0=[0.0])
            np.testing.assert_allclose(out[:, ch], ref[:, 0], rtol=1e-10, atol=1e-9)
        assert out[0, 0] == pytest.approx(D * Y[0, 0], rel=1e-12)   # from the zero state: a step of D·Y


# ----------------------------------------------------------------------------- §4 torque map


def test_pseudo_inverse_torque_map():
    from robots import five_bar
    from vservo.torque_map import torque_map
    rng = np.random.default_rng(4)
    for _ in range(20):
        S = rng.normal(size=(3, 2)) * 10.0
        u = rng.normal(size=2)
        tau = S @ np.linalg.solve(S.T @ S, u)
        np.testing.assert_allclose(S.T @ tau, u, atol=1e-12 * np.abs(u).max())
        np.testing.assert_allclose(tau, np.linalg.pinv(S.T) @ u, rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(tau, np.linalg.lstsq(S.T, u, rcond=None)[0], rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(np.linalg.pinv(S.T), np.linalg.pinv(S).T, atol=1e-12)
        n = np.cross(S[:, 0], S[:, 1])   # the null space of Sᵀ
        assert np.linalg.norm(tau + 0.1 * n) ** 2 == pytest.approx(np.linalg.norm(tau) ** 2
                                                                     + np.linalg.norm(0.1 * n) ** 2, rel=1e-9)
        np.testing.assert_allclose(torque_map(S, u), tau, rtol=1e-10, atol=1e-14)
    fb = five_bar()
    q = fb.home()
    S = fb.actuation_jacobian(q)
    u = np.array([0.3, -1.2])
    np.testing.assert_allclose(np.linalg.pinv(S.T) @ u, fb.jacobian(q).T @ u, rtol=1e-10)   # Jᵀ u
    assert not np.allclose(np.linalg.pinv(S) @ u, fb.jacobian(q).T @ u, rtol=1e-3)         # pinv(S) is not it


def test_exact_and_damped_torque_map():
    """§4: exact for any full-rank S, singular raises; damped = Σ σ/(σ² + λ²) u_i v_iᵀ u, ‖τ‖ ≤ ‖u‖/(2λ)."""
    from vsbase.errors import SingularConfiguration
    from vservo.torque_map import torque_map, torque_map_info
    rng = np.random.default_rng(13)
    for _ in range(20):
        U, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        V, _ = np.linalg.qr(rng.normal(size=(2, 2)))
        u = rng.normal(size=2)
        # full rank, cond(S) up to 1e4 (ten times the safety region's bound): the exact map, not damped.  (The 2×2
        # normal equations lose cond² ε in Sᵀτ = u: 2e-8 at cond 1e4, 2 % at 1e7, while τ stays within 1e-8 of lstsq.)
        S = U[:, :2] @ np.diag([10.0, 10.0 * 10 ** rng.uniform(-4, -1)]) @ V.T
        ref = np.linalg.lstsq(S.T, u, rcond=None)[0]
        info = torque_map_info(S, u)
        assert not info.damped
        np.testing.assert_allclose(S.T @ info.tau, u, rtol=1e-6, atol=1e-7 * np.abs(u).max())
        np.testing.assert_allclose(info.tau, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
        sig = np.array([10.0, rng.uniform(0.0, 2.0)])
        S = U[:, :2] @ np.diag(sig) @ V.T
        eps = 2.0 * 10 ** rng.uniform(0, 0.3)          # above σ_min: damped
        lam2 = eps ** 2 - sig[1] ** 2
        svd_form = sum(sig[i] / (sig[i] ** 2 + lam2) * U[:, i] * (V[:, i] @ u) for i in range(2))
        info = torque_map_info(S, u, damping_threshold=eps)
        assert info.damped and info.sigma_min == pytest.approx(sig[1], rel=1e-9, abs=1e-12)
        np.testing.assert_allclose(info.tau, S @ np.linalg.solve(S.T @ S + lam2 * np.eye(2), u), rtol=1e-9)
        np.testing.assert_allclose(info.tau, svd_form, rtol=1e-9, atol=1e-12)
        assert np.linalg.norm(info.tau) <= np.linalg.norm(u) / (2 * math.sqrt(lam2)) * (1 + 1e-12)
        S_at = U[:, :2] @ np.diag([10.0, eps * (1 + 1e-9)]) @ V.T   # continuous at σ_min = ε
        np.testing.assert_allclose(torque_map(S_at, u, damping_threshold=eps),
                                   torque_map(U[:, :2] @ np.diag([10.0, eps * (1 - 1e-9)]) @ V.T, u,
                                              damping_threshold=eps), rtol=1e-6)
    S0 = np.outer([1.0, 2.0, -1.0], [0.6, 0.8])         # rank 1
    with pytest.raises(SingularConfiguration):
        torque_map(S0, [1.0, 0.0])
    tau = torque_map(S0, [1.0, 0.0], damping_threshold=1.0)   # damped: bounded even for a singular S
    assert np.all(np.isfinite(tau)) and np.linalg.norm(tau) <= 1.0 / 2.0 * (1 + 1e-12)


# ----------------------------------------------------------------------------- §5 Lyapunov, stability boundary


def _doc_P_Q_A(a, k1, k2, k3, h, lam):
    """docs/theory.md §5, per eigen-direction: V = xᵀPx, V̇_quad = −xᵀQx, ẋ = Ax; x = (Y, Ẋ, ϑ, Z)."""
    P = np.array([[k1 * a * a / (2 * h), -k1 * lam / (2 * h * a * k2), 0.0, k3 * a * a / (2 * h)],
                  [-k1 * lam / (2 * h * a * k2), lam / 2, lam / (2 * h * a), -k3 * lam / (2 * h * a * k2)],
                  [0.0, lam / (2 * h * a), k2 / (2 * h), 0.0],
                  [k3 * a * a / (2 * h), -k3 * lam / (2 * h * a * k2), 0.0, k1 * k3 * a / (h * k2)]])
    Q = np.array([[(a / h) * (k1 * k1 / k2 - a * k3), k3 * lam / (2 * a * h * k2), 0.0, 0.0],
                  [k3 * lam / (2 * a * h * k2), (a - k1 / (a * k2)) * lam, lam / h, 0.0],
                  [0.0, lam / h, a * k2 / h, 0.0],
                  [0.0, 0.0, 0.0, a * k3 * k3 / (h * k2)]])
    A = np.array([[0.0, -h, 0.0, 0.0],
                  [k1 * a * a / lam, 0.0, k2 * a * a / lam, k3 * a * a / lam],
                  [0.0, -a * a * h, -2 * a, 0.0],
                  [1.0, 0.0, 0.0, 0.0]])
    return P, Q, A


def _random_gains(rng, k3_zero=False):
    a = 150.0 * 10 ** rng.uniform(-0.5, 0.5)
    k1 = 3.863e-6 * 10 ** rng.uniform(-1, 1)
    k2 = 9.66e-9 * 10 ** rng.uniform(-1, 1)
    k3 = 0.0 if k3_zero else 5.73e-8 * 10 ** rng.uniform(-2, 2)
    return a, k1, k2, k3, 10 ** rng.uniform(2, 3.7), rng.uniform(0.05, 0.6)


@pytest.mark.parametrize("k3_zero", [False, True])
def test_lyapunov_identity(k3_zero):
    """Q = −(AᵀP + PA) for the documented P, Q, A; the certificate builds the same matrices."""
    from vservo.certificate import closed_loop_matrix, lyapunov_matrices
    rng = np.random.default_rng(5 + k3_zero)
    for _ in range(50):
        a, k1, k2, k3, h, lam = _random_gains(rng, k3_zero)
        P, Q, A = _doc_P_Q_A(a, k1, k2, k3, h, lam)
        n = 3 if k3 == 0.0 else 4
        P, Q, A = P[:n, :n], Q[:n, :n], A[:n, :n]
        D = np.diag(1.0 / np.sqrt(np.abs(np.diag(P))))   # compare in a scaling where P has a unit diagonal
        np.testing.assert_allclose(D @ -(A.T @ P + P @ A) @ D, D @ Q @ D, atol=1e-9 * np.abs(D @ Q @ D).max())
        Pc, Qc = lyapunov_matrices(a, k1, k2, k3, h, lam)
        np.testing.assert_allclose(Pc, P, rtol=1e-12, atol=0)
        np.testing.assert_allclose(Qc, Q, rtol=1e-12, atol=0)
        np.testing.assert_allclose(closed_loop_matrix(a, k1, k2, k3, h, lam), A, rtol=1e-12, atol=0)


def _doc_V(gains, h, Y, Xd, vt, Z, M):
    """V of docs/theory.md §5 for 2-vectors and a 2×2 M."""
    a, k1, k2, k3 = gains
    MX = M @ Xd
    return (k1 * a * a / (2 * h) * Y @ Y + 0.5 * Xd @ MX + k2 / (2 * h) * vt @ vt
            + k1 * k3 * a / (h * k2) * Z @ Z - k1 / (h * a * k2) * Y @ MX + vt @ MX / (h * a)
            - k3 / (h * a * k2) * Z @ MX + k3 * a * a / h * Y @ Z)


def test_lyapunov_rate_with_coriolis():
    """Along M Ẍ + C Ẋ = u with Ṁ = C + Cᵀ, dV/dt equals the documented V̇ including wᵀCᵀẊ (2-D, full M)."""
    rng = np.random.default_rng(6)
    resolved = 0
    for _ in range(20):
        a, k1, k2, k3, h, _ = _random_gains(rng)
        B = rng.normal(size=(2, 2))
        M = B @ B.T + 0.1 * np.eye(2)
        C = rng.normal(size=(2, 2)) * 0.5
        Y, Xd, vt, Z = (rng.normal(size=2) * s for s in (1.0, 0.1, 1e2, 1.0))


        u = k1 * a * a * Y + k2 * a * a * vt + k3 * a * a * Z
        rates = (-h * Xd, np.linalg.solve(M, u - C @ Xd), -2 * a * vt - a * a * h * Xd, Y, C + C.T)
        state = (Y, Xd, vt, Z, M)
        eps = 1e-7
        up = _doc_V((a, k1, k2, k3), h, *(s + eps * r for s, r in zip(state, rates)))
        dn = _doc_V((a, k1, k2, k3), h, *(s - eps * r for s, r in zip(state, rates)))
        numeric = (up - dn) / (2 * eps)
        MX = M @ Xd
        w = -k1 / (h * a * k2) * Y + vt / (h * a) - k3 / (h * a * k2) * Z
        terms = np.array([-(a / h) * (k1 * k1 / k2 - a * k3) * Y @ Y, -k3 / (a * h * k2) * Y @ MX,
                          -(a - k1 / (a * k2)) * Xd @ MX, -(2 / h) * vt @ MX, -(a * k2 / h) * vt @ vt,
                          -a * k3 * k3 / (h * k2) * Z @ Z, w @ (C.T @ Xd)])
        tol = 1e-6 * np.abs(terms).sum()
        assert numeric == pytest.approx(terms.sum(), abs=tol)
        resolved += abs(terms[-1]) > 10 * tol
    assert resolved >= 10   # the cubic Coriolis term is well above the tolerance in most samples


def _doc_boundary(a, k1, k2, k3, h, lam) -> bool:
    if k3 == 0.0:
        return True
    return k3 < 2 * a ** 3 * k2 and (h / lam) * (2 * a * k1 + k3) * (2 * a ** 3 * k2 - k3) > 8 * a * k3


def test_exact_continuous_stability_boundary():
    """The Routh–Hurwitz boundary of docs/theory.md §5 against numpy.roots of p(s) and eig(A)."""
    rng = np.random.default_rng(7)
    n_stable = n_unstable = 0
    for i in range(1500):
        a, k1, k2, k3, h, lam = _random_gains(rng, k3_zero=(i % 10 == 0))
        if i % 3 == 1:   # also near 2a³k2 and beyond it
            k3 = 2 * a ** 3 * k2 * rng.uniform(0.0, 2.0)
        g = h * a * a / lam
        p = [1.0, 2 * a, g * (k1 + a * a * k2), g * (2 * a * k1 + k3), 2 * a * g * k3]
        roots = np.roots(p if k3 > 0 else p[:4])
        if i % 10 < 2:   # p is the characteristic polynomial of the documented A
            _, _, A = _doc_P_Q_A(a, k1, k2, k3, h, lam)
            A = A if k3 > 0 else A[:3, :3]
            np.testing.assert_allclose(np.poly(A), p if k3 > 0 else p[:4], rtol=1e-9, atol=1e-9 * max(p))
        scale = np.abs(roots).max()
        margin = -roots.real.max() / scale
        if abs(margin) < 1e-6:
            continue   # on the boundary within round-off
        stable = margin > 0
        assert stable == _doc_boundary(a, k1, k2, k3, h, lam), (a, k1, k2, k3, h, lam, roots)
        n_stable += stable
        n_unstable += not stable
    assert n_stable > 150 and n_unstable > 150   # both sides sampled


def test_boundary_against_the_certificate_functions():
    """§5: p(s) is characteristic_polynomial and det(sI − A); continuous_stable and the h threshold agree."""
    from vservo.certificate_lyapunov import (
        characteristic_polynomial,
        closed_loop_matrix,
        continuous_h_threshold,
        continuous_stable,
    )
    from vservo.ibvs import IBVSPIDGains
    rng = np.random.default_rng(14)
    for i in range(300):
        a, k1, k2, k3, h, lam = _random_gains(rng, k3_zero=(i % 5 == 0))
        if i % 3 == 1:
            k3 = 2 * a ** 3 * k2 * rng.uniform(0.0, 2.0)
        g = h * a * a / lam
        p = ([1.0, 2 * a, g * (k1 + a * a * k2), g * (2 * a * k1 + k3), 2 * a * g * k3] if k3 > 0
             else [1.0, 2 * a, g * (k1 + a * a * k2), 2 * a * g * k1])
        np.testing.assert_allclose(characteristic_polynomial(a, k1, k2, k3, h, lam), p, rtol=1e-12)
        np.testing.assert_allclose(np.poly(closed_loop_matrix(a, k1, k2, k3, h, lam)), p, rtol=1e-8,
                                   atol=1e-9 * max(p))
        assert continuous_stable(a, k1, k2, k3, h, lam) == _doc_boundary(a, k1, k2, k3, h, lam)
        if 0 < k3 < 2 * a ** 3 * k2:
            h_min = 8 * a * k3 * lam / ((2 * a * k1 + k3) * (2 * a ** 3 * k2 - k3))
            assert continuous_h_threshold(IBVSPIDGains(a, k1, k2, k3), lam) == pytest.approx(h_min, rel=1e-12)
            assert _doc_boundary(a, k1, k2, k3, 1.01 * h_min, lam) and not _doc_boundary(a, k1, k2, k3,
                                                                                          0.99 * h_min, lam)


def test_lyapunov_conditions_certify_about_a_third_of_the_stable_plane():
    """§5: at h = 1800 px/m, λ ∈ [0.211, 0.245] kg, k1, k2 ÷/× 100 (21 × 21): about 34 % of the stable points."""
    from vservo.certificate_lyapunov import continuous_stable, lyapunov_certifies, lyapunov_share_of_stable_plane
    from vservo.ibvs import IBVSPIDGains
    paper = IBVSPIDGains()
    lm, lM, h = 0.2108, 0.2447, 1800.0
    share, n_stable = lyapunov_share_of_stable_plane(paper, h, lm, lM, n=21)
    assert n_stable > 0.9 * 21 * 21        # "nearly all of it stable"
    assert share == pytest.approx(0.34, abs=0.01)
    for k1 in np.geomspace(paper.k1 / 100, paper.k1 * 100, 9):   # sufficient: certified ⇒ stable
        for k2 in np.geomspace(paper.k2 / 100, paper.k2 * 100, 9):
            g = IBVSPIDGains(paper.a, float(k1), float(k2), paper.k3)
            if lyapunov_certifies(g, h, lm, lM):
                assert all(continuous_stable(g.a, g.k1, g.k2, g.k3, h, lam) for lam in (lm, lM))


# ----------------------------------------------------------------------------- §6 the sampled-data loop


@pytest.mark.parametrize("n_e,K", [(0, 3), (20, 1), (20, 3), (20, 5), (7, 4), (30, 7)])
def test_blur_sample_ticks(n_e, K):
    """t_j = c − n_e + round(j n_e/(K − 1)), clamped at 0, merged; their mean is mid-exposure when K − 1 | n_e."""
    from vservo.timing import Schedule
    dt = 1e-4
    s = Schedule(dt, 1e-3, 1.0, 40 * dt, n_e * dt, 0.0, K)
    for c in (0, 5, 40, 400):
        doc = [c] if n_e == 0 or K == 1 else sorted({max(0, c - n_e + round(j * n_e / (K - 1))) for j in range(K)})
        assert s.sample_ticks(c) == doc
        if c >= n_e and K > 1 and n_e % (K - 1) == 0:
            assert np.mean(s.sample_ticks(c)) == pytest.approx(c - n_e / 2)


def test_computed_torque_error_dynamics():
    """s³ + Kv s² + Kp s + Ki is Hurwitz iff Kp, Kv > 0 and 0 ≤ Ki < Kv Kp (docs/theory.md §9)."""
    rng = np.random.default_rng(9)
    for _ in range(500):
        kp, kv = 10 ** rng.uniform(0, 3, 2)
        ki = kp * kv * rng.uniform(0.0, 2.0)
        r = np.roots([1.0, kv, kp, ki])
        if abs(ki - kp * kv) < 1e-6 * kp * kv:
            continue
        assert (r.real.max() < 0) == (ki < kv * kp)


# ----------------------------------------------------------------------------- §7, §8 robots


def _fd_ik(ik, x, d=1e-7):
    cols = []
    for j in range(2):
        e = np.zeros(2)
        e[j] = d
        cols.append((np.asarray(ik(x + e)) - np.asarray(ik(x - e))) / (2 * d))
    return np.stack(cols, axis=-1)


def test_five_bar_S_rows_and_passive_rates():
    from robots import five_bar
    fb = five_bar()
    p = fb.workspace_center()
    for dp in ([0.0, 0.0], [0.03, -0.02], [-0.04, 0.03]):
        x = p + np.array(dp)
        q = fb.ik(x)
        t3, t4 = fb.passive_angles(q)
        t2, t5 = q
        L2, L3, L4, L5 = fb.params.L2_m, fb.params.L3_m, fb.params.L4_m, fb.params.L5_m
        s = lambda i, j: math.sin(i - j)
        S_doc = np.array([[math.cos(t3), math.sin(t3)] / np.float64(L2 * s(t3, t2)),
                          [math.cos(t4), math.sin(t4)] / np.float64(L5 * s(t4, t5))])
        np.testing.assert_allclose(S_doc, _fd_ik(lambda y, q=q: fb.ik(y, q_near=q), x), rtol=1e-6)
        np.testing.assert_allclose(fb.actuation_jacobian(q), S_doc, rtol=1e-12)
        w2, w5 = 0.7, -0.4
        w3 = (L5 * s(t4, t5) * w5 - L2 * s(t4, t2) * w2) / (L3 * s(t4, t3))
        w4 = (L2 * s(t3, t2) * w2 - L5 * s(t3, t5) * w5) / (L4 * s(t3, t4))
        np.testing.assert_allclose(fb.passive_rates(q, [w2, w5]), [w3, w4], rtol=1e-12)
        # the loop closes at first order: B + L3 e3 and D + L4 e4 move alike
        vB = L2 * w2 * np.array([-math.sin(t2), math.cos(t2)]) + L3 * w3 * np.array([-math.sin(t3), math.cos(t3)])
        vD = L5 * w5 * np.array([-math.sin(t5), math.cos(t5)]) + L4 * w4 * np.array([-math.sin(t4), math.cos(t4)])
        np.testing.assert_allclose(vB, vD, atol=1e-12)


def test_three_rrr_S_W_and_kinetic_energy():
    from robots import three_rrr
    r = three_rrr()
    L = r.params.L_m
    l, b, g = r.params.arm_constants
    c = r.workspace_center()
    np.testing.assert_allclose(np.linalg.eigvalsh(r.task_mass_matrix(c)), [0.227, 0.227], rtol=1e-2)
    rng = np.random.default_rng(8)
    for dx in ([0.0, 0.0], [0.03, -0.02], [-0.04, 0.04]):
        x = c + np.array(dx)
        q, al = r.ik_arms(x)
        np.testing.assert_allclose(r.ik(x), q, rtol=0, atol=0)   # ik: the active angles only
        e = lambda t: np.array([math.cos(t), math.sin(t)])
        S_doc = np.array([e(q[i] + al[i]) / (L * math.sin(al[i])) for i in range(3)])
        A_doc = np.array([-(e(q[i]) + e(q[i] + al[i])) / (L * math.sin(al[i])) for i in range(3)])
        np.testing.assert_allclose(S_doc, _fd_ik(lambda y, q=q: r.ik(y, q_near=q), x), rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(A_doc, _fd_ik(lambda y: r.ik_arms(y)[1], x), rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(r.S(q, al), S_doc, rtol=1e-12)
        np.testing.assert_allclose(r.W(x), np.vstack([S_doc, A_doc]), rtol=1e-12, atol=1e-12)
        v = rng.normal(size=2) * 0.1
        ke = 0.0
        for i in range(3):
            ca = math.cos(al[i])
            Mb = np.array([[l + 2 * b * ca, g + b * ca], [g + b * ca, g]])
            qd = np.array([S_doc[i] @ v, A_doc[i] @ v])
            ke += 0.5 * qd @ Mb @ qd
        assert 0.5 * v @ r.task_mass_matrix(x) @ v == pytest.approx(ke, rel=1e-12)


# ----------------------------------------------------------------------------- §11 plants, §12 tracker


def test_chipmunk_order_and_the_leapfrog_readout():
    """§11: pymunk drifts with the old velocity, then kicks; y + h/2·v is the leapfrog (DKD) state."""
    import pymunk
    space = pymunk.Space()
    body = pymunk.Body(2.0, 1.0)
    space.add(body)
    body.position, body.velocity = (0.1, -0.2), (0.3, 0.5)
    h, f = 1e-3 / 3, (0.4, -1.0)
    body.force = f
    space.step(h)
    np.testing.assert_allclose(tuple(body.position), (0.1 + h * 0.3, -0.2 + h * 0.5), rtol=0, atol=1e-15)
    np.testing.assert_allclose(tuple(body.velocity), (0.3 + h * f[0] / 2.0, 0.5 + h * f[1] / 2.0), atol=1e-15)

    def acc(x):
        return -9.0 * math.sin(x) - 0.5 * x ** 3

    rng = np.random.default_rng(15)
    hs = rng.uniform(1e-4, 4e-4, 200)
    x, v = 0.8, -0.3                        # leapfrog, full steps
    y, w = x - hs[0] / 2 * v, v            # Chipmunk, positions h/2 behind
    for k, hk in enumerate(hs):
        xm = x + hk / 2 * v
        v = v + hk * acc(xm)
        x = xm + hk / 2 * v
        y = y + hk * w
        w = w + hk * acc(y)
        assert y + hk / 2 * w == pytest.approx(x, rel=1e-12, abs=1e-14)   # the readout
        if k + 1 < len(hs):
            y = y + (hk - hs[k + 1]) / 2 * w   # the plant re-drifts to the next substep's half
    x0, v0, a = 0.2, 0.7, -3.0              # constant acceleration: the readout exact, y lags by h/2·v
    h, n = 1e-3 / 3, 30
    y, w = x0 - h / 2 * v0, v0
    for _ in range(n):
        y, w = y + h * w, w + h * a
    t = n * h
    assert y + h / 2 * w == pytest.approx(x0 + v0 * t + a * t * t / 2, rel=1e-12)
    assert abs(y - (x0 + v0 * t + a * t * t / 2)) == pytest.approx(h / 2 * abs(w), rel=1e-9)


def _shape_compactness(mask) -> float:
    m = cv2.moments(mask.astype(np.uint8), binaryImage=True)
    return 2 * math.pi * (m["mu20"] + m["mu02"]) / m["m00"] ** 2


def test_marker_compactness():
    """§12: c = 2π(μ20 + μ02)/A is 1 for a disc, (a² + b²)/(2ab) for an ellipse, 1.5 for two touching discs."""
    yy, xx = np.mgrid[0:400, 0:400].astype(float)
    r = 40.0
    assert _shape_compactness((xx - 200) ** 2 + (yy - 200) ** 2 <= r * r) == pytest.approx(1.0, rel=2e-3)
    for a, b in ((80.0, 40.0), (60.0, 20.0)):
        c = _shape_compactness(((xx - 200) / a) ** 2 + ((yy - 200) / b) ** 2 <= 1.0)
        assert c == pytest.approx((a * a + b * b) / (2 * a * b), rel=1e-2)   # rasterised: 0.6 % at b = 20 px
    assert (80 ** 2 + 40 ** 2) / (2 * 80 * 40) == 1.25
    two = ((xx - 200 + r) ** 2 + (yy - 200) ** 2 <= r * r) | ((xx - 200 - r) ** 2 + (yy - 200) ** 2 <= r * r)
    assert _shape_compactness(two) == pytest.approx(1.5, rel=3e-3)


@pytest.mark.parametrize("handedness", [-1, 1])
def test_planar_calibration_recovers_the_model(handedness):
    """§12: [[a, −b], [b, a]] F X + t with h = √(a² + b²), θ = atan2(b, a), O = (h R F)⁻¹ (C_i − t)."""
    from camera.calibrate import fit_planar_camera
    h, theta, O, C = 1800.0, 0.3, np.array([0.02, -0.01]), np.array([64.0, 60.0])
    F = np.diag([1.0, float(handedness)])
    rng = np.random.default_rng(16)
    X = rng.uniform(-0.03, 0.03, (60, 2))
    Xi = (X - O) @ (h * _rot(theta) @ F).T + C
    a, b = h * math.cos(theta), h * math.sin(theta)
    t = C - h * _rot(theta) @ F @ O
    np.testing.assert_allclose((X @ F.T) @ np.array([[a, -b], [b, a]]).T + t, Xi, atol=1e-9)
    M, _ = cv2.estimateAffinePartial2D((X @ F.T).reshape(-1, 1, 2), Xi.reshape(-1, 1, 2))
    np.testing.assert_allclose(M, np.column_stack([[a, b], [-b, a], t]), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(np.linalg.solve(h * _rot(theta) @ F, C - t), O, atol=1e-12)
    fit = fit_planar_camera(X, Xi, c_px=tuple(C))
    assert fit.handedness == handedness and fit.n_inliers == len(X)
    # OpenCV's refinement stops at about 1e-8 relative
    assert fit.h_px_per_m == pytest.approx(h, rel=1e-6) and fit.theta_rad == pytest.approx(theta, abs=1e-6)
    np.testing.assert_allclose(fit.O_W_m, O, atol=1e-7)
    assert fit.rms_px < 1e-6


# ----------------------------------------------------------------------------- §10 lost marker


class _FixedS:
    """A robot model with a constant S (3×2) [rad/m]: the law's torques are then the documented ones exactly."""

    n_active = 3

    def __init__(self, S):
        self.S = np.asarray(S, dtype=float)

    def actuation_jacobian(self, q):
        return self.S

    def actuation_rows(self, q):           # the contract's float form, what the law calls
        return [tuple(r) for r in self.S.tolist()]

    def gravity(self, q):
        return np.zeros(3)

    def gravity_floats(self, q):
        return (0.0, 0.0, 0.0)


@pytest.mark.parametrize("policy", ["hold", "decay", "brake", "stop"])
def test_lost_marker_policies_and_the_fade_in(policy):
    """§10: the torque table while blind, N consecutive valid frames to re-acquire, φ = 1 − (1 − φ_r)e^{−(t−t_r)/τ_d}
    after."""
    from vsbase.measurement import Measurement
    from vsbase.planar import PlanarCamera
    from vservo.ibvs import IBVSPID, IBVSPIDGains, IBVSPIDOptions
    from vservo.references import ConstantReference
    S = np.array([[8.0, 1.0], [-3.0, 9.0], [-5.0, -7.0]])
    gains = IBVSPIDGains()
    opts = IBVSPIDOptions(invalid_policy=policy, reacquire_frames=3, decay_tau_s=0.02)
    D, tau_d, a2 = opts.brake_damping_Nms_per_rad, opts.decay_tau_s, gains.a ** 2
    ctrl = IBVSPID(gains, _FixedS(S), PlanarCamera(h_px_per_m=1800.0, handedness=1), ConstantReference((60.0, 64.0)),
                   control_dt_s=1e-3, frame_period_s=4e-3, options=opts)
    cols = {c: i for i, c in enumerate(ctrl.log_columns)}
    pinv = S @ np.linalg.inv(S.T @ S)
    qd = np.array([0.3, -0.2, 0.1])
    frames = {k * 4: (50.0 + 0.5 * k, 70.0 - 0.3 * k) for k in range(12)}   # ticks → marker [px]
    invalid = {12, 16}                                                          # two invalid frames
    u_gap = t_blind = t_r = phi_r = None
    for tick in range(45):
        t = tick * 1e-3
        if tick in frames:
            ok = tick not in invalid
            ctrl.measure(t, Measurement(t, np.array(frames[tick] if ok else (np.nan, np.nan)), ok))
            if not ok and t_blind is None:
                t_blind = t
            if tick == 28:   # the third consecutive valid frame after the gap (20, 24, 28)
                assert ctrl.tracking
                t_r, phi_r = t, math.exp(-(t - t_blind) / tau_d)   # the weight the blind period reached
            elif 12 <= tick < 28:
                assert not ctrl.tracking
        tau = ctrl.step(t, np.zeros(3), qd)
        log = ctrl.log_values()
        u_log = np.array([log[cols["ux_N"]], log[cols["uy_N"]]])
        Y = np.array([log[cols["Y1_px"]], log[cols["Y2_px"]]])
        vt = np.array([log[cols["vt1"]], log[cols["vt2"]]])
        I = np.array([log[cols["intY1_px_s"]], log[cols["intY2_px_s"]]])
        law = gains.k1 * a2 * Y + gains.k2 * a2 * vt + gains.k3 * a2 * I
        if tick == 11:
            u_gap = u_log
        if 12 <= tick < 28:   # blind
            tb = t - t_blind
            expected = {"hold": pinv @ (math.exp(-tb / tau_d) * law) - D * qd,
                        "decay": pinv @ (math.exp(-tb / tau_d) * u_gap) - D * qd,
                        "brake": -D * qd, "stop": np.zeros(3)}[policy]
            np.testing.assert_allclose(tau, expected, rtol=1e-9, atol=1e-12)
        elif tick >= 28:       # re-acquired: the force fades in, the brake fades out
            phi = 1.0 - (1.0 - phi_r) * math.exp(-(t - t_r) / tau_d)
            np.testing.assert_allclose(u_log, phi * law, rtol=1e-9, atol=1e-15)
            np.testing.assert_allclose(tau, pinv @ (phi * law) - (1 - phi) * D * qd, rtol=1e-9, atol=1e-12)
        else:
            np.testing.assert_allclose(tau, pinv @ law, rtol=1e-9, atol=1e-15)
