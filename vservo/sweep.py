"""Parameter sweeps: a grid of runs in parallel worker processes, or on a Dask cluster.

``vservo sweep NAME --grid key=v1,v2 --grid key2=a,b`` runs the Cartesian
product of the grids, one run directory per point under ``--out``, and writes
``sweep.csv`` (one row per point: the grid values, its ``state``, the exit
code, the status and the scalar metrics of its ``summary.json``), rewritten
atomically as each point finishes.  A point that fails is recorded with its
error and the sweep goes on.  Each point is an ordinary ``vservo run``: the
same configuration gives the same log as a run made alone.

Ctrl-C cancels the points not yet started, interrupts the running ones (each
keeps its log up to the stop, as an interrupted ``vservo run``) and, after at
most :data:`STOP_GRACE_S`, ends the workers still busy; every row's ``state``
is then ``finished``, ``interrupted`` or ``not run``.  On a process pool the
workers get SIGINT; on Dask every worker runs :func:`vservo.interrupt.stop_sweep`
(``Client.run``).  ``vservo sweep`` exits 130 after an interruption, else 4 if
any point failed, else 3 if any was refused by the certificate, else 0.
"""

from __future__ import annotations

import contextlib
import csv
import itertools
import os
import re
import shutil
import signal
import sys
import time
import uuid
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vsbase.errors import ParameterError, exit_code_for
from vsbase.params import parse_assignment
from vservo import experiment as registry
from vservo import interrupt
from vservo.console import round_sig
from vservo.session import atomic_path, clear_previous_run, prepare_out_dir

__all__ = ["SweepPoint", "parse_grid", "expand", "STATES", "STOP_GRACE_S", "run_point", "sweep", "write_sweep_csv"]


@dataclass(frozen=True)
class SweepPoint:
    """One point of the grid: its index, the ``key=value`` assignments and its run directory."""

    index: int
    grid: tuple[tuple[str, str], ...]
    out_dir: str


def parse_grid(items: Sequence[str]) -> list[tuple[str, list[str]]]:
    """``["controller.k3=0,5.73e-8", "camera.fps=250,500"]`` → ``[(key, [values])...]``."""
    grid = []
    seen = set()
    for item in items:
        key, values = parse_assignment(item, "--grid", "camera.fps=250,500")
        vals = [v.strip() for v in values.split(",") if v.strip()]
        if not vals:
            raise ParameterError(f"--grid {item!r} is not allowed: give at least one value, KEY=V1,V2,...")
        if key in seen:
            raise ParameterError(f"--grid key {key!r} is given twice")
        seen.add(key)
        grid.append((key, vals))
    if not grid:
        raise ParameterError("sweep needs at least one --grid KEY=V1,V2,...")
    return grid


def _slug(grid: Iterable[tuple[str, str]]) -> str:
    text = "_".join(f"{k.split('.')[-1]}={v}" for k, v in grid)
    return re.sub(r"[^A-Za-z0-9_.=+-]", "-", text)[:120]


def expand(grid: list[tuple[str, list[str]]], out_root: Path) -> list[SweepPoint]:
    """The Cartesian product of the grid, in order (last key fastest)."""
    keys = [k for k, _ in grid]
    points = []
    for i, combo in enumerate(itertools.product(*[vals for _, vals in grid])):
        g = tuple(zip(keys, combo))
        points.append(SweepPoint(i, g, str(out_root / f"{i:04d}-{_slug(g)}")))
    return points


#: a point's state in ``sweep.csv``
STATES = ("finished", "interrupted", "not run")
#: how long [s] an interrupted sweep waits for its running points to write their files before it ends them
STOP_GRACE_S = 3.5


def _row(point: SweepPoint, state: str) -> dict[str, Any]:
    row: dict[str, Any] = {"point": point.index, "dir": Path(point.out_dir).name, "state": state}
    row.update({k: v for k, v in point.grid})
    return row


def run_point(name: str, point: SweepPoint, sets: tuple[str, ...], config_file: str | None,
              uncertified: bool, plots: bool = True, token: str = "") -> dict[str, Any]:
    """Run one point (in a worker); never raises: the error is in the returned row.

    The row's ``state`` is ``finished`` (whatever its exit code), ``interrupted``
    (stopped by Ctrl-C or the sweep's stop: exit 130, the log up to the stop
    kept) or ``not run`` (the sweep ``token`` was stopped before it started).
    """
    from vservo.session import execute

    if interrupt.stopped(token):
        return _row(point, "not run")
    row = _row(point, "finished")
    t0 = time.perf_counter()
    try:
        with interrupt.guarded(token):
            try:
                exp = registry.get(name)
                cfg = exp.resolve_config(config_file, list(sets) + [f"{k}={v}" for k, v in point.grid])
                outcome = execute(exp, cfg, point.out_dir, uncertified=uncertified, progress=False, plots=plots,
                                  echo=lambda s: None)
                row["exit_code"] = outcome.exit_code
                row.update(_scalars(outcome.summary))
                row["_headline"] = [k for k in outcome.summary.get("headline", []) if k in row]
                if outcome.exit_code == 130:
                    row["state"] = "interrupted"
            except Exception as exc:  # noqa: BLE001 - recorded, the sweep goes on
                row.update(exit_code=exit_code_for(exc), status="fault",
                           error=f"{type(exc).__name__}: {exc}")
    except KeyboardInterrupt:  # stopped before its loop started (or just after it ended, before any file)
        row.update(state="interrupted", exit_code=130, status="fault",
                   error="RunInterrupted: stopped before the run's files were written")
    row["point_wall_s"] = time.perf_counter() - t0
    return row


def _worker_init() -> None:
    """Process-pool workers: SIGINT interrupts the running point and stops this worker's later ones."""
    interrupt.install_sigint(worker=True)


def _scalars(summary: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """The scalar entries of a summary, nested dicts flattened with dots (lists left out)."""
    out: dict[str, Any] = {}
    for k, v in summary.items():
        if k in ("events", "notes", "files", "headline", "certificate"):
            continue
        if isinstance(v, dict):
            out.update(_scalars(v, f"{prefix}{k}."))
        elif isinstance(v, (int, float, str, bool)) or v is None:
            out[prefix + k] = v
    return out


def _progress(done: int, total: int, t0: float) -> None:
    if sys.stderr.isatty():
        bar = "#" * (30 * done // total) + "." * (30 - 30 * done // total)
        sys.stderr.write(f"\rsweep [{bar}] {done}/{total} points, {time.perf_counter() - t0:.1f} s")
        sys.stderr.flush()
        if done == total:
            sys.stderr.write("\n")


def sweep(name: str, grid_items: Sequence[str], out_root: str | Path, *, sets: Sequence[str] = (),
          config_file: str | None = None, workers: int | None = None, scheduler: str | None = None,
          uncertified: bool = False, plots: bool = True, force: bool = False) -> list[dict[str, Any]]:
    """Run the grid and write ``sweep.csv``; returns its rows sorted by point (``plots = False``:
    no figures in the point directories).

    An ``out_root`` holding an earlier sweep (``sweep.csv``, point directories), run or replay is
    refused (ParameterError) unless ``force``; with ``force`` the earlier sweep's ``sweep.csv`` and
    point directories are removed before the first point runs.

    Every point's configuration is validated before any run starts, so a
    typo in ``--grid`` is refused (ParameterError) without running anything.
    ``sweep.csv`` is rewritten (atomically) as each point finishes.  Ctrl-C
    (KeyboardInterrupt in the calling thread) cancels the points not started,
    interrupts the running ones (their logs up to then are kept) and waits at
    most :data:`STOP_GRACE_S` for them; every row then has its ``state``
    (:data:`STATES`), and the sweep returns normally (check for rows not
    ``finished``).
    """
    exp = registry.get(name)
    grid = parse_grid(grid_items)
    out = Path(out_root)
    points = expand(grid, out)
    for p in points:  # validate up front: invalid values are input errors, not failed points
        exp.resolve_config(config_file, list(sets) + [f"{k}={v}" for k, v in p.grid])
    prepare_out_dir(out)
    _clear_previous_sweep(out, points, force)  # before any point runs
    token = uuid.uuid4().hex
    args = [(name, p, tuple(sets), config_file, uncertified, plots, token) for p in points]
    table = _Table(out / "sweep.csv", points, [k for k, _ in grid])
    table.write("not run")   # until a point is done; a crash leaves its true state
    try:
        if scheduler:
            _run_dask(scheduler, args, table, token)
        elif (workers or os.cpu_count() or 1) == 1:
            _run_serial(args, table)
        else:
            _run_pool(workers or os.cpu_count() or 1, args, table)
    except KeyboardInterrupt:  # before the points were handed out, or while the runners were stopping
        pass
    finally:
        table.finish()
    return table.rows()


_POINT_DIR = re.compile(r"\d{4}-[A-Za-z0-9_.=+-]*")


def _previous_points(out: Path, points: list[SweepPoint]) -> list[Path]:
    """The point directories under ``out`` an earlier sweep left: those its ``sweep.csv`` names, and
    those of this sweep's points that exist already."""
    dirs = {Path(p.out_dir) for p in points if Path(p.out_dir).is_dir() and any(Path(p.out_dir).iterdir())}
    with contextlib.suppress(OSError, csv.Error, UnicodeDecodeError):
        with (out / "sweep.csv").open(newline="") as fh:
            for row in csv.DictReader(fh):
                name = (row.get("dir") or "").strip()
                if _POINT_DIR.fullmatch(name) and (out / name).is_dir():
                    dirs.add(out / name)
    return sorted(dirs)


def _clear_previous_sweep(out: Path, points: list[SweepPoint], force: bool) -> None:
    """Refuse an ``out`` holding earlier results unless ``force``; with it, remove them."""
    dirs = _previous_points(out, points)
    held = [f"{d.name}/" for d in dirs] if len(dirs) <= 2 else [f"{len(dirs)} point directories"]
    clear_previous_run(out, force, held=held if dirs else ())
    for d in dirs:   # reached with dirs only under force: check_previous_run refuses them otherwise
        shutil.rmtree(d)


class _Table:
    """The sweep's rows by point, ``sweep.csv`` rewritten atomically on every change."""

    def __init__(self, path: Path, points: list[SweepPoint], grid_keys: list[str]):
        self.path, self.points, self.grid_keys = path, points, grid_keys
        self.by_point: dict[int, dict[str, Any]] = {}
        self.t0 = time.perf_counter()

    def add(self, row: dict[str, Any]) -> None:
        self.by_point[row["point"]] = row
        _progress(len(self.by_point), len(self.points), self.t0)
        self.write("not run")

    def missing(self) -> list[SweepPoint]:
        return [p for p in self.points if p.index not in self.by_point]

    def rows(self, fill: str = "not run") -> list[dict[str, Any]]:
        return [self.by_point.get(p.index) or _row(p, fill) for p in self.points]

    def write(self, fill: str = "not run") -> None:
        write_sweep_csv(self.path, self.rows(fill), self.grid_keys)

    def finish(self) -> None:
        if sys.stderr.isatty() and len(self.by_point) < len(self.points):
            sys.stderr.write("\n")
        self.write()


def _run_serial(args: list[tuple], table: _Table) -> None:
    with interrupt.sigint_guard():
        try:
            for a in args:
                row = run_point(*a)
                table.add(row)
                if row["state"] == "interrupted":
                    break
        except KeyboardInterrupt:  # between two points
            pass


def _run_pool(n_workers: int, args: list[tuple], table: _Table) -> None:
    pool = ProcessPoolExecutor(max_workers=n_workers, initializer=_worker_init)
    futures: dict = {}
    try:
        for a in args:
            futures[pool.submit(run_point, *a)] = a[1]
        for f in as_completed(futures):
            table.add(_pool_result(f, futures[f]))
    except KeyboardInterrupt:
        _stop_pool(pool, futures, table)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    for f, p in futures.items():  # points whose worker was ended: their futures failed on shutdown
        if p.index not in table.by_point and f.done():
            table.add(_pool_result(f, p))


def _pool_result(f, point: SweepPoint) -> dict[str, Any]:
    if f.cancelled():
        return _row(point, "not run")
    try:
        return f.result()
    except Exception as exc:  # noqa: BLE001 - a worker that died (or was ended after the grace time)
        row = _row(point, "interrupted")
        row.update(exit_code=130, status="fault", error=f"worker stopped: {type(exc).__name__}: {exc}")
        return row


def _stop_pool(pool: ProcessPoolExecutor, futures: dict, table: _Table) -> None:
    """Ctrl-C: cancel what has not started, SIGINT the workers, wait for them, end the ones that hang."""
    deadline = time.perf_counter() + STOP_GRACE_S
    for f in futures:
        f.cancel()
    procs = list(getattr(pool, "_processes", {}).values())  # the executor's worker processes
    for p in procs:
        with contextlib.suppress(OSError):
            os.kill(p.pid, signal.SIGINT)
    pending = [f for f in futures if futures[f].index not in table.by_point]
    try:
        for f in as_completed(pending, timeout=max(0.0, deadline - time.perf_counter())):
            table.add(_pool_result(f, futures[f]))
    except (TimeoutError, KeyboardInterrupt):  # past the grace time, or Ctrl-C again: end them now
        for p in procs:
            with contextlib.suppress(OSError):
                p.terminate()
        for f in pending:
            if futures[f].index not in table.by_point and (f.done() or f.cancelled()):
                table.add(_pool_result(f, futures[f]))


def _run_dask(address: str, args: list[tuple], table: _Table, token: str) -> None:
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
        from distributed import wait as dask_wait
    except ImportError:
        raise ParameterError(f"--scheduler {address!r} needs Dask: pip install 'dask[distributed]' "
                             "(the project's dask extra)") from None
    try:
        client = Client(address, timeout="10s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise ParameterError(f"--scheduler {address!r}: cannot connect to the Dask scheduler ({exc})") from None
    try:
        futures = {client.submit(run_point, *a, pure=False): a[1] for a in args}
        try:
            for f in dask_completed(list(futures)):
                table.add(_dask_result(f, futures[f]))
        except KeyboardInterrupt:
            deadline = time.perf_counter() + STOP_GRACE_S
            # every worker: later points of this sweep are "not run", running ones are interrupted
            client.run(interrupt.stop_sweep, token, on_error="ignore")
            pending = [f for f in futures if futures[f].index not in table.by_point]
            with contextlib.suppress(TimeoutError, KeyboardInterrupt):
                dask_wait(pending, timeout=max(0.1, deadline - time.perf_counter()))
            for f in pending:
                if f.done():
                    table.add(_dask_result(f, futures[f]))
            client.cancel([f for f in pending if not f.done()])
    finally:
        client.close()


def _dask_result(f, point: SweepPoint) -> dict[str, Any]:
    try:
        return f.result()
    except Exception as exc:  # noqa: BLE001 - a worker lost, a task cancelled
        row = _row(point, "interrupted")
        row.update(exit_code=130, status="fault", error=f"Dask task failed: {type(exc).__name__}: {exc}")
        return row


def key_metrics(rows: list[dict[str, Any]]) -> list[str]:
    """The experiment's headline metrics that the points report (scalars, in the experiment's order)."""
    return next((r["_headline"] for r in rows if r.get("_headline")), [])


def write_sweep_csv(path: Path, rows: list[dict[str, Any]], grid_keys: list[str]) -> None:
    """One row per point: ``point, <grid keys>, exit_code, state, status``, the key metrics, ``error, dir``,
    then every other scalar of the summaries; floats rounded to 6 significant digits.

    Written atomically (a temporary file renamed onto ``path``): a reader never sees a half table.
    """
    first = ["point", *grid_keys, "exit_code", "state", "status", *key_metrics(rows), "error", "dir"]
    rest = sorted({k for r in rows for k in r if not k.startswith("_")} - set(first))
    with atomic_path(path) as tmp, tmp.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=first + rest, extrasaction="ignore")
        writer.writeheader()
        for r in rows:
            writer.writerow({k: _cell(r.get(k)) for k in first + rest})


def _cell(v: Any) -> Any:
    """A CSV cell: empty for a missing value (None, NaN), floats to 6 significant digits."""
    if v is None or (isinstance(v, float) and v != v):
        return ""
    return round_sig(v)
