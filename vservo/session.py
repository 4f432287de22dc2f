"""One run of an experiment, end to end: certificate gate, loop, and the run directory.

The run directory holds ``config.toml`` (fully resolved), ``summary.json``
(status, metrics, the certificate), ``log.csv`` (one row per control tick),
``events.csv``, the figures and, with ``--video``, ``camera.mp4``.  Whatever
happens midway, the log up to the failure and a summary recording the error
are written (the fault policies: :mod:`experiments.config`).  ``status`` is
``ok``, ``fault`` (a run-time fault: exit 4), ``refused`` (the certificate:
exit 3) or ``invalid`` (refused by the runner before the first tick: exit 2);
``events`` lists every event and ``event_counts`` counts them by kind.

A default run directory is new and unique (:func:`default_out_dir`: one
``mkdir`` that fails if it exists); ``summary.json``, ``log.csv``,
``events.csv`` and ``config.toml`` are written atomically (a temporary file
renamed onto the name), so an interruption or a crash never leaves half a
file, and ``summary.json`` is written last.
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from vsbase.errors import (  # noqa: F401 - re-exported
    EXIT_FAULT,
    EXIT_INTERRUPTED,
    EXIT_INVALID,
    EXIT_OK,
    EXIT_REFUSED,
    ConfigurationRefused,
    ParameterError,
    RunInterrupted,
    VServoError,
    exit_code_for,
)
from vsbase.jsonable import jsonable
from vsbase.params import dump_toml, to_mapping
from vservo import interrupt
from vservo.experiment import Experiment, Setup
from vservo.jit_time import compile_timer
from vservo.loop import RunResult, run_loop

__all__ = [
    "Outcome", "default_out_dir", "remove_if_empty", "prepare_out_dir", "check_output_file", "RUN_FILES",
    "REPLAY_FILES", "EARLIER_RESULTS", "earlier_results", "check_previous_run", "clear_previous_run",
    "same_file", "event_counts", "atomic_path", "write_text_atomic", "write_json", "write_events", "execute"
]


@dataclass
class Outcome:
    """The result of :func:`execute`: exit code, summary and where the files are."""

    exit_code: int
    summary: dict[str, Any]
    out_dir: Path
    result: RunResult | None = None


def default_out_dir(name: str, root: str | Path = "runs") -> Path:
    """Create and return a new, unique ``runs/<name>-<YYYYmmdd-HHMMSS-ffffff>[-k]/``.

    The directory is made with one ``mkdir`` that fails if it exists (atomic on
    POSIX), trying the counter ``k = 1, 2, ...`` after a collision, so two runs
    started at the same moment, in one process or several, never share one.
    """
    base = Path(root)
    try:
        base.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"the results folder {str(base)!r} cannot be created: {exc.strerror or exc}") from None
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S-%f")
    for k in range(10000):
        out = base / (f"{name}-{stamp}" if k == 0 else f"{name}-{stamp}-{k}")
        try:
            out.mkdir()
        except FileExistsError:
            continue
        except OSError as exc:
            raise ParameterError(f"the results directory {str(out)!r} cannot be created: "
                                 f"{exc.strerror or exc}") from None
        return out
    raise ParameterError(f"no free results directory {name}-{stamp}-k under {str(base)!r}")


def remove_if_empty(out: Path) -> None:
    """Remove ``out`` when it is an empty directory (one made for a run refused before writing anything)."""
    with contextlib.suppress(OSError):
        out.rmdir()


def prepare_out_dir(out_dir: str | Path, what: str = "--out") -> Path:
    """Create the results directory, or raise ParameterError naming it (a file there, no permission...)."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ParameterError(f"{what} {str(out)!r} is not allowed: it exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ParameterError(f"{what} {str(out)!r} cannot be created: {exc.strerror or exc}") from None
    return out


def check_output_file(path: str | Path, what: str = "--json") -> Path:
    """Refuse (ParameterError) an output file that could not be written, before any work is done.

    Its folder must exist and be writable, and the path must not be a directory."""
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise ParameterError(f"{what} {str(p)!r} is not allowed: it is a directory; give a file name")
    if not parent.is_dir():
        raise ParameterError(f"{what} {str(p)!r} is not allowed: the folder {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise ParameterError(f"{what} {str(p)!r} is not allowed: no permission to write there")
    return p


RUN_FILES = ("config.toml", "summary.json", "log.csv", "log.npz", "events.csv", "camera.mp4",
             "camera.frames.csv", "camera_raw.avi", "camera_raw.frames.csv")
#: the files of ``vservo replay`` beside its summary.json (and its figure, torques.png)
REPLAY_FILES = ("features.csv", "controller_log.csv")
#: the files whose presence says a directory holds an earlier run, replay or sweep
EARLIER_RESULTS = ("summary.json", "features.csv", "sweep.csv")


def earlier_results(out: Path) -> list[str]:
    """The files of :data:`EARLIER_RESULTS` that ``out`` holds (an earlier run, replay or sweep)."""
    return [name for name in EARLIER_RESULTS if (out / name).is_file()]


def check_previous_run(out: Path, force: bool, held: Sequence[str] = ()) -> bool:
    """Refuse (ParameterError, exit 2) an ``out`` holding an earlier run, replay or sweep unless ``force``.

    ``held``: more names in ``out`` that would be replaced (a sweep's point directories).  A directory
    whose run was refused by the certificate (its summary.json and config.toml only) may be reused
    without ``force``.  Returns whether there are earlier files to clear (:func:`clear_previous_run`)."""
    found = earlier_results(out) + [str(h) for h in held]
    if not found:
        return False
    refused = False
    if found == ["summary.json"]:
        try:
            refused = json.loads((out / "summary.json").read_text()).get("status") == "refused"
        except (OSError, ValueError):
            refused = False
    if not force and not refused:  # a refused run left only its certificate: nothing to lose
        raise ParameterError(f"--out {str(out)!r} is not allowed: it holds an earlier run ({', '.join(found)}); "
                             "give another directory, or --force to replace that run")
    return True


def clear_previous_run(out: Path, force: bool, keep: Sequence[str | Path] = (), held: Sequence[str] = ()) -> None:
    """Refuse to mix new results into ``out`` holding earlier ones, unless ``force`` (then their files go).

    The rule of :func:`check_previous_run` (``held``: more names it would replace, which the caller
    removes itself: a sweep's point directories); the files removed are those of a run (:data:`RUN_FILES`), a
    replay (:data:`REPLAY_FILES`), a sweep's ``sweep.csv`` and the figures (``*.png``), except the files
    ``keep`` names (the recording a replay reads, and its sidecar)."""
    if not check_previous_run(out, force, held):
        return
    kept = [Path(k) for k in keep if Path(k).exists()]

    def remove(path: Path) -> None:
        if path.exists() and not any(same_file(path, k) for k in kept):
            path.unlink()

    for name in (*RUN_FILES, *REPLAY_FILES, "sweep.csv"):
        remove(out / name)
    for png in out.glob("*.png"):
        remove(png)


def same_file(a: str | Path, b: str | Path) -> bool:
    """Whether ``a`` and ``b`` name one file: the same resolved path, or one existing file under two names."""
    a, b = Path(a), Path(b)
    try:
        return a.resolve() == b.resolve() or (a.exists() and b.exists() and a.samefile(b))
    except OSError:
        return False


def event_counts(events: list[dict]) -> dict[str, int]:
    """How many events of each kind (``marker_lost``, ``saturation_start``, ``error`` ...)."""
    counts: dict[str, int] = {}
    for e in events:
        counts[e["kind"]] = counts.get(e["kind"], 0) + 1
    return counts


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary name beside ``path`` to write to; renamed onto ``path`` (``os.replace``) when the block ends.

    Readers see either the previous file or the complete new one, never a
    half-written file; if the block raises, the temporary file is removed.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (:func:`atomic_path`)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_json(path: Path, data: dict) -> None:
    """``data`` as indented JSON, written atomically."""
    write_text_atomic(path, json.dumps(jsonable(data), indent=2) + "\n")


def write_events(path: Path, events: list[dict]) -> None:
    """``events.csv``: ``t_s,kind,detail``, written atomically."""
    with atomic_path(path) as tmp, tmp.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["t_s", "kind", "detail"])
        for e in events:
            writer.writerow([format(e["t_s"], ".6f"), e["kind"], e.get("detail", "")])


def _write_config(out: Path, exp: Experiment, cfg: Any) -> None:
    write_text_atomic(out / "config.toml", dump_toml(
        to_mapping(cfg), header=f"vservo run {exp.name}: fully resolved configuration"))


def _realtime_factor(sim_s: float, wall_s: float) -> float | None:
    """Simulated over wall time, the compilation of the kernels left out (None for a run too short to time)."""
    return sim_s / wall_s if wall_s > 0 else None


def execute(exp: Experiment, cfg: Any, out_dir: str | Path, *, video: bool = False,
            uncertified: bool = False, progress: bool | None = None, plots: bool = True,
            echo: Callable[[str], None] = print) -> Outcome:
    """Run ``exp`` with ``cfg`` into ``out_dir`` and return the :class:`Outcome`.

    ``plots = False`` leaves out the figures (the metrics are still computed):
    for sweeps, where drawing them costs more than a short run.

    Exit codes: 0 success, 3 refused by the certificate (unless ``uncertified``),
    4 run-time fault.  Invalid configuration raises ParameterError before any
    file is written.  Unexpected exceptions are re-raised after the partial
    log and the summary are written.
    """
    try:
        setup: Setup = exp.build(cfg)
    except ConfigurationRefused as exc:  # refused while configuring: still say why, on disk
        out = prepare_out_dir(out_dir)
        _write_config(out, exp, cfg)
        refused = {"experiment": exp.name, "status": "refused", "error": str(exc), "certified": False,
                   "certificate": None if exc.certificate is None else exc.certificate.to_dict()}
        write_json(out / "summary.json", refused)
        echo(f"refused: {exc}; summary in {out}")
        return Outcome(EXIT_REFUSED, refused, out)
    out = prepare_out_dir(out_dir)
    _write_config(out, exp, cfg)
    cert = setup.certificate
    summary: dict[str, Any] = {
        "experiment": exp.name, "robot": setup.robot, "controller": setup.controller_name,
        "seed": setup.seed, "duration_s": setup.options.duration_s,
        "certified": None if cert is None else bool(cert.certified),
        "uncertified_run": bool(cert is not None and not cert.certified and uncertified),
        "certificate": None if cert is None else cert.to_dict(),
        "notes": list(setup.notes), **setup.extra,
    }
    from_log = video and setup.video is None and type(exp).log_video is not Experiment.log_video
    if video and setup.video is None and not from_log:
        summary["notes"].append("--video: no camera video is written (this run renders no camera images: "
                                "no camera, or camera.render = false)")
    for note in summary["notes"]:
        echo(f"note: {note}")
    if cert is not None and not cert.certified and not uncertified:
        summary.update(status="refused", error="the stability certificate refuses this configuration")
        write_json(out / "summary.json", summary)
        echo(str(cert))
        echo(f"refused: not certified (run with --uncertified to run anyway); summary in {out}")
        return Outcome(EXIT_REFUSED, summary, out)

    sink = setup.video(out) if (video and setup.video is not None) else None
    rng = np.random.default_rng(setup.seed)
    result = None
    try:
        with compile_timer() as jit:  # the first run after an install compiles the kernels
            result = run_loop(setup.plant, setup.controller, setup.sensor, setup.options, rng,
                              q0=setup.q0, qd0=setup.qd0, frame_sink=sink, label=exp.name)
        interrupt.begin_writing()  # a stop request from now on waits until the files are complete
    except ParameterError as exc:  # refused by the runner before the first tick
        if sink is not None:
            sink.close()
        summary.update(status="invalid", error=f"{type(exc).__name__}: {exc}")
        write_json(out / "summary.json", summary)
        raise
    except KeyboardInterrupt:  # arrived just after the loop ended: its result is complete, write it
        if result is None:
            raise
        interrupt.begin_writing()
    try:
        return _write_results(exp, cfg, setup, result, out, summary, sink, plots, jit.seconds, from_log)
    finally:
        interrupt.end_writing()


def _write_results(exp: Experiment, cfg: Any, setup: Setup, result: RunResult, out: Path,
                   summary: dict[str, Any], sink, plots: bool, compile_s: float, log_video: bool) -> Outcome:
    err = result.error
    summary.update(
        status="ok" if err is None else "fault",
        error=None if err is None else f"{type(err).__name__}: {err}",
        simulated_s=result.sim_s, wall_s=result.wall_s, compile_s=compile_s,
        realtime_factor=_realtime_factor(result.sim_s, result.wall_s - compile_s),
        control_ticks=result.control_ticks, frames=result.frames,
        invalid_frames=result.invalid_frames,
        saturated_fraction=result.saturated_ticks / max(result.control_ticks, 1),
        event_counts=event_counts(result.events), events=result.events)
    t_post = time.perf_counter()
    interrupted = isinstance(err, RunInterrupted)
    if interrupted and plots:
        summary["notes"].append("interrupted: the figures are left out (log.csv holds every tick up to the stop)")
    try:
        with atomic_path(out / "log.csv") as tmp:
            result.log.to_csv(tmp)
        write_events(out / "events.csv", result.events)
        files = [] if sink is None else sink.close()
        if result.log.n_rows > 1:
            summary.update(exp.metrics(cfg, setup, result))
            if plots and not interrupted:
                files += exp.plots(cfg, setup, result, out)
            if log_video:
                files += exp.log_video(cfg, setup, result, out) or []
        summary["files"] = sorted(str(Path(f).name) for f in files)
    except Exception as exc:  # noqa: BLE001 - the summary records it, then it propagates
        summary.update(status="fault", error=f"{type(exc).__name__} while writing results: {exc}")
        write_json(out / "summary.json", summary)
        raise
    summary["post_s"] = time.perf_counter() - t_post
    write_json(out / "summary.json", summary)
    if err is not None and not isinstance(err, VServoError):
        raise err
    # an error during the run is a run-time fault (exit 4), even one that means bad input when raised at
    # configure time (UnreachablePoint, a ParameterError): the configuration was accepted
    code = EXIT_FAULT if isinstance(err, ParameterError) else exit_code_for(err)
    return Outcome(code, summary, out, result)
