"""The papers' planar camera model, shared by ``camera`` (which derives it) and ``vservo`` (which uses it).

.. math::  X_i = h\\,R(\\theta)\\,F\\,(X - O) + C_i

with ``h > 0`` [px/m], ``R(θ)`` the rotation by θ about the optical axis, ``F``
the image handedness (identity, or ``diag(1, -1)`` for the mirror image that a
camera looking down at the robot plane gives with v pointing down), ``O`` [m] a
point of the plane and ``C_i`` [px] its image (docs/theory.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from vsbase.errors import ParameterError
from vsbase.params import check_choice, check_finite, check_positive

__all__ = ["rot2", "handedness_matrix", "PlanarCamera"]


def rot2(theta_rad: float) -> np.ndarray:
    """2×2 rotation matrix ``R(θ)``."""
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    return np.array([[c, -s], [s, c]])


def handedness_matrix(handedness: int) -> np.ndarray:
    """``F``: identity for +1, ``diag(1, -1)`` (mirror) for -1."""
    return np.diag([1.0, float(handedness)])


@dataclass(frozen=True)
class PlanarCamera:
    """Planar camera parameters ``(h, θ, F, O, C_i)``.

    Parameters
    ----------
    h_px_per_m : float
        Scale ``h`` [px/m], > 0.
    theta_rad : float
        Rotation ``θ`` about the optical axis [rad].
    handedness : int
        +1 (``F = I``) or -1 (``F = diag(1, -1)``, mirror image).
    O_W_m : tuple of 2 floats
        The plane point ``O`` [m] in the world frame.
    c_px : tuple of 2 floats
        Its image ``C_i`` [px].
    """

    h_px_per_m: float
    theta_rad: float = 0.0
    handedness: int = -1
    O_W_m: tuple[float, float] = (0.0, 0.0)
    c_px: tuple[float, float] = (0.0, 0.0)
    _A: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        check_positive("h_px_per_m", self.h_px_per_m)
        check_finite("theta_rad", self.theta_rad)
        check_choice("handedness", self.handedness, (1, -1))
        for name in ("O_W_m", "c_px"):
            value = getattr(self, name)
            if len(value) != 2:
                raise ParameterError(f"{name} = {value!r} is not allowed: expected 2 numbers")
            for i, v in enumerate(value):
                check_finite(f"{name}[{i}]", v)
        object.__setattr__(self, "_A", self.h_px_per_m * self.R_hat)

    @property
    def R_hat(self) -> np.ndarray:
        """The orientation ``R(θ)·F`` (2×2, orthogonal)."""
        return rot2(self.theta_rad) @ handedness_matrix(self.handedness)

    def to_image(self, p_W: np.ndarray) -> np.ndarray:
        """Image points [px] of plane points ``p_W`` [m], shape (2,) or (N, 2)."""
        p = np.asarray(p_W, dtype=float)
        return (p - np.asarray(self.O_W_m)) @ self._A.T + np.asarray(self.c_px)

    def to_world(self, X_px: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`to_image`: plane points [m] of image points [px]."""
        X = np.asarray(X_px, dtype=float)
        return (X - np.asarray(self.c_px)) @ np.linalg.inv(self._A).T + np.asarray(self.O_W_m)
