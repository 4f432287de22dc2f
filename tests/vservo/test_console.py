"""What the console prints for missing metrics: "never" only where something was measured and never reached."""

import math

from vservo.console import NOT_MEASURED_NOTE, quantity, summary_lines, table


def _summary(measured: int, rise=None, settle=None) -> dict:
    return {"status": "ok", "rise_time_s": rise, "overshoot_pct": None, "settling_time_s": settle,
            "measured_segments": measured, "headline": ["rise_time_s", "overshoot_pct", "settling_time_s"]}


def test_a_time_not_measured_is_not_never():
    s = _summary(0)
    lines = summary_lines(s)
    text = "\n".join(lines)
    assert "never" not in text
    assert any(line.split() == ["rise", "time", "–"] for line in lines)
    assert any(line.split() == ["settling", "time", "–"] for line in lines)
    assert lines[-1].strip() == NOT_MEASURED_NOTE


def test_a_measured_segment_that_never_settled_is_never():
    s = _summary(6, rise=0.095, settle=math.nan)
    lines = summary_lines(s)
    assert quantity("settling_time_s", None, s) == ("settling time", "never")
    assert any(line.split() == ["settling", "time", "never"] for line in lines)
    assert NOT_MEASURED_NOTE not in "\n".join(lines)


def test_without_context_a_missing_time_is_never():
    assert quantity("settling_time_s", None) == ("settling time", "never")


def test_sweep_table_tells_not_measured_from_never():
    rows = [{"point": 0, "exit_code": 0, "state": "finished", "rise_time_s": None, "settling_time_s": None,
             "measured_segments": 0},
            {"point": 1, "exit_code": 0, "state": "finished", "rise_time_s": 0.1, "settling_time_s": None,
             "measured_segments": 6}]
    lines = table(rows, ["point", "exit_code", "state", "rise_time_s", "settling_time_s"])
    assert lines[2].split() == ["0", "0", "finished", "–", "–"]
    assert lines[3].split() == ["1", "0", "finished", "0.1", "never"]
    assert lines[-1].strip() == NOT_MEASURED_NOTE
    # no note when every missing time was measured
    assert NOT_MEASURED_NOTE not in "\n".join(table(rows[1:], ["point", "rise_time_s", "settling_time_s"]))
