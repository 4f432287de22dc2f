"""The ``vservo`` command line.

Exit codes: 0 success; 2 invalid input (the message names the key or file,
the value and what is allowed; also a file that cannot be read or written);
3 refused by the stability certificate (a sweep: points refused, none
failed); 4 run-time fault (diverged, tracking lost past the policy's limit,
the safety region left, a singularity reached; a sweep: a point failed); 130
interrupted.  When the reader of the standard output leaves (``vservo ... |
head``), the rest of the output is dropped and the command ends as it would
have, with its own exit code; a broken pipe met anywhere else ends it with
141 (128 + SIGPIPE, the Unix convention).  Output paths (``--out``, ``--json``) and every input are checked
before any simulation starts.  The fault policies are listed in
:mod:`experiments.config`.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

from vsbase.errors import ConfigurationRefused, ParameterError, VServoError, exit_code_for
from vsbase.params import check_frame_rate
from vservo import console, interrupt
from vservo import experiment as registry
from vservo.session import (
    EXIT_FAULT,
    EXIT_INTERRUPTED,
    EXIT_INVALID,
    EXIT_OK,
    EXIT_REFUSED,
    check_output_file,
    clear_previous_run,
    default_out_dir,
    execute,
    prepare_out_dir,
    remove_if_empty,
)

EPILOG = """\
examples:
  vservo list
  vservo run square                          # the default experiment (seed 001)
  vservo run square --set controller.k3=0 --set camera.fps=250
  vservo check square --set camera.latency_frames=3
  vservo run circle --set trajectory.period_s=8 --video
  vservo run square --video --set duration_s=3 --out runs/recorded
  vservo calibrate runs/recorded/camera_raw.avi runs/recorded/log.csv --out cam.toml
  vservo replay runs/recorded/camera_raw.avi --config cam.toml --out runs/replay
  vservo sweep square --grid controller.k3=0,5.73e-8 --grid camera.fps=250,500
exit codes: 0 ok, 2 invalid input, 3 refused by the stability certificate, 4 run-time fault
  (tracking lost, safety region left, diverged), 130 interrupted (Ctrl-C; the log up to then is kept)
"""


#: the ``--set`` examples each subcommand's help shows: keys that command has (tests/test_readme_commands.py)
SET_EXAMPLES = {
    "run": "controller.k3=0, camera.fps=100",                          # of the square (the default experiment)
    "check": "controller.k3=0, camera.fps=100",
    "replay": "tracker.threshold_mode=otsu, controller.robot=three_rrr",
    "calibrate": "tracker.threshold_mode=otsu",
    "sweep": "duration_s=3, seed=2",                                   # keys every experiment has
}


def _add_config_args(p: argparse.ArgumentParser, command: str) -> None:
    p.add_argument("--config", metavar="FILE.toml", help="TOML file of configuration values "
                   "(tables as in the run's config.toml)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help=f"override one configuration key, dotted ({SET_EXAMPLES[command]}); repeatable")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vservo", description="A camera-in-the-loop visual-servoing lab: run the seed papers' "
        "experiments (IBVS-PID on a 3-RRR or five-bar, computed torque on the five-bar), check "
        "stability certificates, replay recorded video.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    sub.add_parser("list", help="the experiments, robots and controllers, and what each does")

    p = sub.add_parser("run", help="run an experiment and write its results directory",
                       description="Run an experiment: writes config.toml, summary.json, log.csv, "
                       "events.csv and figures into --out.")
    p.add_argument("name", help="experiment name (see `vservo list`)")
    p.add_argument("--out", metavar="DIR", help="results directory (default runs/<name>-<timestamp>/)")
    _add_config_args(p, "run")
    p.add_argument("--video", action="store_true", help="also write camera.mp4 of what the controller saw")
    p.add_argument("--uncertified", action="store_true",
                   help="run even if the stability certificate refuses the configuration "
                        "(the summary flags the run)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--no-plots", action="store_true", help="leave out the figures (metrics are still computed)")
    p.add_argument("--force", action="store_true",
                   help="replace an earlier run in --out (otherwise such a directory is refused)")

    p = sub.add_parser("check", help="print the stability certificate only (no simulation)")
    p.add_argument("name", help="experiment name")
    _add_config_args(p, "check")

    p = sub.add_parser("replay", help="recorded frames through the tracker (and the controller, open loop)",
                       description="Track a video file or an image folder; writes features.csv "
                       "(frame,t_s,u_px,v_px,valid) and summary.json, and the torques the controller "
                       "would command.")
    p.add_argument("source", help="video file (.avi, .mp4, ...) or folder of images")
    p.add_argument("--out", metavar="DIR", help="results directory (default runs/replay-<timestamp>/)")
    p.add_argument("--fps", type=float, help="frame rate [1/s] when the source has none")
    p.add_argument("--max-frames", type=int, metavar="N",
                   help="stop after N frames (needed for a live device index such as 0)")
    _add_config_args(p, "replay")
    p.add_argument("--force", action="store_true",
                   help="replace an earlier run in --out (otherwise such a directory is refused)")

    p = sub.add_parser("calibrate", help="fit the planar camera (h, θ, handedness, offset) from a recording "
                       "and the robot's joint log; writes a TOML for --config",
                       description="Pair each valid frame of RECORDING (video, or features.csv of `vservo replay`) "
                       "with the end-effector position of JOINT_LOG (t_s and x_m,y_m, or q1..qn with --robot) at "
                       "its capture time, fit X_i = h R(θ) F (X − O) + C_i robustly, print it with its residuals "
                       "and write it as TOML (refused with exit 2 when the fit is poor).")
    p.add_argument("recording", help="video file or features.csv")
    p.add_argument("joint_log", help="CSV with t_s and x_m,y_m or q1..qn (a run's log.csv has both)")
    p.add_argument("--out", default="camera_calibration.toml", metavar="FILE.toml",
                   help="where to write the calibration (default camera_calibration.toml)")
    p.add_argument("--robot", choices=("three_rrr", "five_bar"),
                   help="take the position from the encoder angles q1..qn by this robot's forward kinematics")
    p.add_argument("--time-offset-s", type=float, default=0.0, metavar="S",
                   help="added to the frames' timestamps to put them on the joint log's clock [s]")
    p.add_argument("--threshold-px", type=float, default=1.0, metavar="PX",
                   help="RANSAC inlier distance [px] (default 1)")
    p.add_argument("--fps", type=float, help="frame rate [1/s] when the video has none")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="tracker.KEY=VALUE",
                   help=f"tracker setting for a video ({SET_EXAMPLES['calibrate']}); repeatable")

    p = sub.add_parser("sweep", help="run a grid of configurations in parallel, one directory per point",
                       description="Run the Cartesian product of --grid values; writes one run directory "
                       "per point and sweep.csv (grid values, state, status, metrics) into --out. A failing "
                       "point is recorded and the sweep goes on. Exit 4 if any point failed, else 3 if any was "
                       "refused by the certificate; Ctrl-C stops the sweep (rows finished / interrupted / "
                       "not run) with exit 130.")
    p.add_argument("name", help="experiment name")
    p.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="values of one configuration key; repeat for more axes")
    _add_config_args(p, "sweep")
    p.add_argument("--workers", type=int, metavar="N", help="worker processes (default: all cores)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on a Dask distributed cluster at ADDRESS instead (needs dask[distributed])")
    p.add_argument("--out", metavar="DIR", help="sweep directory (default runs/sweep-<name>-<timestamp>/)")
    p.add_argument("--uncertified", action="store_true", help="run points the certificate refuses")
    p.add_argument("--no-plots", action="store_true",
                   help="no figures in the point directories (faster: drawing them costs more than a short run)")
    p.add_argument("--force", action="store_true",
                   help="replace an earlier run in --out (otherwise such a directory is refused)")

    p = sub.add_parser("bench", help="measure speed: real-time factors and per-update costs")
    p.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    p.add_argument("--quick", action="store_true", help="fewer repeats (rougher figures)")
    return parser


def _cmd_list(args) -> int:
    exps = registry.available()
    width = max((len(n) for n in exps), default=0)
    for name, exp in exps.items():
        print(f"{name:<{width}}  {exp.description}")
    for name, reason in registry.broken().items():
        print(f"{name:<{width}}  (unavailable: {reason})")
    from vservo import registry as components
    robots_, laws = components.robots(), components.controllers()
    width = max((len(n) for n in (*robots_, *laws)), default=0)
    print("\nrobots (robot.kind):")
    for name, entry in robots_.items():
        print(f"  {name:<{width}}  {entry.description}")
    print("\ncontrollers (controller.law):")
    for name, comp in laws.items():
        print(f"  {name:<{width}}  [{comp.inputs}] {comp.description}")
    for name, reason in components.broken().items():
        print(f"  {name}  (unavailable: {reason})")
    return EXIT_OK


def _results_dir(arg: str | None, name: str) -> tuple[Path, bool]:
    """The results directory, created before any work (exit 2 at once if it cannot be); and whether it is new.

    Without ``--out``: a new, unique ``runs/<name>-<timestamp>/`` (never shared by two runs)."""
    if arg is None:
        return default_out_dir(name), True
    out = Path(arg)
    existed = out.exists()
    prepare_out_dir(out)
    return out, not existed


def _cmd_run(args) -> int:
    exp = registry.get(args.name)
    if hasattr(exp, "replay"):
        raise ParameterError(f"{exp.name} is not a closed-loop run: use `vservo {exp.name} SOURCE`")
    cfg = exp.resolve_config(args.config, args.sets)
    out, created = _results_dir(args.out, exp.name)
    try:
        clear_previous_run(out, args.force)
        with interrupt.sigint_guard(), interrupt.guarded():
            outcome = execute(exp, cfg, out, video=args.video, uncertified=args.uncertified,
                              progress=False if args.quiet else None, plots=not args.no_plots)
            late_stop = interrupt.requested()
    except BaseException:  # refused before writing anything: no empty directory left behind
        if created:
            remove_if_empty(out)
        raise
    s = outcome.summary
    if outcome.exit_code == EXIT_REFUSED:
        return EXIT_REFUSED
    print(f"results in {outcome.out_dir}")
    print("\n".join(console.summary_lines(s)))
    if s.get("error"):
        print(f"run-time fault: {s['error']}", file=sys.stderr)
    if late_stop and outcome.exit_code != EXIT_INTERRUPTED:
        print("vservo: interrupted while writing the results (they are complete)", file=sys.stderr)
        return EXIT_INTERRUPTED
    return outcome.exit_code


def _cmd_check(args) -> int:
    exp = registry.get(args.name)
    cfg = exp.resolve_config(args.config, args.sets)
    cert = exp.certificate(cfg)
    if cert is None:
        print(f"{exp.name}: this experiment has no stability certificate")
        return EXIT_OK
    print(str(cert))
    return EXIT_OK if cert.certified else EXIT_REFUSED


def _cmd_replay(args) -> int:
    exp = registry.get("replay")
    if args.max_frames is not None and args.max_frames < 1:
        raise ParameterError(f"--max-frames = {args.max_frames} is not allowed: expected an integer >= 1")
    if args.fps is not None:
        check_frame_rate("--fps", args.fps)
    sets = list(args.sets) + [f"source={args.source}"] + ([f"fps={args.fps!r}"] if args.fps is not None else [])
    sets += [f"max_frames={args.max_frames}"] if args.max_frames is not None else []
    cfg = exp.resolve_config(args.config, sets)
    out, created = _results_dir(args.out, "replay")
    try:
        with interrupt.sigint_guard(), interrupt.guarded():
            summary = exp.replay(cfg, out, force=args.force)
            late_stop = interrupt.requested()
    except BaseException:
        if created:
            remove_if_empty(out)
        raise
    print(f"results in {out}")
    print("\n".join(console.summary_lines(summary, summary.get("headline", []))))
    for w in summary.get("warnings", []):
        print(f"vservo: warning: {w}", file=sys.stderr)
    if late_stop:
        print("vservo: interrupted while writing the results (they are complete)", file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_OK


def _cmd_calibrate(args) -> int:
    from experiments.calibrate import main
    return main(args)


def _cmd_sweep(args) -> int:
    from vservo.sweep import key_metrics, sweep

    if args.workers is not None and args.workers < 1:
        raise ParameterError(f"--workers = {args.workers} is not allowed: expected an integer >= 1")
    out, created = _results_dir(args.out, f"sweep-{args.name}")
    try:
        rows = sweep(args.name, args.grid, out, sets=args.sets, config_file=args.config,
                     workers=args.workers, scheduler=args.scheduler, uncertified=args.uncertified,
                     plots=not args.no_plots, force=args.force)
    except BaseException:
        if created:
            remove_if_empty(out)
        raise
    done = [r for r in rows if r["state"] == "finished"]
    failed = [r for r in done if r.get("exit_code") not in (0, 3)]
    refused = sum(r.get("exit_code") == 3 for r in done)
    stopped = len(rows) - len(done)
    text = f"{len(rows)} points: {len(failed)} failed, {refused} refused by the certificate"
    if stopped:
        n_int = sum(r["state"] == "interrupted" for r in rows)
        text += f"; interrupted: {len(done)} finished, {n_int} interrupted, {stopped - n_int} not run"
    grid_keys = [item.split("=", 1)[0].strip() for item in args.grid]
    print("\n".join(console.table(rows, ["point", *grid_keys, "exit_code", "state", *key_metrics(rows)[:4]],
                                  raw=grid_keys)))
    print(f"{text}; table in {out / 'sweep.csv'}")
    for r in failed:
        print(f"  point {r['point']} ({r['dir']}): {r.get('error')}")
    if stopped:
        return EXIT_INTERRUPTED
    return EXIT_FAULT if failed else EXIT_REFUSED if refused else EXIT_OK


def _cmd_bench(args) -> int:
    if args.json is not None:
        check_output_file(args.json, "--json")  # before importing (and running) anything heavy
    from experiments.benchmarks import suite
    suite.main(json_path=args.json, quick=args.quick)  # checks --json before measuring anything
    return EXIT_OK


#: the exit code of a command stopped by a broken pipe (128 + SIGPIPE, as if the signal had ended it)
EXIT_BROKEN_PIPE = 128 + getattr(signal, "SIGPIPE", 13)


def _silence_stdout(stream) -> None:
    """Send what is still to be written to ``stream``'s file descriptor to /dev/null (its reader has left)."""
    with contextlib.suppress(OSError, ValueError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, stream.fileno())
        os.close(devnull)


class _StdoutGuard:
    """``sys.stdout`` while a command runs: once the reader has left (a broken pipe), the rest of the
    output is dropped and the command goes on to its own exit code (its files complete)."""

    def __init__(self, stream):
        self._stream = stream
        self.broken = False

    def _broke(self) -> None:
        self.broken = True
        _silence_stdout(self._stream)

    def write(self, text: str) -> int:
        if not self.broken:
            try:
                return self._stream.write(text)
            except BrokenPipeError:
                self._broke()
        return len(text)

    def flush(self) -> None:
        if not self.broken:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._broke()

    def __getattr__(self, name):
        return getattr(self._stream, name)


COMMANDS = {"list": _cmd_list, "run": _cmd_run, "check": _cmd_check, "replay": _cmd_replay,
            "calibrate": _cmd_calibrate, "sweep": _cmd_sweep, "bench": _cmd_bench}


def main(argv: Sequence[str] | None = None) -> int:
    stdout = sys.stdout
    sys.stdout = guard = _StdoutGuard(stdout)
    try:
        parser = build_parser()
        args = parser.parse_args(argv)  # --help, a usage error: SystemExit, their output guarded too
        if args.command is None:
            parser.print_help()
            return EXIT_INVALID
        return COMMANDS[args.command](args)
    except VServoError as exc:
        what = ("refused: " if isinstance(exc, ConfigurationRefused) else "error: " if isinstance(exc, ParameterError)
                else f"run-time fault: {type(exc).__name__}: ")
        print(f"vservo: {what}{exc}", file=sys.stderr)
        return exit_code_for(exc)
    except BrokenPipeError:  # a pipe broken outside the guarded standard output: the Unix convention
        _silence_stdout(stdout)
        return EXIT_BROKEN_PIPE
    except OSError as exc:  # a file we were told to read or write: name it, no traceback
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"vservo: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_INVALID
    except KeyboardInterrupt:
        print("vservo: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        guard.flush()  # a reader that left is found here, not at the interpreter's exit
        sys.stdout = stdout


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
