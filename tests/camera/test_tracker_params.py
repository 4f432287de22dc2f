"""TrackerParams validation (issue 18): every refused value names its field, every boundary value is accepted.

A table of (field, accepted values, refused values); a refusal must be a ParameterError whose message starts
with ``"<field> = "`` (what ``experiments.config.config_keys`` re-words into the dotted key) and, for the
integer and interval checks, states the interval, so that a shifted bound is caught even where a value
outside both the old and the new bound is refused.
"""

from __future__ import annotations

import math
import re

import pytest

from camera import Tracker, TrackerParams
from vsbase.errors import ParameterError

#: field: (accepted values (the boundaries among them), [(refused value, text the message must contain)])
TABLE = {
    "polarity": (["bright", "dark"], [("grey", "expected one of 'bright', 'dark'"), ("Bright", "")]),
    "threshold_mode": (["local", "fixed", "otsu"],
                       [("adaptive", "expected one of 'local', 'fixed', 'otsu'"), ("Otsu", "")]),
    "threshold": ([0, 254], [(-1, "[0, 254]"), (255, "[0, 254]"), (128.0, "integer"), (True, "integer")]),
    "otsu_min": ([0, 254], [(-1, "[0, 254]"), (255, "[0, 254]"), (64.0, "integer")]),
    "local_offset": ([1, 254], [(0, "[1, 254]"), (255, "[1, 254]"), (56.0, "integer")]),
    "background_px": ([0, 1, 3, 1001],
                      [(-1, "[0, 1001]"), (1003, "[0, 1001]"), (17.0, "integer"),
                       (2, "background_px = 2 is not allowed: expected 0 (automatic) or an odd number of pixels"),
                       (4, "or an odd number"), (1000, "or an odd number")]),
    "min_area_px": ([1e-9, 16.0], [(0.0, "> 0"), (-1.0, "> 0"), (math.nan, "finite"), ("16", "finite")]),
    "max_area_px": ([16.0, 1e9], [(0.0, "> 0"), (math.inf, "finite"),
                                  (15.0, "max_area_px = 15.0 is not allowed: expected >= min_area_px = 16.0")]),
    "speck_area_px": ([0, 1000], [(-1, "[0, 1000]"), (1001, "[0, 1000]"), (2.0, "integer")]),
    "roi_half_px": ([0, 1 << 14], [(-1, "[0, 16384]"), ((1 << 14) + 1, "[0, 16384]"), (16.0, "integer")]),
    "gate_px": ([1e-9, 1e6], [(0.0, "> 0"), (-12.0, "> 0"), (math.inf, "finite")]),
    "coast_frames": ([0, 10000], [(-1, "[0, 10000]"), (10001, "[0, 10000]"), (5.0, "integer")]),
    "marker_radius_px": ([None, 0.5, 1000.0], [(0.49, "[0.5, 1000]"), (1000.5, "[0.5, 1000]"), (math.nan, "finite")]),
    "init_px": ([None, (0.0, 0.0), [-5.0, 1e6]],
                [((1.0,), "init_px = (1.0,) is not allowed: expected [u, v] [px]"),
                 ((1.0, 2.0, 3.0), "expected [u, v] [px]"),
                 ((math.nan, 1.0), "init_px[0] = "), ((1.0, math.inf), "init_px[1] = ")]),
    "max_compactness": ([1.0, 10.0], [(0.99, "[1, 10]"), (10.01, "[1, 10]")]),
    "area_ratio": ([1.0 + 1e-9, 100.0], [(1.0, "(1, 100]"), (100.5, "(1, 100]"), (0.5, "(1, 100]")]),
    "weighting": (["grey", "binary"], [("gray", "expected one of 'grey', 'binary'")]),
    "weight_floor": ([None, 0.0, 300.0], [(-0.5, ">= 0"), (math.nan, "finite")]),
    "pad_px": ([0, 64], [(-1, "[0, 64]"), (65, "[0, 64]"), (2.0, "integer")]),
    "reject_border": ([True, False], [("yes", "expected one of True, False"), (None, "")]),
    "median_px": ([0, 3, 5], [(1, "expected one of 0, 3, 5"), (7, ""), (True, "")]),
    "backend": (["compiled", "opencv"], [("numba", "expected one of 'compiled', 'opencv'"), ("OpenCV", "")]),
}


def test_the_table_covers_every_field():
    import dataclasses
    assert set(TABLE) == {f.name for f in dataclasses.fields(TrackerParams)}


@pytest.mark.parametrize("field", sorted(TABLE))
def test_each_boundary_value_is_accepted(field):
    for value in TABLE[field][0]:
        kw = {field: value}
        if field == "min_area_px":
            kw["max_area_px"] = 16.0                     # min == max is allowed
        p = TrackerParams(**kw)
        assert getattr(p, field) == value
        Tracker(p)                                       # and a tracker is built from it


@pytest.mark.parametrize("field", sorted(TABLE))
def test_each_refused_value_names_the_field(field):
    for value, text in TABLE[field][1]:
        with pytest.raises(ParameterError) as err:
            TrackerParams(**{field: value})
        msg = str(err.value)
        assert re.match(rf"{field}(\[[01]\])? = .* is not allowed: expected ", msg), msg
        assert text in msg, (value, msg)


def test_a_tracker_wants_tracker_params():
    with pytest.raises(ParameterError, match=r"^params = \{'polarity': 'dark'\} is not allowed: expected a "
                                             r"TrackerParams$"):
        Tracker({"polarity": "dark"})
    assert Tracker(None).params == TrackerParams()
