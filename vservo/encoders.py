"""Encoder readout: quantisation and the velocity the controller sees.

One implementation on plain floats (a control tick has 2–3 joints, where numpy
would cost more than the arithmetic); :func:`quantize` and
:meth:`EncoderReader.read` accept arrays and sequences and return arrays.
"""

from __future__ import annotations

import math

import numpy as np

from vsbase.errors import ParameterError

__all__ = ["EncoderReader", "quantize", "quantize_floats"]


def quantize_floats(q, resolution) -> list[float]:
    """``round(q_i / r_i) · r_i`` per joint on plain floats (``r_i = 0``: ideal encoder) [rad] (or [m]).

    Round half to even (as ``numpy.round``); a reading of zero counts keeps the sign of ``q_i``
    (``-0.0`` for a small negative angle, as ``numpy.round(q/r)·r`` gives).
    """
    return [(round(v / r) * r or math.copysign(0.0, v) * r) if r > 0.0 else float(v)
            for v, r in zip(q, resolution)]


def _floats(x) -> list[float]:
    return x if type(x) is list else (x.tolist() if type(x) is np.ndarray else [float(v) for v in x])


def quantize(q, resolution) -> np.ndarray:
    """Round ``q`` to whole encoder counts, ``round(q / r) · r`` (``r = 0``: ideal encoder).

    Parameters
    ----------
    q : array_like, shape (n,)
        True joint positions [rad] (or [m]).
    resolution : array_like, shape (n,) or scalar
        One count [rad], 0 where the encoder is ideal.
    """
    q = np.asarray(q, dtype=float)
    r = np.broadcast_to(np.asarray(resolution, dtype=float), q.shape)
    return np.array(quantize_floats(q.ravel().tolist(), r.ravel().tolist())).reshape(q.shape)


class EncoderReader:
    """Quantised positions and a velocity estimate at the control rate.

    Parameters
    ----------
    resolution : array_like, shape (n,) or scalar
        One encoder count per joint [rad] (0: ideal).
    control_dt_s : float
        Control period ``T_c`` [s].
    velocity : {"difference", "true"}
        ``"difference"``: backward difference of quantised positions over the control
        period, ``q̇_k = (q_k − q_{k−1}) / T_c`` (what a real drive without a
        tachometer gets; on the first tick, with no previous reading, the true rate);
        ``"true"``: the plant's true joint rates (an ideal velocity sensor).
    """

    def __init__(self, resolution, control_dt_s: float, velocity: str = "difference"):
        if velocity not in ("difference", "true"):
            raise ParameterError(
                f"encoder_velocity = {velocity!r} is not allowed: expected 'difference' or 'true'")
        self.resolution = np.asarray(resolution, dtype=float)
        self.control_dt_s = control_dt_s
        self.velocity = velocity
        self._last: list | None = None
        self._res = self.resolution.reshape(-1).tolist()

    def reset(self) -> None:
        self._last = None

    def read(self, q_true, qd_true) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(q_meas, qd_meas)`` [rad, rad/s] for one control tick (arrays or sequences of floats in)."""
        ql = _floats(q_true)
        res = self._res
        if len(res) != len(ql):
            if len(res) != 1:
                raise ParameterError(f"{len(ql)} joint readings with {len(res)} encoder resolutions: "
                                     "expected one resolution per joint (or one for all)")
            res = res * len(ql)
        q = quantize_floats(ql, res)
        last = self._last
        if self.velocity == "true" or last is None:
            qd = np.array(qd_true, dtype=float)  # first tick: the initial rate is known
        else:
            if len(last) != len(q):
                raise ParameterError(f"{len(q)} joint readings after {len(last)}: reset() the encoders first")
            dt = self.control_dt_s
            qd = np.array([(a - b) / dt for a, b in zip(q, last)])
        self._last = q
        return np.array(q), qd
