"""Plain JSON values from the lab's numbers (numpy scalars and arrays, tuples, non-finite floats)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["jsonable"]


def jsonable(value: Any, nonfinite: str = "null") -> Any:
    """``value`` with numpy types, tuples and arrays turned into JSON types, recursively.

    Parameters
    ----------
    nonfinite : {"null", "string"}
        How NaN and ±inf are written: as ``null`` (a metric that has no value),
        or as the strings ``"nan"``, ``"inf"``, ``"-inf"`` (a threshold that is
        infinite on purpose).
    """
    if isinstance(value, dict):
        return {str(k): jsonable(v, nonfinite) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v, nonfinite) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist(), nonfinite)
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if math.isfinite(v):
            return v
        if nonfinite == "null":
            return None
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    return value
