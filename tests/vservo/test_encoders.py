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
