"""Discrete filters of the control laws: the IBVS-PID lead filter and the reference prefilter.

The lead filter of IBVS-PID (Trujano, Garrido, Soria, *Control visual tipo PID
para un robot paralelo plano redundante*) estimates the image velocity from image positions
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
≈ 20 Hz (zoh_mean) to ≈ 70 Hz (zoh).

``"tustin"`` — the bilinear transform (scipy's ``method="bilinear"``), for
comparison.  At ``a·dt = 0.15`` (1 kHz, a = 150) the methods give visibly
different damping.

Each update is ``ϑ_k = C ξ_k + D Y_k`` followed by ``ξ_{k+1} = Φ ξ_k + Γ Y_k``
(scipy's discrete state-space convention).

:class:`LeadFilter` is a plain LTI filter: it starts in the zero state
(as ``scipy.signal.dlsim``), and ``reset(Y0)`` starts it at rest at ``Y0``
(``ξ = -a² Y0`` for the ZOH methods, so ``ϑ = 0``).  The controller starts
it at rest on its first frame and after every gap: from the zero state the
first frame would read a step of ``a² Y`` (≈ 2e4 px/s² per px at a = 150).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from vsbase.errors import ParameterError
from vsbase.params import check_choice, check_positive

__all__ = ["METHODS", "DEFAULT_METHOD", "discretize", "lead_filter_ss", "LeadFilter", "FirstOrderLag", "check_method"]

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
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ParameterError(f"A of shape {A.shape} is not allowed: expected a square (n, n) matrix")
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
    """The IBVS-PID velocity filter ``ϑ = a² s/(s+2a) · Y``, a plain discrete LTI filter.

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
    Each step returns ``ϑ_k = C ξ_k + D Y_k`` [px/s²] and then advances
    ``ξ_{k+1} = Φ ξ_k + Γ Y_k`` (scipy's ``dlsim`` convention), independently per
    channel.  A new filter, and one after :meth:`reset` with no argument, is in
    the zero state ``ξ = 0`` (``dlsim(..., x0=0)``); ``reset(Y0)`` puts it at rest
    at ``Y0``: ``ξ = Γ Y0/(1 − Φ)`` (``= −a² Y0`` for the ZOH methods), the fixed
    point for a constant input, where ``ϑ = 0``.

    There is one implementation: :meth:`step` works on plain floats (the
    controller's per-frame path); :meth:`update` is its numpy-facing wrapper.
    The number of channels is fixed by the first step after a reset; a later
    step with another number of channels is an error, never a silent restart.
    """

    def __init__(self, a: float, dt: float, method: str = DEFAULT_METHOD):
        self.a = check_positive("a", a)
        self.dt = check_positive("dt", dt)
        self.method = check_choice("method", method, METHODS)
        self.Phi, self.Gamma, self.C, self.D = lead_filter_ss(self.a, self.dt, self.method)
        self._x: list[float] | None = None   # None: the zero state, any number of channels

    @property
    def state_space(self) -> tuple[float, float, float, float]:
        """The scalar per-channel discrete state space ``(Φ, Γ, C, D)`` (Γ, D in [1/s²])."""
        return self.Phi, self.Gamma, self.C, self.D

    def ss_matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(Φ, Γ, C, D)`` as 1×1 arrays (the form of ``scipy.signal.cont2discrete``)."""
        return tuple(np.array([[v]]) for v in self.state_space)  # type: ignore[return-value]

    @property
    def state(self) -> np.ndarray | None:
        """The state ``ξ`` per channel [px/s²] (``None``: the zero state before the first step)."""
        return None if self._x is None else np.array(self._x)

    def rest_state(self, Y0) -> np.ndarray:
        """The state at rest at the constant input ``Y0`` [px]: ``ξ* = Γ Y0/(1 − Φ)``, where ``ϑ = 0``."""
        return self.Gamma / (1.0 - self.Phi) * np.asarray(Y0, dtype=float)

    def reset(self, Y0=None) -> None:
        """``reset()``: the zero state ``ξ = 0``; ``reset(Y0)``: at rest at ``Y0`` [px] (scalar or per channel).

        At rest the next step with ``Y = Y0`` returns ``ϑ = 0`` (no kick from the
        first sample), which is how the controller starts on its first frame.
        """
        if Y0 is None:
            self._x = None
            return
        g = self.Gamma / (1.0 - self.Phi)
        self._x = [g * float(y) for y in np.ravel(np.asarray(Y0, dtype=float)).tolist()]

    def step(self, ys) -> list[float]:
        """One filter step on plain floats: ``ys`` (sequence of n floats [px]) → ``ϑ`` (list of n [px/s²])."""
        x = self._x
        if x is None:
            x = [0.0] * len(ys)
        elif len(x) != len(ys):
            raise ParameterError(f"Y has {len(ys)} channels: expected {len(x)} (the filter's state); "
                                 "reset() the filter to change the number of channels")
        C, D, P, G = self.C, self.D, self.Phi, self.Gamma
        if len(x) == 2:  # the controller's two image channels, unrolled (the same arithmetic, 4× cheaper)
            x0, x1 = x
            y0, y1 = ys
            self._x = [P * x0 + G * y0, P * x1 + G * y1]
            return [C * x0 + D * y0, C * x1 + D * y1]
        self._x = [P * xi + G * y for xi, y in zip(x, ys)]
        return [C * xi + D * y for xi, y in zip(x, ys)]

    def update(self, Y) -> np.ndarray:
        """:meth:`step` on an array: ``Y`` [px] of any shape → ``ϑ`` [px/s²] of the same shape."""
        Y = np.asarray(Y, dtype=float)
        return np.array(self.step(Y.ravel().tolist())).reshape(Y.shape)


class FirstOrderLag:
    """``y = ω/(s+ω) · u`` discretised exactly for an input held over each period (ZOH).

    With ``e = exp(-ω dt)``: ``y_k = x_k``, ``x_{k+1} = e x_k + (1 - e) u_k``
    (the exact samples of the continuous output for a piecewise-constant input
    that changes only at the ticks).  The reference prefilter of IBVS-PID is
    ``D(s) = 20/(s+20)``: ``FirstOrderLag(20.0, control_dt)``; the stepped image
    references of :mod:`vservo.references` use this class.

    One implementation: :meth:`step` on plain floats, :meth:`update` its numpy
    wrapper.  A fresh lag (and one after ``reset()``) starts at rest at its first
    input (``x_0 = u_0``, so ``y_0 = u_0``); ``reset(y0)`` sets ``x = y0``.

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
        self._x: list[float] | None = None

    def reset(self, y0=None) -> None:
        """Set the output to ``y0`` (``None``: start at the first input, i.e. at rest)."""
        self._x = None if y0 is None else [float(v) for v in np.ravel(np.asarray(y0, dtype=float)).tolist()]

    @property
    def output(self) -> np.ndarray | None:
        """The next output ``y_k = x_k`` (``None`` before the first input after ``reset()``)."""
        return None if self._x is None else np.array(self._x)

    def step(self, us) -> list[float]:
        """Return ``y_k`` (list) and advance with the inputs ``us`` (sequence of floats) held for one period."""
        x = list(us) if self._x is None else self._x
        e = self.e
        if len(x) == 2:  # the image references' two channels, unrolled (the same arithmetic)
            x0, x1 = x
            u0, u1 = us
            self._x = [e * x0 + (1.0 - e) * u0, e * x1 + (1.0 - e) * u1]
            return x
        self._x = [e * xi + (1.0 - e) * u for xi, u in zip(x, us)]
        return x

    def update(self, u) -> np.ndarray:
        """:meth:`step` on an array: ``y_k`` with the shape of ``u``."""
        u = np.asarray(u, dtype=float)
        return np.array(self.step(u.ravel().tolist())).reshape(u.shape)


def check_method(method: str) -> str:
    """Validate a discretisation name (one of :data:`METHODS`)."""
    return check_choice("discretization", method, METHODS)
