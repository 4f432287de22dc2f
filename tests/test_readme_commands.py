"""Every ``vservo`` command the README or ``vservo --help`` shows runs as its line says.

Commands are taken from the README's code blocks and from the CLI's epilog.
A line's trailing comment may state its outcome: ``# exit 3`` (or ``refused``)
and ``# writes FILE ...``; otherwise the command must exit 0 and, for ``run``,
write its summary, log and configuration (and the videos with ``--video``).
Long runs are shortened with ``--set duration_s=...`` and sweeps and benchmarks
take their fast variants; every flag of the line is kept.  The commands run in
one scratch folder, in the order shown, runs before the replays that read
their recordings.
"""

from __future__ import annotations

import glob
import json
import re
import shlex
from pathlib import Path

import pytest

from vservo.cli import EPILOG, main

ROOT = Path(__file__).resolve().parent.parent
FAST_S = "0.6"


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    out = []
    for lang, block in re.findall(r"```(\w*)\n(.*?)```", text, re.S):
        if lang not in ("", "bash", "sh", "console"):   # ```text blocks hold usage, not commands
            continue
        for line in block.splitlines():
            line = line.strip()
            if line.startswith("vservo "):
                out.append(line)
            elif "&& vservo " in line:                       # the install-and-run line
                out.append("vservo " + line.split("&& vservo ", 1)[1])
    return out


def _epilog_commands() -> list[str]:
    return [ln.strip() for ln in EPILOG.splitlines() if ln.strip().startswith("vservo ")]


def _is_synopsis(cmd: str) -> bool:
    """A usage line (``vservo run NAME [--out DIR] ...``), not a command to run."""
    words = shlex.split(cmd, comments=True)
    return any(w.startswith("[") or (w.isupper() and len(w) > 1) or "…" in w or "..." in w for w in words)


COMMANDS = list(dict.fromkeys(c for c in _readme_commands() + _epilog_commands() if not _is_synopsis(c)))


def _expected(cmd: str) -> tuple[int, list[str]]:
    comment = cmd.split("#", 1)[1] if "#" in cmd else ""
    m = re.search(r"exit (\d+)", comment)
    code = int(m.group(1)) if m else (3 if "refused" in comment else 0)
    files = re.findall(r"writes ([\w./-]+)", comment)
    return code, files


def _fast(words: list[str]) -> list[str]:
    """The same command with the same flags, shorter: a run of FAST_S seconds, a quick bench."""
    sub = words[0]
    out = list(words)
    if sub in ("run", "sweep") and not any(w.startswith("duration_s=") for w in words):
        out += ["--set", f"duration_s={FAST_S}"]
    if sub == "run" and "--quiet" not in words:
        out += ["--quiet"]
    if sub == "sweep":
        out += ["--no-plots"] if "--no-plots" not in words else []
    if sub == "bench" and "--quick" not in words:
        out += ["--quick"]
    return out


def _order(cmd: str) -> int:
    sub = shlex.split(cmd, comments=True)[1]
    return {"run": 0, "check": 1, "list": 1, "sweep": 2, "calibrate": 3, "replay": 4, "bench": 5}.get(sub, 1)


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    return tmp_path_factory.mktemp("readme")


@pytest.mark.parametrize("cmd", sorted(COMMANDS, key=_order), ids=lambda c: c[:80])
def test_command_runs_as_its_line_says(cmd, scratch, monkeypatch, capsys):
    monkeypatch.chdir(scratch)
    code, files = _expected(cmd)
    words = [w for w in shlex.split(cmd, comments=True)[1:]]
    words = [sorted(glob.glob(w))[-1] if any(c in w for c in "*?") and glob.glob(w) else w for w in words]
    args = _fast(words)
    rc = main(args)
    printed = capsys.readouterr()
    assert rc == code, printed
    if words[0] == "run" and code == 0:
        out = scratch / re.search(r"results in (\S+)", printed.out).group(1)
        summary = json.loads((out / "summary.json").read_text())
        assert summary["status"] == "ok"
        expected = {"summary.json", "log.csv", "config.toml", *summary["files"]}
        if "--video" in words:
            assert "camera.mp4" in summary["files"]
        for name in expected:
            assert (out / name).is_file(), name
    for name in files:
        assert glob.glob(str(scratch / "**" / name), recursive=True), f"{cmd}: no {name} written"


def test_the_commands_were_found():
    subs = {shlex.split(c, comments=True)[1] for c in COMMANDS}
    assert {"run", "check", "sweep", "replay", "list"} <= subs, subs


def _set_help_examples() -> dict[str, list[str]]:
    """Each subcommand's ``--set`` help examples, as ``vservo SUB --help`` prints them."""
    from vservo.cli import build_parser

    subs = next(a for a in build_parser()._actions if a.dest == "command").choices
    out = {}
    for name, sub in subs.items():
        for action in sub._actions:
            if action.dest == "sets":
                inside = re.search(r"\(([^)]*)\)", action.help).group(1)
                out[name] = [item.strip() for item in inside.split(",")]
    return out


def test_the_set_examples_of_the_help_are_keys_of_their_command():
    from camera import TrackerParams
    from vsbase.params import from_mapping, parse_assignment
    from vservo import experiment as registry

    examples = _set_help_examples()
    assert set(examples) == {"run", "check", "replay", "calibrate", "sweep"}
    for item in examples["run"] + examples["check"]:                  # `vservo run square --set ...`
        registry.get("square").resolve_config(None, [item])
    for item in examples["replay"]:
        registry.get("replay").resolve_config(None, [item, "source=clip.avi"])
    for item in examples["calibrate"]:                                 # as experiments/calibrate.py reads them
        key, value = parse_assignment(item)
        assert key.startswith("tracker.")
        from_mapping(TrackerParams, {key.removeprefix("tracker."): value})
    for exp in registry.available().values():                          # a sweep of any closed-loop experiment
        if not hasattr(exp, "replay"):
            for item in examples["sweep"]:
                exp.resolve_config(None, [item])
