"""An independent model of the linearised sampled IBVS-PID loop, for the certificate's tests.

Written apart from :mod:`vservo.certificate_sampled` on purpose, with a different
formulation: one step per physics tick (no event jumps), a shift register of
the image positions of the last ``L`` ticks instead of blur accumulators and
pending frames, the frame recomputed from that register whenever the
controller needs it, the plant and the lead filter discretised by
python-control (``control.c2d``; the period-averaged output of ``"zoh_mean"``
from an integrator appended to the filter).  The timing rules are the runner's
(:func:`vservo.loop.run_loop`), written out again from its docstring:

* the frame captured at tick ``c`` (a multiple of ``nf``) is the mean of the
  image positions at ``c + o`` for the blur offsets ``o``; it arrives at
  ``c + nl``;
* at a control tick (a multiple of ``nc``) the controller uses the latest
  arrived frame; the lead filter runs once if some frame arrived in the ticks
  ``(t − nc, t]``; the integral adds ``T_c·Y``; the force is held to the next
  control tick.
"""

from __future__ import annotations

import math

import control
import numpy as np


def filter_matrices(a: float, Tf: float, method: str) -> tuple[float, float, float, float]:
    """``(Φ, Γ, C, D)`` of ``a² s/(s + 2a)`` from python-control."""
    if method == "tustin":
        d = control.c2d(control.ss([[-2 * a]], [[-2 * a ** 3]], [[1.0]], [[a * a]]), Tf, method="bilinear")
        return float(d.A[0, 0]), float(d.B[0, 0]), float(d.C[0, 0]), float(d.D[0, 0])
    # state (ξ, w) with ẇ = ϑ = ξ + a² Y: w(T)/T over one held period is the mean output
    sys = control.ss([[-2 * a, 0.0], [1.0, 0.0]], [[-2 * a ** 3], [a * a]], np.eye(2), np.zeros((2, 1)))
    d = control.c2d(sys, Tf, method="zoh")
    Phi, Gam = float(d.A[0, 0]), float(d.B[0, 0])
    if method == "zoh":
        return Phi, Gam, 1.0, a * a
    return Phi, Gam, float(d.A[1, 0]) / Tf, float(d.B[1, 0]) / Tf


def reference_monodromy(*, a, k1, k2, k3, M, A_cam, R_hat, tick_s, nc, nf, nl, offsets, method="zoh_mean",
                        K_g=None) -> np.ndarray:
    """Monodromy over ``lcm(nc, nf)`` ticks of the tick-by-tick model (state ``x, v, register, ξ, ϑ, z, u``)."""
    M = np.asarray(M, float)
    Minv = np.linalg.inv(M)
    Kg = np.zeros((2, 2)) if K_g is None else np.asarray(K_g, float)
    Ac = np.block([[np.zeros((2, 2)), np.eye(2)], [-Minv @ Kg, np.zeros((2, 2))]])
    Bc = np.vstack([np.zeros((2, 2)), Minv])
    pd = control.c2d(control.ss(Ac, Bc, np.eye(4), np.zeros((4, 2))), tick_s, method="zoh")
    Ad, Bd = np.asarray(pd.A), np.asarray(pd.B)
    Phi, Gam, Cf, Df = filter_matrices(a, nf * tick_s, method)
    L = nf + nl - min(offsets) + 1           # register: image positions at lags 1..L
    n = 4 + 2 * L + 8
    ix, ir, ixi, ivt, iz, iu = 0, 4, 4 + 2 * L, 6 + 2 * L, 8 + 2 * L, 10 + 2 * L
    H = math.lcm(nc, nf)
    X = np.eye(n)                             # each column: the state from one initial basis vector
    A_cam, RhT = np.asarray(A_cam, float), np.asarray(R_hat, float).T
    a2, Tc = a * a, nc * tick_s

    def image(lag):                           # image position `lag` ticks ago (lag 0: now)
        return A_cam @ X[ix:ix + 2] if lag == 0 else X[ir + 2 * (lag - 1):ir + 2 * lag]

    for t in range(H):
        if t % nc == 0:
            c = (t - nl) // nf * nf               # latest capture that has arrived
            frame = sum(image(t - (c + o)) for o in offsets) / len(offsets)
            Y = -(RhT @ frame)
            arrived = any(t - nc < cc + nl <= t for cc in range(c - 2 * nc - nf, c + 1) if cc % nf == 0)
            if arrived:
                X[ivt:ivt + 2] = Cf * X[ixi:ixi + 2] + Df * Y
                X[ixi:ixi + 2] = Phi * X[ixi:ixi + 2] + Gam * Y
            X[iz:iz + 2] = X[iz:iz + 2] + Tc * Y if k3 > 0 else 0.0 * Y
            X[iu:iu + 2] = k1 * a2 * Y + k2 * a2 * X[ivt:ivt + 2] + k3 * a2 * X[iz:iz + 2]
        now = A_cam @ X[ix:ix + 2]
        X[ir + 2:ir + 2 * L] = X[ir:ir + 2 * L - 2].copy()
        X[ir:ir + 2] = now
        X[ix:ix + 4] = Ad @ X[ix:ix + 4] + Bd @ X[iu:iu + 2]
    return X


def reference_radius(**kw) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(reference_monodromy(**kw)))))
