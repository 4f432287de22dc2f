"""The benchmark suite's structure in its tiny size (figures are checked to be positive and finite;
no timing assertions: speed is what ``vservo bench`` reports, not what a unit test can require)."""

from __future__ import annotations

import json
import math

import pytest

from experiments.benchmarks import suite


def _leaves(d, prefix=""):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _leaves(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    path = tmp_path_factory.mktemp("bench") / "bench.json"
    result = suite.main(json_path=path, size="tiny")
    return result, json.loads(path.read_text())


def test_json_holds_the_required_figures(tiny):
    _, data = tiny
    for key in ("square", "circle", "square_no_render", "square_fivebar"):
        rtf = data[key]["realtime_factor"]
        assert math.isfinite(rtf) and rtf > 0
    assert data["square_no_render"]["sets"] == ["camera.render=false"]
    assert {"cpu", "cores", "python", "numpy", "pymunk", "opencv", "OPENBLAS_CORETYPE"} <= set(data["machine"])
    pu = data["per_update"]
    assert set(pu["plant_us_per_ms"]) == {"five_bar", "three_rrr"}
    for k in ("ibvs_us", "ctc_us", "render_track_128_us", "render_128_us", "track_128_us"):
        assert k in pu
    assert {"render_us", "track_us", "capture_us"} <= set(pu["square_frame"])
    assert set(data["tracker"]) == {"128x128", "640x480"}
    acc = data["accuracy"]
    assert acc["settings"] == {"physics_dt_s": 1e-4, "iterations": 20, "error_bias": 0.0}
    assert set(data["targets"]) >= {"square.realtime_factor", "circle.realtime_factor"}


def test_figures_are_positive_and_finite(tiny):
    _, data = tiny
    skip = {"machine", "targets", "quick", "size", "accuracy.settings"}
    numbers = [(k, v) for k, v in _leaves(data) if k.split(".")[0] not in skip and k.rsplit(".", 1)[0] not in skip
               and isinstance(v, (int, float)) and not isinstance(v, bool)]
    assert len(numbers) > 30
    for k, v in numbers:
        assert math.isfinite(v) and v >= 0, k
        if not k.endswith("_gap_m"):      # a loop gap may be exactly 0 over a tiny swing
            assert v > 0, k


def test_table_names_every_figure(tiny, capsys):
    result, _ = tiny
    table = suite.format_table(result)
    for needle in ("square: real-time factor", "circle: real-time factor", "plant step three_rrr",
                   "IBVS-PID update", "CTC update", "track 640x480", "five-bar vs model", "AMD" if "AMD"
                   in result["machine"]["cpu"] else "cores"):
        assert needle in table


def test_a_failing_benchmark_run_is_reported():
    with pytest.raises(RuntimeError, match="failed"):
        suite.realtime("square", ("camera.fps=50", "controller.lost_timeout_s=0.001"), duration_s=0.05,
                       repeats=1)


def test_breakdown_lists_every_part():
    from experiments.benchmarks.breakdown import breakdown
    rows = breakdown("square", repeats=1)
    assert list(rows) == ["plant", "runner, zero torque", "+ camera, ground truth", "+ camera, rendered and tracked",
                          "ibvs_pid, ground-truth camera", "whole square"]
    assert all(math.isfinite(v) and v > 0 for v in rows.values())
    assert list(breakdown("circle", repeats=1)) == ["plant", "runner, zero torque", "whole circle"]
