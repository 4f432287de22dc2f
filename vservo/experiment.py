"""What an experiment is to the lab: a configuration type, a builder and its metrics.

An experiment (in the ``experiments`` package, or a user's own) subclasses
:class:`Experiment` and is found by the CLI through the ``vservo.experiments``
entry-point group (or :func:`register` for one defined in a script).  The
generic work — resolving the configuration, the certificate gate, running the
loop, writing the run directory — lives in :mod:`vservo.session`.
"""

from __future__ import annotations

import abc
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from vsbase.errors import ParameterError, VServoError
from vsbase.params import from_mapping, load_toml, override, parse_assignment
from vservo.contracts import Controller, Measurement, Plant, Sensor
from vservo.loop import LoopOptions, RunResult

__all__ = [
    "CertificateLike", "FrameSinkFactory", "ClosableSink", "Setup", "Experiment", "register", "broken", "available",
    "get"
]


class CertificateLike(Protocol):
    """What the session needs of a stability certificate."""

    certified: bool

    def to_dict(self) -> dict: ...


class FrameSinkFactory(Protocol):
    """Opens a video of what the controller saw; the sink is called per frame and closed at the end."""

    def __call__(self, out_dir: Path) -> ClosableSink: ...


class ClosableSink(Protocol):
    def __call__(self, m: Measurement, p_WE: np.ndarray) -> None: ...

    def close(self) -> list[Path]: ...


@dataclass
class Setup:
    """Everything an experiment builds from its configuration for one run."""

    plant: Plant
    controller: Controller
    sensor: Sensor | None
    options: LoopOptions
    seed: int
    robot: str
    controller_name: str
    q0: np.ndarray | None = None
    qd0: np.ndarray | None = None
    certificate: CertificateLike | None = None
    notes: list[str] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)
    video: FrameSinkFactory | None = None


class Experiment(abc.ABC):
    """An experiment: ``build`` a :class:`Setup` from a config, then ``metrics`` and ``plots``."""

    name: str = ""
    description: str = ""
    config_cls: type = type(None)

    def default_config(self) -> Any:
        return self.config_cls()

    def resolve_config(self, config_file: str | Path | None = None,
                       assignments: list[str] | tuple[str, ...] = ()) -> Any:
        """Defaults, then the TOML file, then ``--set key=value`` items (validated at each step).

        Errors are ParameterError naming the dotted key (and the file, for the
        TOML file's values), with the closest valid key for an unknown one.
        """
        table = load_toml(config_file) if config_file is not None else {}
        sets = dict(parse_assignment(a) for a in assignments)  # a key given twice: the last wins
        cls = self.config_class(table, sets)
        cfg = self.default_config() if cls is self.config_cls else cls()
        if config_file is not None:
            try:
                cfg = from_mapping(cls, table, base=cfg)
            except ParameterError as exc:
                raise type(exc)(f"config file {str(config_file)!r}: {exc}") from None
        return self.finalize(override(cfg, sets) if sets else cfg)

    def config_class(self, table: Mapping[str, Any], sets: Mapping[str, str]) -> type:
        """The configuration type for the TOML ``table`` and ``--set`` items (default: ``config_cls``).

        An experiment whose tables depend on a chosen component (``robot.kind``,
        ``controller.law``: :func:`vservo.registry.config_class`) returns the type for that choice.
        """
        return self.config_cls

    def finalize(self, cfg: Any) -> Any:
        """Fill the values that depend on others (e.g. gains chosen by a start mode); default: as is."""
        return cfg

    @abc.abstractmethod
    def build(self, cfg: Any) -> Setup:
        """Plant, controller, camera, options and certificate for ``cfg``."""

    def certificate(self, cfg: Any) -> CertificateLike | None:
        """The stability certificate only (``vservo check``); default: build and take it."""
        return self.build(cfg).certificate

    def metrics(self, cfg: Any, setup: Setup, result: RunResult) -> dict[str, Any]:
        return {}

    def plots(self, cfg: Any, setup: Setup, result: RunResult, out_dir: Path) -> list[Path]:
        return []

    def log_video(self, cfg: Any, setup: Setup, result: RunResult, out_dir: Path) -> list[Path] | None:
        """For ``--video`` on a run with no camera in the loop: a video drawn from the log, or None.

        Experiments whose :class:`Setup` has a ``video`` sink record what the
        controller saw instead; this hook is for the others (the computed-torque circle).
        """
        return None


_REGISTRY: dict[str, Experiment] = {}
_BROKEN: dict[str, str] = {}  # entry points that failed to load: name -> reason


def register(experiment: Experiment) -> Experiment:
    """Make an experiment known to :func:`get` and the CLI (overrides one of the same name)."""
    _REGISTRY[experiment.name] = experiment
    return experiment


def _load_entry_points() -> None:
    for ep in entry_points(group="vservo.experiments"):
        if ep.name in _REGISTRY or ep.name in _BROKEN:
            continue
        try:
            obj = ep.load()
            _REGISTRY[ep.name] = obj() if isinstance(obj, type) else obj
        except Exception as exc:  # noqa: BLE001 - one broken plugin must not hide the others
            _BROKEN[ep.name] = f"{ep.value} failed to load: {type(exc).__name__}: {exc}"


def broken() -> dict[str, str]:
    """Experiments whose entry point failed to load, with the reason."""
    _load_entry_points()
    return dict(_BROKEN)


def available() -> dict[str, Experiment]:
    """Every known experiment by name (entry points and :func:`register`)."""
    _load_entry_points()
    return dict(sorted(_REGISTRY.items()))


def get(name: str) -> Experiment:
    """The experiment called ``name``, or ParameterError listing the known ones."""
    exps = available()
    if name in _BROKEN and name not in exps:
        raise VServoError(f"experiment {name!r} cannot be used: {_BROKEN[name]}")
    if name not in exps:
        import difflib
        close = difflib.get_close_matches(name, list(exps), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ParameterError(f"experiment {name!r} is unknown{hint} (known: {', '.join(exps) or 'none'})")
    return exps[name]


