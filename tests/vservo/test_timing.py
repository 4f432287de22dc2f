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


# --- gaps found by mutation testing (docs/development.md, "Mutation testing") ---

@pytest.mark.parametrize("kw,key", [
    ({"physics_dt_s": 0.0}, "physics_dt_s"),
    ({"control_dt_s": 0.0}, "control_dt_s"),            # zero is not a period
    ({"control_dt_s": 1.5e-4}, "control_dt_s"),          # not a whole number of physics ticks
    ({"duration_s": 0.0}, "duration_s"),
    ({"duration_s": 1.00005}, "duration_s"),
    ({"frame_period_s": 0.0}, "camera frame period (1/fps)"),
    ({"frame_period_s": 2.05e-3}, "camera frame period (1/fps)"),
    ({"exposure_s": -1e-4}, "exposure_s"),
    ({"exposure_s": 1.5e-4}, "exposure_s"),
    ({"latency_s": -1e-4}, "latency_s"),
    ({"latency_s": 2.5e-4}, "latency_s"),
    ({"blur_samples": 0}, "blur_samples"),
    ({"blur_samples": 1001}, "blur_samples"),
    ({"blur_samples": True}, "blur_samples"),
])
def test_each_bad_value_is_refused_under_its_own_name(kw, key):
    args = {"physics_dt_s": H, "control_dt_s": 1e-3, "duration_s": 1.0, "frame_period_s": 2e-3,
            "exposure_s": 1e-3, "latency_s": 1e-3, "blur_samples": 3, **kw}
    with pytest.raises(ParameterError) as info:
        Schedule(**args)
    assert info.value.key == key and str(info.value).startswith(f"{key} = ")


def test_limits_that_are_allowed():
    s = Schedule(H, H, H, H, 0.0, 0.0, 1000)          # one tick each, no exposure or latency, 1000 samples
    assert (s.n_control, s.n_total, s.n_frame, s.n_exposure, s.n_latency) == (1, 1, 1, 0, 0)
    assert s.sample_ticks(7) == [7]
    assert Schedule(H, 1e-3, 1.0, 2e-3, 2e-3, 5e-3, 1).n_latency == 50
    # without camera the camera timing is not checked (there is no frame period to hold it against)
    assert Schedule(H, 1e-3, 1.0, None, 5.0, -1.0).n_frame is None


def test_exposure_longer_than_the_frame_period_message_in_full():
    with pytest.raises(ParameterError) as info:
        _sched(2.1e-3, 3)
    assert str(info.value) == ("exposure_s = 0.0021 s is not allowed: it must not exceed the frame period "
                               "0.002 s")


@pytest.mark.parametrize("blur,expected", [(2, [99, 100]), (3, [99, 100]), (4, [99, 100])])
def test_a_one_tick_exposure_samples_both_ends(blur, expected):
    # the shortest exposure, one physics tick: the blur samples are the tick before the capture and the capture
    s = _sched(H, blur)
    assert s.n_exposure == 1
    assert s.sample_ticks(100) == expected
