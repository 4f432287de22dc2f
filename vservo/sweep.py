"""Parameter sweeps: a grid of runs in parallel worker processes, or on a Dask cluster.

``vservo sweep NAME --grid key=v1,v2 --grid key2=a,b`` runs the Cartesian
product of the grids, one run directory per point under ``--out``, and writes
``sweep.csv`` (one row per point: the grid values, the status and the scalar
metrics of its ``summary.json``).  A point that fails is recorded with its
error and the sweep goes on.  Each point is an ordinary ``vservo run``: the
same configuration gives the same log as a run made alone.
"""

from __future__ import annotations

import csv
import itertools
import os
import re
import sys
import time
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vsbase.errors import ParameterError
from vsbase.params import parse_assignment
from vservo import experiment as registry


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


def run_point(name: str, point: SweepPoint, sets: tuple[str, ...], config_file: str | None,
              uncertified: bool, plots: bool = True) -> dict[str, Any]:
    """Run one point (in a worker); never raises: the error is in the returned row."""
    from vservo.session import execute

    row: dict[str, Any] = {"point": point.index, "dir": Path(point.out_dir).name}
    row.update({k: v for k, v in point.grid})
    t0 = time.perf_counter()
    try:
        exp = registry.get(name)
        cfg = exp.resolve_config(config_file, list(sets) + [f"{k}={v}" for k, v in point.grid])
        outcome = execute(exp, cfg, point.out_dir, uncertified=uncertified, progress=False, plots=plots,
                          echo=lambda s: None)
        row["exit_code"] = outcome.exit_code
        row.update(_scalars(outcome.summary))
    except Exception as exc:  # noqa: BLE001 - recorded, the sweep goes on
        row.update(exit_code=2 if isinstance(exc, ParameterError) else 4, status="fault",
                   error=f"{type(exc).__name__}: {exc}")
    row["point_wall_s"] = time.perf_counter() - t0
    return row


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
          uncertified: bool = False, plots: bool = True) -> list[dict[str, Any]]:
    """Run the grid and write ``sweep.csv``; returns its rows sorted by point (``plots = False``:
    no figures in the point directories).

    Every point's configuration is validated before any run starts, so a
    typo in ``--grid`` is refused (ParameterError) without running anything.
    """
    exp = registry.get(name)
    grid = parse_grid(grid_items)
    out = Path(out_root)
    points = expand(grid, out)
    for p in points:  # validate up front: invalid values are input errors, not failed points
        exp.resolve_config(config_file, list(sets) + [f"{k}={v}" for k, v in p.grid])
    out.mkdir(parents=True, exist_ok=True)
    args = [(name, p, tuple(sets), config_file, uncertified, plots) for p in points]
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    if scheduler:
        rows = _run_dask(scheduler, args, t0)
    elif (workers or os.cpu_count() or 1) == 1:
        for i, a in enumerate(args):
            rows.append(run_point(*a))
            _progress(i + 1, len(args), t0)
    else:
        with ProcessPoolExecutor(max_workers=workers or os.cpu_count()) as pool:
            futures = [pool.submit(run_point, *a) for a in args]
            for i, f in enumerate(as_completed(futures)):
                rows.append(f.result())
                _progress(i + 1, len(args), t0)
    rows.sort(key=lambda r: r["point"])
    write_sweep_csv(out / "sweep.csv", rows, [k for k, _ in grid])
    return rows


def _run_dask(address: str, args: list[tuple], t0: float) -> list[dict[str, Any]]:
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError:
        raise ParameterError(f"--scheduler {address!r} needs Dask: pip install 'dask[distributed]' "
                             "(the project's dask extra)") from None
    try:
        client = Client(address, timeout="10s")
    except (OSError, TimeoutError) as exc:
        raise ParameterError(f"--scheduler {address!r}: cannot connect to the Dask scheduler ({exc})") from None
    try:
        futures = [client.submit(run_point, *a, pure=False) for a in args]
        rows = []
        for i, f in enumerate(dask_completed(futures)):
            rows.append(f.result())
            _progress(i + 1, len(args), t0)
        return rows
    finally:
        client.close()


def write_sweep_csv(path: Path, rows: list[dict[str, Any]], grid_keys: list[str]) -> None:
    """One row per point: ``point, dir, <grid keys>, exit_code, status, error``, then the metrics."""
    first = ["point", "dir", *grid_keys, "exit_code", "status", "error"]
    rest = sorted({k for r in rows for k in r} - set(first))
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=first + rest, extrasaction="ignore")
        writer.writeheader()
        for r in rows:
            writer.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in first + rest})
