"""Stopping runs on request — Ctrl-C, or a sweep's stop — without ever cutting a results file short.

A run made under :func:`guarded` can be stopped at any moment: the request
raises ``KeyboardInterrupt`` in the thread that runs it (the runner turns it
into :class:`~vsbase.errors.RunInterrupted`: log kept, exit 130), except while
the run directory is being written (between :func:`begin_writing` and
:func:`end_writing`), when the request is only recorded (:func:`requested`):
the files are completed first.

Requests come from

* SIGINT in the main thread (:func:`install_sigint`): ``vservo run`` and the
  worker processes of a sweep's process pool;
* another thread (:func:`stop_sweep`, which a Dask sweep calls on every worker
  with ``Client.run``): the exception is raised asynchronously in the run's
  thread (``PyThreadState_SetAsyncExc``), at its next Python instruction.

A sweep's points check :func:`stopped` before they start, so a stopped sweep
starts nothing new.
"""

from __future__ import annotations

import contextlib
import ctypes
import signal
import threading
from collections.abc import Iterator

__all__ = [
    "guarded", "begin_writing", "end_writing", "requested", "stopped", "stop_sweep", "install_sigint",
    "sigint_guard"
]


class _Guard:
    """One run in one thread: whether its files are being written and whether a stop is pending."""

    def __init__(self, token: str):
        self.token = token
        self.tid = threading.get_ident()
        self.lock = threading.Lock()
        self.writing = False
        self.requested = False
        self.async_set = False


_local = threading.local()
_running: dict[int, _Guard] = {}
_registry = threading.Lock()
_stopped_tokens: set[str] = set()
_ALL = "*"


def _set_async(tid: int, exc: type[BaseException] | None) -> None:
    ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(tid), None if exc is None else ctypes.py_object(exc))


def _current() -> _Guard | None:
    return getattr(_local, "guard", None)


@contextlib.contextmanager
def guarded(token: str = "") -> Iterator[None]:
    """Run the block as one stoppable run of the sweep ``token`` ("" outside a sweep)."""
    g = _Guard(token)
    _local.guard = g
    with _registry:
        _running[g.tid] = g
    try:
        yield
    finally:
        with _registry:
            _running.pop(g.tid, None)
        with g.lock:
            if g.async_set:  # a request raised nowhere yet must not escape into the caller's machinery
                _set_async(g.tid, None)
                g.async_set = False
        _local.guard = None


def begin_writing() -> None:
    """The run's files are being written from now on: stop requests wait (see :func:`end_writing`)."""
    g = _current()
    if g is None:
        return
    with g.lock:
        g.writing = True
        if g.async_set:  # sent but not raised yet: the loop is over, nothing left to interrupt
            _set_async(g.tid, None)
            g.async_set = False


def end_writing() -> None:
    g = _current()
    if g is not None:
        g.writing = False


def requested() -> bool:
    """True when a stop was requested during the current guarded run (possibly while it wrote its files)."""
    g = _current()
    return g is not None and g.requested


def stopped(token: str) -> bool:
    """True when the sweep ``token`` (or every run in this process) was stopped."""
    return _ALL in _stopped_tokens or token in _stopped_tokens


def _request(g: _Guard, same_thread: bool) -> None:
    if g.requested:  # one stop per run: a second SIGINT (terminal and sweep both) must not cut the first short
        return
    g.requested = True
    if g.writing:
        return
    if same_thread:
        raise KeyboardInterrupt
    if not g.async_set:
        _set_async(g.tid, KeyboardInterrupt)
        g.async_set = True


def stop_sweep(token: str) -> int:
    """Stop the sweep ``token`` in this process: no new point starts, running ones are interrupted.

    Called on every Dask worker by the sweep's client (``Client.run``); returns
    how many running points were asked to stop.
    """
    _stopped_tokens.add(token)
    with _registry:
        guards = [g for g in _running.values() if g.token == token]
    me = threading.get_ident()
    for g in guards:
        if g.tid == me:
            g.requested = True
            continue
        with g.lock:
            _request(g, same_thread=False)
    return len(guards)


def _sigint_raise_idle(signum, frame) -> None:
    g = _running.get(threading.get_ident())
    if g is None:
        raise KeyboardInterrupt
    _request(g, same_thread=True)


def _sigint_worker(signum, frame) -> None:
    _stopped_tokens.add(_ALL)
    g = _running.get(threading.get_ident())
    if g is not None:
        _request(g, same_thread=True)


def install_sigint(worker: bool = False) -> None:
    """SIGINT stops the main thread's guarded run (deferred while it writes its files).

    ``worker = False`` (a command): outside a run, SIGINT raises KeyboardInterrupt as usual.
    ``worker = True`` (a sweep's worker process): an idle worker ignores it, and
    every later point of this process is "not run".
    """
    signal.signal(signal.SIGINT, _sigint_worker if worker else _sigint_raise_idle)


@contextlib.contextmanager
def sigint_guard() -> Iterator[None]:
    """``install_sigint()`` for the block (main thread only; elsewhere a no-op), then the previous handler."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.getsignal(signal.SIGINT)
    install_sigint()
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
