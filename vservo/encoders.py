"""Encoder readout: quantisation and the velocity the controller sees."""

from __future__ import annotations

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

    def reset(self) -> None:
        self._last = None

    def read(self, q_true: np.ndarray, qd_true: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(q_meas, qd_meas)`` for one control tick."""
        q = quantize(q_true, self.resolution)
        if self.velocity == "true":
            qd = np.array(qd_true, dtype=float)
        elif self._last is None:
            qd = np.array(qd_true, dtype=float)  # first tick: the initial rate is known
        else:
            qd = (q - self._last) / self.control_dt_s
        self._last = q
        return q, qd
