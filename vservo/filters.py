"""Discrete filters of the control laws: the IBVS-PID lead filter and the reference prefilter.

The lead filter (DESIGN.md §5) estimates the image velocity from image positions
without differentiating:

.. math::

    \\vartheta = \\frac{a^2 s}{s + 2a}\\, Y
    \\quad\\Longleftrightarrow\\quad
    \\dot\\xi = -2a\\,\\xi - 2a^3 Y,\\qquad \\vartheta = \\xi + a^2 Y .

For a constant ``Y`` the output decays to 0; for a ramp ``Y = r t`` it settles at
``a r / 2`` [px/s²].  The sign of the ``-2a³Y`` input matters: ``+2a³Y`` turns the
lead into a lag and the visual loop diverges.

Discretisation
--------------
All three methods are offered; **the default is ``"zoh_mean"``**, and the
stability certificate uses whichever the controller uses.  With
``e = exp(-2 a dt)`` and the input held over each period (which is what the loop
delivers: the measurement is held between frames):

``"zoh"`` — the exact held-input discretisation, output sampled at the start of
the period (identical to ``scipy.signal.cont2discrete(..., method="zoh")``)::

    Φ = e,   Γ = -a² (1 - e),   C = 1,   D = a²

``"zoh_mean"`` (default) — the same exact Φ, Γ, but the output is the **mean of
the continuous filter output over the period**, ``C = (1 - e)/(2 a dt)``,
``D = a² C``.  The controller holds ϑ over the period (ZOH torque), so the
velocity impulse it applies, ``∫ k2 a² ϑ dt``, is then exactly the continuous
law's.  Holding the start-of-period sample instead overstates the damping force
by ``2a·dt/(1 - e)`` — 1.16× at 1 kHz (a·dt = 0.15) but 4× at 70 Hz — and with
the paper's gains at h = 400 px/m this moves the lowest stable frame rate from
≈ 20 Hz (zoh_mean, as DESIGN.md §5 states) to ≈ 70 Hz (zoh).

``"tustin"`` — the bilinear transform (scipy's ``method="bilinear"``), for
comparison.  At ``a·dt = 0.15`` (1 kHz, a = 150) the methods give visibly
different damping.

Each update is ``ϑ_k = C ξ_k + D Y_k`` followed by ``ξ_{k+1} = Φ ξ_k + Γ Y_k``
(scipy's discrete state-space convention).

On the first update after :meth:`LeadFilter.reset` the state is initialised
"at rest" (``ξ = -a² Y``, so ``ϑ = 0``) rather than at zero, which would read
a step of ``a² Y`` (≈ 2e5 px/s² per px at a = 150) on the first frame.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from vsbase.params import check_choice, check_positive

METHODS = ("zoh_mean", "zoh", "tustin")
DEFAULT_METHOD = "zoh_mean"


def discretize(A, B, C, D, dt: float, method: str = "zoh"):
    """Discretise a continuous state-space model.

    Parameters
    ----------
    A, B, C, D : array_like
        Continuous model ``ẋ = A x + B u``, ``y = C x + D u``.
    dt : float
        Sample period [s], > 0.
    method : {"zoh", "tustin"}
        ``"zoh"``: exact for an input held over each period (``Φ = e^{A dt}``,
        ``Γ = ∫₀^dt e^{Aτ} dτ B`` via the block-matrix exponential).
        ``"tustin"``: bilinear transform, identical to
        ``scipy.signal.cont2discrete(..., method="bilinear")``.

    Returns
    -------
    (Phi, Gamma, Cd, Dd) : tuple of ndarray
    """
    check_positive("dt", dt)
    check_choice("method", method, ("zoh", "tustin"))
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    C = np.asarray(C, dtype=float).reshape(-1, A.shape[0])
    D = np.asarray(D, dtype=float).reshape(C.shape[0], B.shape[1])
    n, m = B.shape
    if method == "zoh":
        blk = np.zeros((n + m, n + m))
        blk[:n, :n] = A * dt
        blk[:n, n:] = B * dt
        E = expm(blk)
        return E[:n, :n], E[:n, n:], C.copy(), D.copy()
    alpha = 0.5
    ima = np.eye(n) - alpha * dt * A
    Phi = np.linalg.solve(ima, np.eye(n) + (1.0 - alpha) * dt * A)
    Gam = np.linalg.solve(ima, dt * B)
    Cd = np.linalg.solve(ima.T, C.T).T
    Dd = D + alpha * C @ Gam
    return Phi, Gam, Cd, Dd


def lead_filter_ss(a: float, dt: float, method: str = DEFAULT_METHOD) -> tuple[float, float, float, float]:
    """Scalar discrete state space ``(Φ, Γ, C, D)`` of ``ϑ = a² s/(s+2a) · Y``, one channel.

    Closed forms of :func:`discretize` applied to ``A = -2a, B = -2a³, C = 1, D = a²``
    (see the module docstring).  Units: Γ and D in [1/s²].
    """
    check_positive("a", a)
    check_positive("dt", dt)
    check_choice("method", method, METHODS)
    if method in ("zoh", "zoh_mean"):
        e = math.exp(-2.0 * a * dt)
        if method == "zoh":
            return e, -a * a * (1.0 - e), 1.0, a * a
        f = -math.expm1(-2.0 * a * dt) / (2.0 * a * dt)   # (1 - e) / (2 a dt)
        return e, -a * a * (1.0 - e), f, a * a * f
    # bilinear, alpha = 1/2, scalar: ima = 1 + a dt
    ima = 1.0 + a * dt
    phi = (1.0 - a * dt) / ima
    gam = dt * (-2.0 * a ** 3) / ima
    c = 1.0 / ima
    d = a * a + 0.5 * gam
    return phi, gam, c, d


class LeadFilter:
    """The IBVS-PID velocity filter ``ϑ = a² s/(s+2a) · Y``, updated once per frame.

    Parameters
    ----------
    a : float
        Filter parameter ``a`` [1/s], > 0 (pole at ``-2a``).
    dt : float
        Update period [s], > 0: the camera frame period when frames are slower
        than the control rate (the controller updates the filter at frame arrivals).
    method : {"zoh_mean", "zoh", "tustin"}
        Discretisation, see the module docstring (default ``"zoh_mean"``).

    Notes
    -----
    ``update(Y)`` returns ``ϑ_k = C ξ_k + D Y_k`` [px/s²] and then advances
    ``ξ_{k+1} = Φ ξ_k + Γ Y_k``.  ``Y`` may have shape (2,) or (n,); the channels
    are independent.
    """

    def __init__(self, a: float, dt: float, method: str = DEFAULT_METHOD):
        self.a = check_positive("a", a)
        self.dt = check_positive("dt", dt)
        self.method = check_choice("method", method, METHODS)
        self.Phi, self.Gamma, self.C, self.D = lead_filter_ss(self.a, self.dt, self.method)
        self._xi: np.ndarray | None = None
        self._x1 = 0.0
        self._x2 = 0.0
        self._started2 = False

    @property
    def state_space(self) -> tuple[float, float, float, float]:
        """The scalar per-channel discrete state space ``(Φ, Γ, C, D)``."""
        return self.Phi, self.Gamma, self.C, self.D

    def ss_matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(Φ, Γ, C, D)`` as 1×1 arrays (the form of ``scipy.signal.cont2discrete``)."""
        return tuple(np.array([[v]]) for v in self.state_space)  # type: ignore[return-value]

    def reset(self) -> None:
        """Forget the state; the next update starts at rest (``ϑ = 0``)."""
        self._xi = None
        self._started2 = False

    def _rest_state(self, Y):
        # state with ϑ = 0 for a constant input Y (the fixed point ξ* = Γ Y / (1 - Φ))
        if self.method in ("zoh", "zoh_mean"):
            return -self.a * self.a * Y
        return self.Gamma * Y / (1.0 - self.Phi)

    def update(self, Y) -> np.ndarray:
        """One filter step with the new measurement ``Y`` [px]; returns ``ϑ`` [px/s²]."""
        Y = np.asarray(Y, dtype=float)
        if self._xi is None or self._xi.shape != Y.shape:
            self._xi = np.asarray(self._rest_state(Y), dtype=float).copy()
        out = self.C * self._xi + self.D * Y
        self._xi = self.Phi * self._xi + self.Gamma * Y
        return out

    def update2(self, y1: float, y2: float) -> tuple[float, float]:
        """Plain-float fast path of :meth:`update` for two channels (the controller's hot path)."""
        if not self._started2:
            r1, r2 = self._rest_state(y1), self._rest_state(y2)
            self._x1, self._x2 = float(r1), float(r2)
            self._started2 = True
        C, D, P, G = self.C, self.D, self.Phi, self.Gamma
        x1, x2 = self._x1, self._x2
        self._x1 = P * x1 + G * y1
        self._x2 = P * x2 + G * y2
        return C * x1 + D * y1, C * x2 + D * y2


class FirstOrderLag:
    """``y = ω/(s+ω) · u`` discretised exactly for an input held over each period (ZOH).

    With ``e = exp(-ω dt)``: ``y_k = x_k``, ``x_{k+1} = e x_k + (1 - e) u_k``
    (the exact samples of the continuous output for a piecewise-constant input
    that changes only at the ticks).  The reference prefilter of seed 001 is
    ``D(s) = 20/(s+20)``: ``FirstOrderLag(20.0, control_dt)``.

    Parameters
    ----------
    omega : float
        Bandwidth ω [rad/s], > 0.
    dt : float
        Sample period [s], > 0.
    """

    def __init__(self, omega: float, dt: float):
        self.omega = check_positive("omega", omega)
        self.dt = check_positive("dt", dt)
        self.e = math.exp(-self.omega * self.dt)
        self._x: np.ndarray | None = None

    def reset(self, y0=None) -> None:
        """Set the output to ``y0`` (``None``: start at the first input, i.e. at rest)."""
        self._x = None if y0 is None else np.array(y0, dtype=float)

    @property
    def output(self) -> np.ndarray | None:
        return None if self._x is None else self._x.copy()

    def update(self, u) -> np.ndarray:
        """Return ``y_k`` and advance with the input ``u_k`` held for one period."""
        u = np.asarray(u, dtype=float)
        if self._x is None:
            self._x = u.copy()
        y = self._x.copy()
        self._x = self.e * self._x + (1.0 - self.e) * u
        return y


def check_method(method: str) -> str:
    """Validate a discretisation name (one of :data:`METHODS`)."""
    return check_choice("discretization", method, METHODS)
