"""What the command line prints: aligned tables with units, and only the fields that apply.

The summary keys carry their unit as a suffix (``settling_time_s``,
``steady_state_error_px``, ``max_abs_torque_Nm``); :func:`quantity` turns a key
and its value into a label and a printed value with that unit, scaled where
the SI unit would hide the figure (``max_path_error_m = 6.3e-5`` prints as
``0.063 mm``).  A missing value (``None`` in ``summary.json``, NaN in memory)
prints as ``never`` for a time that was measured and never reached, and ``–``
otherwise, among them a time that was not measured at all (a square run with
``measured_segments = 0``: no complete segment after a switch of the reference).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

__all__ = ["quantity", "format_number", "summary_lines", "table", "round_sig", "RUN_KEYS", "NOT_MEASURED_NOTE"]

#: the run-level keys printed before an experiment's own headline metrics
RUN_KEYS = ("status", "certified", "simulated_s", "wall_s", "compile_s", "realtime_factor", "frames",
            "invalid_frames", "saturated_fraction")

#: key suffix → (unit printed, factor from the stored SI value), longest suffix first
_SUFFIXES = (
    ("_rad_s", "rad/s", 1.0), ("_Nm", "N·m", 1.0), ("_pct", "%", 1.0),
    ("_px", "px", 1.0), ("_rad", "rad", 1.0), ("_deg", "°", 1.0), ("_fps", "frames/s", 1.0),
    ("_mm", "mm", 1.0), ("_m", "mm", 1e3), ("_s", "s", 1.0),
)
#: keys whose label or unit is not in their name
_SPECIAL = {
    "realtime_factor": ("real-time factor", "×", 1.0),
    "saturated_fraction": ("saturated", "% of ticks", 100.0),
    "fps": ("frame rate", "frames/s", 1.0),
    "track_fps": ("tracking speed", "frames/s", 1.0),
    "decode_fps": ("decoding speed", "frames/s", 1.0),
    "wall_s": ("wall time", "s", 1.0),
    "compile_s": ("compilation", "s", 1.0),   # left out of the real-time factor
    "simulated_s": ("simulated", "s", 1.0),
}


def round_sig(value: Any, digits: int = 6) -> Any:
    """``value`` rounded to ``digits`` significant digits (floats only; 29.999999999999993 → 30.0)."""
    if isinstance(value, bool) or not isinstance(value, float) or not math.isfinite(value) or value == 0.0:
        return value
    return round(value, digits - 1 - int(math.floor(math.log10(abs(value)))))


def format_number(v: Any, digits: int = 4) -> str:
    """A number as a person reads it: 4 significant digits, no exponent between 1e-3 and 1e6."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return str(v)
    if isinstance(v, int):
        return f"{v:,}".replace(",", " ") if abs(v) >= 10_000 else str(v)
    if not math.isfinite(v):
        return "–"
    if v == 0.0:
        return "0"
    if 1e-3 <= abs(v) < 1e6:
        return f"{v:.{digits}g}"
    return f"{v:.{digits - 1}e}"


#: the note printed under a summary or a table where a time shows "–" because nothing was measured
NOT_MEASURED_NOTE = ("– not measured: the run has no complete segment after a switch of the square reference "
                     "(lengthen duration_s)")


def _not_measured(context: dict | None) -> bool:
    """Whether ``context`` (a summary or a sweep row) says its step metrics were measured on nothing."""
    return context is not None and context.get("measured_segments", None) == 0


def _missing(key: str, context: dict | None = None) -> str:
    if key.endswith("_time_s") and not _not_measured(context):
        return "never"
    return "–"


def _is_missing(v: Any) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v))


def _parts(key: str, value: Any, context: dict | None = None) -> tuple[str, str, str]:
    """``(label, value text, unit)`` of a summary entry (``context``: the summary or row it belongs to)."""
    if key in _SPECIAL:
        label, unit, k = _SPECIAL[key]
    else:
        label, unit, k = key, "", 1.0
        for suffix, u, f in _SUFFIXES:
            if key.endswith(suffix):
                label, unit, k = key[: -len(suffix)], u, f
                break
        label = label.replace("_", " ")

    def one(x: Any) -> str:
        if _is_missing(x):
            return _missing(key, context)
        if isinstance(x, bool):
            return "yes" if x else "no"
        if isinstance(x, (int, float)):
            return format_number(x if k == 1.0 else k * x)
        return str(x)
    if isinstance(value, (list, tuple)):
        return label, " / ".join(one(x) for x in value), unit
    if _is_missing(value):
        return label, _missing(key, context), ""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return label, one(value), ""
    return label, one(value), unit


def quantity(key: str, value: Any, context: dict | None = None) -> tuple[str, str]:
    """``(label, printed value with unit)`` for a summary entry.

    ``quantity("max_path_error_m", 6.3e-5)`` is ``("max path error", "0.063 mm")``;
    ``quantity("settling_time_s", None)`` is ``("settling time", "never")``, and
    ``("settling time", "–")`` when ``context`` (the summary) has ``measured_segments = 0``.
    """
    label, text, unit = _parts(key, value, context)
    return label, f"{text} {unit}".rstrip()


def _applies(key: str, summary: dict) -> bool:
    """Whether a run-level field means something for this run."""
    v = summary.get(key, None)
    if key not in summary:
        return False
    if key == "certified":
        return v is not None               # no certificate (computed torque): no line
    if key in ("frames", "invalid_frames"):
        return bool(summary.get("frames"))  # no camera: no frame counts
    if key == "compile_s":
        return bool(v) and v >= 0.05
    return True


def summary_lines(summary: dict, keys: Iterable[str] | None = None, indent: str = "  ") -> list[str]:
    """The aligned ``label  value unit`` lines of a run's summary (only the fields that apply)."""
    if keys is None:
        keys = [*RUN_KEYS, *summary.get("headline", [])]
    keys = [k for k in keys if _applies(k, summary)]
    rows = [quantity(k, summary[k], summary) for k in keys]
    width = max((len(label) for label, _ in rows), default=0)
    lines = [f"{indent}{label:<{width}}  {text}" for label, text in rows]
    if _not_measured(summary) and any(k.endswith("_time_s") and _is_missing(summary[k]) for k in keys):
        lines.append(f"{indent}{NOT_MEASURED_NOTE}")
    return lines


def table(rows: Sequence[dict], columns: Sequence[str], indent: str = "  ", raw: Sequence[str] = ()) -> list[str]:
    """A small aligned table: a header, a line of units, then one line per row.

    Columns in ``raw`` (a sweep's grid keys) keep their key as the header and their values as given.
    """
    plain = ("point", "exit_code", "status", "state", *raw)
    labels = {c: _parts(c, 1.0) for c in columns if c not in plain}   # (label, text, unit) of a metric column
    head = [c if c in raw else c.replace("_", " ") if c in plain else labels[c][0] for c in columns]
    units = ["" if c in plain else (f"[{labels[c][2]}]" if labels[c][2] else "") for c in columns]
    # a key a row does not have (a refused point has no metrics): "–"; a key with no value: "never" or "–"
    cells = [["–" if c not in r else str(r[c]) if c in plain or isinstance(r[c], str)
              else _parts(c, r[c], r)[1] for c in columns] for r in rows]
    widths = [max(len(h), len(u), *(len(x[i]) for x in cells)) for i, (h, u) in enumerate(zip(head, units))]

    def line(items):
        return (indent + "  ".join(x.ljust(w) for x, w in zip(items, widths))).rstrip()
    note = any(_not_measured(r) and c.endswith("_time_s") and c in r and _is_missing(r[c])
               for r in rows for c in columns if c not in plain)
    return [line(head), *([line(units)] if any(units) else []), *(line(x) for x in cells),
            *([f"{indent}{NOT_MEASURED_NOTE}"] if note else [])]
