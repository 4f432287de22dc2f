"""Encoder readout: quantisation against numpy.round and the difference quotient (q_k − q_{k−1})/T_c."""

import numpy as np
import pytest

from vsbase.errors import ParameterError
from vservo.encoders import EncoderReader, quantize

RES = np.array([2 * np.pi / 4096, 2 * np.pi / 14745.6, 0.0])   # rad per count; the last joint ideal


def _ref_quantize(q, r):
    """numpy's round(q/r)·r, where r > 0 (the independent reference)."""
    safe = np.where(r > 0.0, r, 1.0)
    return np.where(r > 0.0, np.round(q / safe) * safe, q)


def test_quantize_matches_numpy_round():
    rng = np.random.default_rng(0)
    for _ in range(200):
        q = rng.normal(scale=2.0, size=3)
        np.testing.assert_array_equal(quantize(q, RES), _ref_quantize(q, RES))
    # half counts round to even, small negatives keep their sign
    r = np.array([0.5, 0.5, 0.5])
    np.testing.assert_array_equal(quantize([0.25, 0.75, -0.1], r), [0.0, 1.0, -0.0])
    assert np.signbit(quantize([-0.1], [0.5])[0])


@pytest.mark.parametrize("Tc", [1e-3, 2.5e-4])
def test_difference_mode_is_the_backward_quotient_of_quantised_positions(Tc):
    enc = EncoderReader(RES, Tc, "difference")
    rng = np.random.default_rng(1)
    qs = np.cumsum(rng.normal(scale=1e-3, size=(50, 3)), axis=0)
    true_rates = rng.normal(size=(50, 3))
    prev = None
    for q, w in zip(qs, true_rates):
        qm, qd = enc.read(q, w)
        np.testing.assert_array_equal(qm, _ref_quantize(q, RES))
        if prev is None:
            np.testing.assert_array_equal(qd, w)     # first tick: the true rate (no previous reading)
        else:
            np.testing.assert_allclose(qd, (qm - prev) / Tc, rtol=1e-15, atol=0.0)
            assert not np.allclose(qd, w)             # never the true rate
        prev = qm
    enc.reset()
    np.testing.assert_array_equal(enc.read(qs[0], true_rates[0])[1], true_rates[0])


def test_true_mode_and_inputs_of_any_sequence_type():
    enc = EncoderReader(RES, 1e-3, "true")
    for q in ([0.1, 0.2, 0.3], (0.1, 0.2, 0.3), np.array([0.1, 0.2, 0.3])):
        qm, qd = enc.read(q, [1.0, 2.0, 3.0])
        np.testing.assert_array_equal(qm, _ref_quantize(np.array([0.1, 0.2, 0.3]), RES))
        np.testing.assert_array_equal(qd, [1.0, 2.0, 3.0])
    scalar = EncoderReader(0.01, 1e-3)   # one resolution for all joints
    np.testing.assert_allclose(scalar.read([0.123, -0.456], [0, 0])[0], [0.12, -0.46], rtol=1e-12)


def test_bad_mode_and_mismatched_lengths():
    with pytest.raises(ParameterError, match="encoder_velocity"):
        EncoderReader(RES, 1e-3, "tacho")
    with pytest.raises(ParameterError, match="resolutions"):
        EncoderReader(RES, 1e-3).read([0.0, 0.0], [0.0, 0.0])


# --- gaps found by mutation testing (docs/development.md, "Mutation testing") ---

def test_bad_mode_names_the_setting_and_messages_in_full():
    with pytest.raises(ParameterError) as info:
        EncoderReader(RES, 1e-3, "tacho")
    assert info.value.key == "encoder_velocity" and str(info.value).startswith("encoder_velocity = 'tacho'")
    with pytest.raises(ParameterError) as info:
        EncoderReader(RES, 1e-3).read([0.0, 0.0], [0.0, 0.0])
    assert str(info.value) == ("2 joint readings with 3 encoder resolutions: expected one resolution per joint "
                               "(or one for all)")
    enc = EncoderReader(0.01, 1e-3)
    enc.read([0.0, 0.0], [0.0, 0.0])
    with pytest.raises(ParameterError) as info:
        enc.read([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    assert str(info.value) == "3 joint readings after 2: reset() the encoders first"
    enc.reset()                                   # after a reset any number of joints
    assert enc.read([0.0, 0.0, 0.0], [1, 2, 3])[1].tolist() == [1.0, 2.0, 3.0]


def test_readings_are_float_arrays_for_integer_inputs():
    # integer true rates and positions come back as float64 (the true rate on the first tick, and in "true" mode)
    for mode in ("difference", "true"):
        enc = EncoderReader([0.5, 0.0], 1e-3, mode)
        for q, w in (([1, 2], [3, -4]), ([2, 2], [0, 0])):
            qm, qd = enc.read(q, w)
            assert qm.dtype == np.float64 and qd.dtype == np.float64
        assert qd.tolist() == ([0.0, 0.0] if mode == "true" else [1000.0, 0.0])
    # a resolution of any shape with one value per joint (a column, a list) and a scalar for all joints
    for res in ([[0.5], [0.25]], (0.5, 0.25), np.array([0.5, 0.25])):
        assert EncoderReader(res, 1e-3).read([0.6, 0.6], [0, 0])[0].tolist() == [0.5, 0.5]
    assert EncoderReader(np.float64(0.5), 1e-3).read([0.6, 1.3, -0.8], [0, 0, 0])[0].tolist() == [0.5, 1.5, -1.0]


def test_difference_mode_uses_the_control_period_not_the_true_rate():
    enc = EncoderReader(0.0, 2e-3)
    enc.read([0.0, 1.0], [9.0, 9.0])
    qd = enc.read([0.01, 0.99], [9.0, 9.0])[1]
    np.testing.assert_allclose(qd, [5.0, -5.0], rtol=1e-12)   # (q_k − q_{k−1}) / T_c, T_c = 2 ms
    assert enc.velocity == "difference" and enc.control_dt_s == 2e-3


def test_integer_resolutions_and_exact_number_sequences_read_as_floats():
    # an integer resolution is taken as float (an int count times an int resolution would give int positions)
    enc = EncoderReader([1, 0], 1e-3)
    assert enc.resolution.dtype == np.float64
    qm = enc.read([0.6, 0.6], [0.0, 0.0])[0]
    assert qm.dtype == np.float64 and qm.tolist() == [1.0, 0.6]
    # a sequence that is neither a list nor an array is converted element by element with float()
    from decimal import Decimal
    from fractions import Fraction
    for seq in ((Decimal("0.6"), Decimal("0.6")), (Fraction(3, 5), Fraction(3, 5))):
        assert EncoderReader([0.5, 0.0], 1e-3).read(seq, (0, 0))[0].tolist() == [0.5, 0.6]
