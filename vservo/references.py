"""Reference generators: image-space ``X_i*(t)`` [px] for IBVS and a Cartesian circle for CTC.

Image references share a small interface: ``reset()``, ``xy(t_s) → (u, v)``
(plain floats, the controller's hot path) and ``__call__(t_s) → ndarray (2,)``.
The stateful ones (with the ``D(s) = 20/(s+20)`` prefilter of seed 001, eq. 34)
are stepped on the control grid ``t_k = k·dt``: calling them at ``t`` advances
the exactly discretised prefilter (:class:`vservo.filters.FirstOrderLag`) to
tick ``round(t/dt)``; the raw signal is sampled at each tick and held (ZOH).
Going back in time requires :meth:`reset`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vsbase.errors import ParameterError
from vsbase.params import check_choice, check_finite, check_nonnegative, check_positive
from vservo.filters import FirstOrderLag

__all__ = [
    "SquareWaveParams", "StepParams", "ImageCircleParams", "CartesianCircleParams", "SquareWaveReference",
    "StepReference", "ConstantReference", "ImageCircleReference", "CartesianCircle"
]

_TWO_PI = 2.0 * math.pi


def _check_pair(name: str, value, check=check_finite) -> None:
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise ParameterError(f"{name} = {value!r} is not allowed: expected 2 numbers")
    for i, v in enumerate(value):
        check(f"{name}[{i}]", v)


# ----------------------------------------------------------------------------- parameters


@dataclass(frozen=True)
class SquareWaveParams:
    """Square waves on both image axes, smoothed by ``D(s) = ω/(s+ω)``.

    ``raw_j(t) = center_j + amplitude_j · (+1 if frac(f_j t + φ_j/2π) < ½ else −1)``

    Parameters
    ----------
    center_px : (float, float)
        Mean image position [px].
    amplitude_px : (float, float)
        Amplitude per axis [px] (≥ 0); seed 001: 16 px.
    frequency_hz : (float, float)
        Frequency per axis [Hz] (> 0); seed 001: 0.2 Hz.
    phase_rad : (float, float)
        Phase per axis [rad].
    prefilter_rad_s : float
        ω [rad/s] of the prefilter (seed 001: 20); 0 disables it.
    start_at_center : bool
        Start the prefilter at ``center_px`` (the robot's usual start), so the
        first half-wave is smoothed too; otherwise at the first raw value.
    """

    center_px: tuple[float, float] = (64.0, 64.0)
    amplitude_px: tuple[float, float] = (16.0, 16.0)
    frequency_hz: tuple[float, float] = (0.2, 0.2)
    phase_rad: tuple[float, float] = (0.0, 0.0)
    prefilter_rad_s: float = 20.0
    start_at_center: bool = True

    def __post_init__(self) -> None:
        _check_pair("center_px", self.center_px)
        _check_pair("amplitude_px", self.amplitude_px, check_nonnegative)
        _check_pair("frequency_hz", self.frequency_hz, check_positive)
        _check_pair("phase_rad", self.phase_rad)
        check_nonnegative("prefilter_rad_s", self.prefilter_rad_s)

    def raw_px(self, t_s) -> np.ndarray:
        """The unfiltered reference ``raw(t)`` [px] at the times ``t_s`` (T,) → (T, 2).

        The arithmetic of :class:`SquareWaveReference` (``frac`` gets 1e-9 so that a
        switch instant computed with rounding error falls after the switch), vectorised.
        """
        t = np.asarray(t_s, dtype=float).reshape(-1, 1)
        frac = np.mod(np.asarray(self.frequency_hz) * t + np.asarray(self.phase_rad) / _TWO_PI + 1e-9, 1.0)
        return np.asarray(self.center_px) + np.asarray(self.amplitude_px) * np.where(frac < 0.5, 1.0, -1.0)


@dataclass(frozen=True)
class StepParams:
    """A step from ``initial_px`` to ``final_px`` at ``t_step_s``, optionally through ``D(s)``."""

    initial_px: tuple[float, float] = (64.0, 64.0)
    final_px: tuple[float, float] = (80.0, 80.0)
    t_step_s: float = 0.0
    prefilter_rad_s: float = 0.0

    def __post_init__(self) -> None:
        _check_pair("initial_px", self.initial_px)
        _check_pair("final_px", self.final_px)
        check_nonnegative("t_step_s", self.t_step_s)
        check_nonnegative("prefilter_rad_s", self.prefilter_rad_s)


@dataclass(frozen=True)
class ImageCircleParams:
    """``X*(t) = center + radius·(cos(ωt+φ), dir·sin(ωt+φ))``, ``ω = 2π/period``."""

    center_px: tuple[float, float] = (64.0, 64.0)
    radius_px: float = 16.0
    period_s: float = 5.0
    phase_rad: float = 0.0
    direction: int = 1

    def __post_init__(self) -> None:
        _check_pair("center_px", self.center_px)
        check_nonnegative("radius_px", self.radius_px)
        check_positive("period_s", self.period_s)
        check_finite("phase_rad", self.phase_rad)
        check_choice("direction", self.direction, (1, -1))


@dataclass(frozen=True)
class CartesianCircleParams:
    """Seed 000's circle: diameter 100 mm centred at (77.5, 350) mm, period configurable.

    ``p(t) = c + r (cos φ(t), dir·sin φ(t))``, ``φ(t) = ωt + φ₀``, ``ω = 2π/period`` [m].
    """

    center_m: tuple[float, float] = (0.0775, 0.350)
    diameter_m: float = 0.100
    period_s: float = 4.0
    phase_rad: float = 0.0
    direction: int = 1

    def __post_init__(self) -> None:
        _check_pair("center_m", self.center_m)
        check_positive("diameter_m", self.diameter_m)
        check_positive("period_s", self.period_s)
        check_finite("phase_rad", self.phase_rad)
        check_choice("direction", self.direction, (1, -1))


# ----------------------------------------------------------------------------- generators


class _Stepped:
    """Raw signal held on the control grid and passed through an exact ZOH first-order lag."""

    def __init__(self, dt_s: float, omega: float, start: tuple[float, float] | None):
        self.dt_s = check_positive("dt_s", dt_s)
        self._lag = FirstOrderLag(omega, self.dt_s) if omega > 0 else None
        self._start = start
        self.reset()

    def _raw(self, t_s: float) -> tuple[float, float]:  # pragma: no cover - abstract
        raise NotImplementedError

    def reset(self) -> None:
        """Back to t = 0."""
        self._k = -1
        self._y = (0.0, 0.0)
        if self._lag is not None:
            self._lag.reset(self._start)   # None: at rest at the first raw value

    def xy(self, t_s: float) -> tuple[float, float]:
        """The reference at the control tick nearest ``t_s`` [px]."""
        k = int(round(t_s / self.dt_s))
        if k < self._k:
            raise ParameterError(f"t_s = {t_s!r} is before the last call: reset() the reference first")
        lag = self._lag
        if lag is None:
            self._k = k
            self._y = self._raw(k * self.dt_s)
            return self._y
        while self._k < k:
            self._k += 1
            y = lag.step(self._raw(self._k * self.dt_s))
            self._y = (y[0], y[1])
        return self._y

    def __call__(self, t_s: float) -> np.ndarray:
        return np.array(self.xy(t_s))


class SquareWaveReference(_Stepped):
    """Seed 001's square waves through ``D(s) = 20/(s+20)``, exactly discretised at ``dt_s``.

    Parameters
    ----------
    params : SquareWaveParams
    dt_s : float
        Control period [s].
    """

    def __init__(self, params: SquareWaveParams, dt_s: float):
        self.params = params
        start = tuple(map(float, params.center_px)) if params.start_at_center else None
        super().__init__(dt_s, params.prefilter_rad_s, start)
        # per axis: (f, φ/2π, centre, amplitude) as floats
        self._axes = tuple((float(params.frequency_hz[j]), params.phase_rad[j] / _TWO_PI,
                            float(params.center_px[j]), float(params.amplitude_px[j])) for j in range(2))

    def _raw(self, t_s: float) -> tuple[float, float]:
        """``SquareWaveParams.raw_px`` at one time, on floats (the same operations)."""
        (f0, q0, c0, a0), (f1, q1, c1, a1) = self._axes
        return (c0 + a0 * (1.0 if (f0 * t_s + q0 + 1e-9) % 1.0 < 0.5 else -1.0),
                c1 + a1 * (1.0 if (f1 * t_s + q1 + 1e-9) % 1.0 < 0.5 else -1.0))


class StepReference(_Stepped):
    """A step in image space, optionally smoothed by ``ω/(s+ω)``."""

    def __init__(self, params: StepParams, dt_s: float):
        self.params = params
        super().__init__(dt_s, params.prefilter_rad_s, tuple(map(float, params.initial_px)))

    def _raw(self, t_s: float) -> tuple[float, float]:
        p = self.params
        v = p.final_px if t_s >= p.t_step_s - 1e-12 else p.initial_px
        return float(v[0]), float(v[1])


class ConstantReference:
    """A fixed image target [px]."""

    def __init__(self, target_px):
        _check_pair("target_px", tuple(target_px))
        self._xy = (float(target_px[0]), float(target_px[1]))

    def reset(self) -> None:
        pass

    def xy(self, t_s: float) -> tuple[float, float]:
        return self._xy

    def __call__(self, t_s: float) -> np.ndarray:
        return np.array(self._xy)


class ImageCircleReference:
    """A circle in image space (analytic, stateless)."""

    def __init__(self, params: ImageCircleParams):
        self.params = params
        self._w = _TWO_PI / params.period_s

    def reset(self) -> None:
        pass

    def xy(self, t_s: float) -> tuple[float, float]:
        p = self.params
        ph = self._w * t_s + p.phase_rad
        return (p.center_px[0] + p.radius_px * math.cos(ph),
                p.center_px[1] + p.direction * p.radius_px * math.sin(ph))

    def __call__(self, t_s: float) -> np.ndarray:
        return np.array(self.xy(t_s))


class CartesianCircle:
    """Cartesian circle with analytic ``p`` [m], ``ṗ`` [m/s], ``p̈`` [m/s²] (for CTC)."""

    def __init__(self, params: CartesianCircleParams = CartesianCircleParams()):
        self.params = params
        self.omega = _TWO_PI / params.period_s
        self.radius_m = 0.5 * params.diameter_m

    def reset(self) -> None:
        pass

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(p, ṗ, p̈)`` at ``t_s``."""
        p = self.params
        w, r, d = self.omega, self.radius_m, p.direction
        ph = w * t_s + p.phase_rad
        c, s = math.cos(ph), math.sin(ph)
        pos = np.array([p.center_m[0] + r * c, p.center_m[1] + d * r * s])
        vel = np.array([-r * w * s, d * r * w * c])
        acc = np.array([-r * w * w * c, -d * r * w * w * s])
        return pos, vel, acc

    def __call__(self, t_s: float) -> np.ndarray:
        return self.sample(t_s)[0]
