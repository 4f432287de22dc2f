"""Time spent compiling numba kernels, kept apart from a run's real-time factor.

The first run after an install compiles vservo's kernels (the renderer, the
tracker, the Chipmunk substep loop) and caches them; a later run only loads
them.  :func:`compile_timer` measures the compilation that happens inside its
``with`` block from numba's own ``numba:compile`` events (on the
``time.perf_counter`` clock), so a run can report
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
    # numba's TimingListener counts the outermost start..end pairs (nested
    # compilations once) on the same clock as time.perf_counter, so the figure
    # can be compared with a wall time measured around the block.
    with event.install_listener("numba:compile", event.TimingListener()) as timer:
        yield out
    out.seconds = timer.duration if timer.done else 0.0
