"""The joint hardware rules (vsbase.actuators) against numpy: clipping, the saturation test, quantisation."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from vsbase.actuators import clip_torques, quantize, saturates

torques = st.lists(st.floats(-10.0, 10.0, allow_nan=False), min_size=1, max_size=4)


@given(torques, st.floats(0.01, 5.0))
def test_clip_equals_numpy_clip_and_saturates_says_when_it_changes(tau, m):
    limits = [m] * len(tau)
    out = clip_torques(tau, limits)
    np.testing.assert_array_equal(out, np.clip(tau, -m, m))   # exact: clipping picks one of the values
    assert saturates(tau, limits) == (out != tau) == bool(np.any(np.abs(tau) > m))


@given(st.lists(st.floats(-7.0, 7.0, allow_nan=False), min_size=1, max_size=4), st.sampled_from([0.0, 1e-3, 0.0015]))
def test_quantize_equals_numpy_round(q, r):
    want = np.round(np.asarray(q) / r) * r if r > 0 else np.asarray(q)
    got = quantize(q, r)
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(np.signbit(got), np.signbit(want))   # zero counts keep the sign
