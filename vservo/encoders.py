"""Encoder readout: quantisation and the velocity the controller sees."""

from __future__ import annotations

import math

import numpy as np


def quantize(q: np.ndarray, resolution: np.ndarray) -> np.ndarray:
    """Round ``q`` to whole encoder counts, ``round(q / r) · r`` (``r = 0``: ideal encoder).

    Parameters
    ----------
    q : ndarray
        True joint positions [rad] (or [m]).
    resolution : ndarray
        One count [rad], same shape; 0 where the encoder is ideal.
    """
    r = np.asarray(resolution, dtype=float)
    safe = np.where(r > 0.0, r, 1.0)
    return np.where(r > 0.0, np.round(q / safe) * safe, q)


class EncoderReader:
    """Quantised positions and a velocity estimate at the control rate.

    Velocity modes:

    ``"difference"``
        backward difference of quantised positions over the control period,
        ``(q_k − q_{k−1}) / T_c`` (what a real drive without a tachometer gets);
    ``"true"``
        the plant's true joint rates (an ideal velocity sensor).
    """

    def __init__(self, resolution: np.ndarray, control_dt_s: float, velocity: str = "difference"):
        if velocity not in ("difference", "true"):
            from vsbase.errors import ParameterError
            raise ParameterError(
                f"encoder_velocity = {velocity!r} is not allowed: expected 'difference' or 'true'")
        self.resolution = np.asarray(resolution, dtype=float)
        self.control_dt_s = control_dt_s
        self.velocity = velocity
        self._last: np.ndarray | None = None
        self._lastl: list | None = None
        self._res = self.resolution.reshape(-1).tolist() if self.resolution.ndim <= 1 else []

    def reset(self) -> None:
        self._last = None
        self._lastl = None

    def read(self, q_true, qd_true) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(q_meas, qd_meas)`` for one control tick (arrays or sequences of floats in).

        The same arithmetic as :func:`quantize` and the array difference, on plain
        floats (a control tick has 2–3 joints: numpy would cost more than the math).
        """
        ql = q_true if type(q_true) is list else (q_true.tolist() if type(q_true) is np.ndarray else list(q_true))
        res = self._res
        if len(ql) != len(res) or (self.velocity == "difference" and self._lastl is not None
                                   and len(ql) != len(self._lastl)):
            return self._read_array(np.asarray(q_true, dtype=float), qd_true)
        # np.round(v / r) * r on floats: k·r (round half to even), or a zero with the sign of v when k = 0
        q = [(round(v / r) * r or math.copysign(0.0, v) * r) if r > 0.0 else float(v) for v, r in zip(ql, res)]
        if self.velocity == "true" or self._lastl is None:
            qd = np.array(qd_true, dtype=float)  # first tick: the initial rate is known
        else:
            dt = self.control_dt_s
            qd = np.array([(a - b) / dt for a, b in zip(q, self._lastl)])
        self._lastl = q
        self._last = qa = np.array(q)
        return qa, qd

    def _read_array(self, q_true: np.ndarray, qd_true) -> tuple[np.ndarray, np.ndarray]:
        q = quantize(q_true, self.resolution)
        if self.velocity == "true" or self._last is None:
            qd = np.array(qd_true, dtype=float)
        else:
            qd = (q - self._last) / self.control_dt_s
        self._last = q
        self._lastl = q.tolist() if q.ndim == 1 else None
        return q, qd
