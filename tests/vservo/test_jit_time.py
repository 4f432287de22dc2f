"""Compilation is measured apart from the run, so the first run's real-time factor is not understated."""

from __future__ import annotations

import time

import numba

from vservo.jit_time import compile_timer


def test_compile_time_is_measured_and_a_compiled_call_costs_none():
    @numba.njit(cache=False)
    def work(n):
        s = 0.0
        for i in range(n):
            s += i ** 0.5
        return s

    t0 = time.perf_counter()
    with compile_timer() as first:
        work(10)
    wall = time.perf_counter() - t0
    assert 0.0 < first.seconds <= wall          # the first call compiles, and that is most of its time
    assert first.seconds > 0.5 * wall
    with compile_timer() as second:
        work(1000)
    assert second.seconds == 0.0                # compiled already: nothing counted
