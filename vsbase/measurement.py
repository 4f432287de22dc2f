"""The record of one processed camera frame, shared by ``camera`` and ``vservo``."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Measurement"]


@dataclass(frozen=True)
class Measurement:
    """One processed camera frame.

    Attributes
    ----------
    t_capture_s : float
        End of the exposure [s].  The runner delivers the measurement to the
        controller at ``t_capture_s + latency_s``.
    uv_px : ndarray, shape (2,)
        Feature (marker centroid) [px], OpenCV convention; NaN when invalid.
    valid : bool
        False when the tracker found no plausible marker: never filled in.
    reason : str
        Why the frame is invalid ("" when valid).
    frame : ndarray or None
        The image the sensor rendered (uint8), when it renders one.
    """

    t_capture_s: float
    uv_px: np.ndarray
    valid: bool
    reason: str = ""
    frame: np.ndarray | None = None
