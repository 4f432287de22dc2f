"""A progress bar on stderr for long runs, shown only when attached to a terminal."""

from __future__ import annotations

import sys
import time

__all__ = ["Progress"]


class Progress:
    """Prints ``label [#####.....] 45% 4.50/10.00 s sim, 2.1 s wall`` at most every 0.2 s."""

    def __init__(self, total: float, label: str = "", enabled: bool | None = None, stream=None):
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.total = total
        self.label = label
        self._t0 = time.perf_counter()
        self._last = -1.0

    def update(self, done: float, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and now - self._last < 0.2:
            return
        self._last = now
        frac = 0.0 if self.total <= 0 else min(1.0, done / self.total)
        bar = "#" * int(30 * frac) + "." * (30 - int(30 * frac))
        self.stream.write(f"\r{self.label} [{bar}] {100 * frac:5.1f}% "
                          f"{done:.2f}/{self.total:.2f} s sim, {now - self._t0:.1f} s wall")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.update(self.total, force=True)
            self.stream.write("\n")
            self.stream.flush()
