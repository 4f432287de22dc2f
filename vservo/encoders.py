"""Encoder readout: quantisation and the velocity the controller sees.

One implementation on plain floats (a control tick has 2–3 joints, where numpy
would cost more than the arithmetic); :meth:`EncoderReader.read` accepts arrays
and sequences and returns arrays.  The quantisation rule itself lives in
:mod:`vsbase.actuators` (shared with the plants' encoder readouts) and is
re-exported here.
"""

from __future__ import annotations

import numpy as np

from vsbase.actuators import quantize, quantize_floats
from vsbase.errors import ParameterError
from vsbase.params import check_choice

__all__ = ["EncoderReader", "VELOCITY_MODES", "quantize", "quantize_floats"]

VELOCITY_MODES = ("difference", "true")   #: the encoder velocity estimates (:class:`EncoderReader`)


def _floats(x) -> list[float]:
    return x if type(x) is list else (x.tolist() if type(x) is np.ndarray else [float(v) for v in x])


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
        check_choice("encoder_velocity", velocity, VELOCITY_MODES)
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
