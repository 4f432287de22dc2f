"""The loop's schedule: blur sample ticks (1, 2, 3 samples), exposure up to the frame period."""

import pytest

from vsbase.errors import ParameterError
from vservo.timing import Schedule

H = 1e-4   # physics substep [s]


def _sched(exposure_s, blur, frame_period_s=2e-3):
    return Schedule(H, 1e-3, 1.0, frame_period_s, exposure_s, 0.0, blur)


@pytest.mark.parametrize("blur,expected", [
    (1, [100]),                 # one sample: at the capture (no division by blur − 1 = 0)
    (2, [90, 100]),             # the two ends of the exposure
    (3, [90, 95, 100]),         # ends and middle
    (5, [90, 92, 95, 98, 100]),  # j·10/4 = 0, 2.5→2, 5, 7.5→8, 10 (round half to even)
])
def test_blur_sample_ticks_over_a_1_ms_exposure(blur, expected):
    s = _sched(1e-3, blur)
    assert s.n_exposure == 10
    assert s.sample_ticks(100) == expected


@pytest.mark.parametrize("blur", [1, 2, 3])
def test_exposure_equal_to_the_frame_period_is_allowed(blur):
    s = _sched(2e-3, blur)
    assert s.n_exposure == s.n_frame == 20
    ticks = s.sample_ticks(200)
    assert ticks[-1] == 200 and (blur == 1 or ticks[0] == 180) and len(ticks) == blur
    # the samples of consecutive frames meet at one tick at most (the exposure fills the period)
    assert max(s.sample_ticks(180)) <= min(ticks)


def test_exposure_longer_than_the_frame_period_is_refused():
    with pytest.raises(ParameterError, match="exposure_s"):
        _sched(2.1e-3, 3)


def test_zero_exposure_samples_once_and_early_frames_are_clamped():
    assert _sched(0.0, 3).sample_ticks(50) == [50]
    assert _sched(1e-3, 3).sample_ticks(2) == [0, 2]      # 2−10 and 2−5 clamp to tick 0 (merged)
    assert _sched(3e-4, 3).sample_ticks(10) == [7, 9, 10]  # j·3/2 = 0, 1.5→2, 3
