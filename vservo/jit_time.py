"""Time spent compiling numba kernels, kept apart from a run's real-time factor.

The first run after an install compiles vservo's kernels (the renderer, the
tracker, the Chipmunk substep loop) and caches them; a later run only loads
them.  :func:`compile_timer` measures the compilation that happens inside its
``with`` block from numba's own ``numba:compile`` events, so a run can report
``compile_s`` beside a real-time factor that does not count it.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass

__all__ = ["CompileTime", "compile_timer"]


@dataclass
class CompileTime:
    """Seconds of wall time during which numba was compiling (nested compilations counted once)."""

    seconds: float = 0.0


@contextlib.contextmanager
def compile_timer() -> Iterator[CompileTime]:
    """``with compile_timer() as ct: ...`` leaves in ``ct.seconds`` the time numba spent compiling."""
    out = CompileTime()
    try:
        from numba.core import event
    except ImportError:  # no numba: nothing is compiled
        yield out
        return
    with event.install_recorder("numba:compile") as rec:
        yield out
    depth, start, total = 0, 0.0, 0.0
    for t, ev in rec.buffer:  # the outermost start..end pairs: the union of the compile intervals
        if ev.is_start:
            if depth == 0:
                start = t
            depth += 1
        elif ev.is_end and depth > 0:
            depth -= 1
            if depth == 0:
                total += t - start
    out.seconds = total
