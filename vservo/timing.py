"""The loop's periodic updates, declared as integer ticks of the physics period.

Every periodic update of the loop is declared here with its
period, and every period must be an integer multiple of ``physics_dt_s``:

=================  ==========================  ==============================
update             period                      what happens
=================  ==========================  ==============================
physics            ``physics_dt_s``            plant substep, torque held
control            ``control_dt_s``            encoders read, torque computed
camera capture     ``frame_period_s``          exposure ends, frame processed
frame arrival      capture + ``latency_s``     measurement reaches controller
blur samples       within ``exposure_s``       positions over the exposure
=================  ==========================  ==============================
"""

from __future__ import annotations

from dataclasses import dataclass

from vsbase.errors import ParameterError
from vsbase.params import check_int, check_multiple, check_nonnegative, check_positive

__all__ = ["Schedule"]


def _ticks(name: str, value_s: float, physics_dt_s: float, allow_zero: bool) -> int:
    if allow_zero:
        check_nonnegative(name, value_s)
        if value_s == 0.0:
            return 0
    else:
        check_positive(name, value_s)
    return check_multiple(name, value_s, physics_dt_s)


@dataclass(frozen=True)
class Schedule:
    """Integer tick counts of every periodic update, validated against ``physics_dt_s``.

    Parameters
    ----------
    physics_dt_s, control_dt_s, duration_s : float
        Physics substep, control period and run length [s].
    frame_period_s, exposure_s, latency_s : float or None
        Camera timing [s]; ``frame_period_s = None`` for a run without camera.
    blur_samples : int
        Positions sampled over the exposure (>= 1).
    """

    physics_dt_s: float
    control_dt_s: float
    duration_s: float
    frame_period_s: float | None = None
    exposure_s: float = 0.0
    latency_s: float = 0.0
    blur_samples: int = 1

    def __post_init__(self) -> None:
        h = check_positive("physics_dt_s", self.physics_dt_s)
        _ticks("control_dt_s", self.control_dt_s, h, allow_zero=False)
        _ticks("duration_s", self.duration_s, h, allow_zero=False)
        check_int("blur_samples", self.blur_samples, 1, 1000)
        if self.frame_period_s is not None:
            nf = _ticks("camera frame period (1/fps)", self.frame_period_s, h, allow_zero=False)
            ne = _ticks("exposure_s", self.exposure_s, h, allow_zero=True)
            _ticks("latency_s", self.latency_s, h, allow_zero=True)
            if ne > nf:
                raise ParameterError(
                    f"exposure_s = {self.exposure_s!r} s is not allowed: it must not exceed the "
                    f"frame period {self.frame_period_s!r} s")

    @property
    def n_control(self) -> int:
        """Control period in ticks."""
        return round(self.control_dt_s / self.physics_dt_s)

    @property
    def n_total(self) -> int:
        """Run length in ticks."""
        return round(self.duration_s / self.physics_dt_s)

    @property
    def n_frame(self) -> int | None:
        """Frame period in ticks (None without camera)."""
        return None if self.frame_period_s is None else round(self.frame_period_s / self.physics_dt_s)

    @property
    def n_exposure(self) -> int:
        return round(self.exposure_s / self.physics_dt_s)

    @property
    def n_latency(self) -> int:
        return round(self.latency_s / self.physics_dt_s)

    @property
    def n_control_updates(self) -> int:
        """Number of control updates in the run (ticks 0, n_control, ... <= n_total)."""
        return self.n_total // self.n_control + 1

    def sample_ticks(self, capture_tick: int) -> list[int]:
        """Ticks at which the positions of the frame captured at ``capture_tick`` are sampled.

        ``blur_samples`` ticks spread evenly over ``[capture − exposure, capture]``
        (clamped at 0, duplicates merged); one sample at the capture for zero exposure."""
        ne, k = self.n_exposure, self.blur_samples
        if ne == 0 or k == 1:
            return [capture_tick]
        start = capture_tick - ne
        ticks = sorted({max(0, start + round(j * ne / (k - 1))) for j in range(k)})
        return ticks
