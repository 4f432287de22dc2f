"""Encoder quantisation: a reading is a whole number of counts, ``round(q / r) · r``.

The one definition, used by the runner's encoders (:mod:`vservo.encoders`) and
by the plants' own encoder readouts (:mod:`robots.pymunk_common`).  Plain floats
inside (a robot has 2–3 joints, where numpy would cost more than the arithmetic).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["quantize", "quantize_floats"]


def quantize_floats(q, resolution) -> list[float]:
    """``round(q_i / r_i) · r_i`` per joint on plain floats (``r_i = 0``: ideal encoder) [rad] (or [m]).

    Round half to even (as ``numpy.round``); a reading of zero counts keeps the sign of ``q_i``
    (``-0.0`` for a small negative angle, as ``numpy.round(q/r)·r`` gives).
    """
    return [(round(v / r) * r or math.copysign(0.0, v) * r) if r > 0.0 else float(v)
            for v, r in zip(q, resolution)]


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
