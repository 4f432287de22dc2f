"""Robots and controllers as registered components, found by name.

Components are found through the entry-point groups ``vservo.robots`` and
``vservo.controllers`` (as experiments are through ``vservo.experiments``), or
registered in code with :func:`register_robot` / :func:`register_controller`.
A package of your own adds one with one module and one line of its
``pyproject.toml``::

    [project.entry-points."vservo.robots"]
    two_link = "my_arm:two_link"          # a factory: params -> RobotModel

    [project.entry-points."vservo.controllers"]
    cartesian_pd = "my_pd:CartesianPD"    # a ControllerComponent (class or instance)

The experiments choose them from the configuration: ``robot.kind`` names the
robot (its parameter set is the ``model`` table), ``controller.law`` the
controller (its configuration is the ``controller`` table):
:func:`config_class` builds the configuration type for that choice.

A robot entry point names a factory ``f(params=None) -> RobotModel``
(:class:`vservo.contracts.RobotModel`): called without arguments it builds the
default model, whose ``params`` dataclass type becomes the ``model`` table.  A
controller entry point names a :class:`ControllerComponent`.
"""

from __future__ import annotations

import dataclasses
import difflib
import inspect
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import Any

from vsbase.errors import ParameterError, VServoError
from vservo.contracts import Controller, RobotModel

__all__ = ["RobotEntry", "ControllerComponent", "ControlContext", "INPUTS", "register_robot",
           "register_controller", "robots", "controllers", "robot", "controller", "broken", "config_class"]

#: what a controller reads: image ``features`` from a camera, or a desired ``joints`` motion
INPUTS = ("features", "joints")


@dataclass(frozen=True)
class ControlContext:
    """What an experiment gives a controller component to build a law from.

    Attributes
    ----------
    model : RobotModel
    control_dt_s : float
        Control period [s].
    tau_max_Nm : tuple of float
        Actuator limits [N·m] of the plant (n_active,).
    duration_s : float
        Length of the run [s].
    frame_period_s, latency_s : float
        Camera frame period and capture-to-controller delay [s] (``features`` laws).
    schedule : vservo.timing.Schedule
        The runner's timing (ticks of the frames, exposure samples, arrivals), for a certificate.
    camera_estimate, true_camera : vsbase.planar.PlanarCamera
        The controller's estimate of the planar camera, and the true one (``features``).
    reference : object
        Image reference with ``xy(t_s) -> (u*, v*)`` [px] (``features``).
    region_W_m : ndarray, shape (k, 2)
        Plane points [m] the reference covers (for a certificate).
    desired : object
        Desired joint motion with ``at(t_s) -> (q, qd, qdd)`` (``joints`` laws).
    """

    model: RobotModel
    control_dt_s: float
    tau_max_Nm: tuple[float, ...]
    duration_s: float = 0.0
    frame_period_s: float | None = None
    latency_s: float = 0.0
    schedule: Any = None
    camera_estimate: Any = None
    true_camera: Any = None
    reference: Any = None
    region_W_m: Any = None
    desired: Any = None


class ControllerComponent:
    """A control law as a registered component: its configuration table and how to build it.

    Subclass it, set ``name``, ``description``, ``inputs`` (one of :data:`INPUTS`)
    and ``config_cls`` (a frozen, validated dataclass: the ``controller`` table,
    without ``law``, which is added), and implement :meth:`build`.  A law with a
    stability certificate returns it from :meth:`certificate`.
    """

    name: str = ""
    description: str = ""
    inputs: str = "features"
    config_cls: type = type(None)

    def build(self, cfg: Any, ctx: ControlContext) -> Controller:
        """The controller for the table ``cfg`` (:class:`vservo.contracts.Controller`)."""
        raise NotImplementedError(f"controller component {self.name!r} does not implement build")

    def certificate(self, cfg: Any, ctx: ControlContext) -> Any:
        """The stability certificate of this law in ``ctx`` (``certified``, ``to_dict()``), or None."""
        return None

    def notes(self, cfg: Any, ctx: ControlContext) -> list[str]:
        """Remarks for the run's summary (printed before the run)."""
        return []

    def summary(self, cfg: Any, ctx: ControlContext) -> dict[str, Any]:
        """Extra summary fields of this law."""
        return {}


@dataclass(frozen=True)
class RobotEntry:
    """A registered robot: ``factory(params=None) -> RobotModel``."""

    name: str
    factory: Callable[..., RobotModel]

    @property
    def description(self) -> str:
        doc = inspect.getdoc(self.factory) or ""
        return doc.splitlines()[0] if doc else ""

    @property
    def params_cls(self) -> type:
        """The type of the default model's ``params`` (the ``model`` table)."""
        return type(self.factory().params)

    def model(self, params: Any = None) -> RobotModel:
        """The model of ``params`` (the defaults when None)."""
        return self.factory() if params is None else self.factory(params)


class _Group:
    """One entry-point group: loaded once, plus what :meth:`register` adds."""

    def __init__(self, group: str, what: str, wrap: Callable[[str, Any], Any]):
        self.group, self.what, self.wrap = group, what, wrap
        self.items: dict[str, Any] = {}
        self.broken: dict[str, str] = {}
        self.loaded = False

    def register(self, name: str, obj: Any) -> Any:
        self.items[name] = self.wrap(name, obj)
        return obj

    def load(self) -> None:
        if self.loaded:
            return
        self.loaded = True
        for name, value, load in _entry_points(self.group):
            if name in self.items or name in self.broken:
                continue
            try:
                self.items[name] = self.wrap(name, load())
            except Exception as exc:  # noqa: BLE001 - one broken plugin must not hide the others
                self.broken[name] = f"{value} failed to load: {type(exc).__name__}: {exc}"

    def available(self) -> dict[str, Any]:
        self.load()
        return dict(sorted(self.items.items()))

    def get(self, name: str, key: str) -> Any:
        items = self.available()
        if name in self.broken and name not in items:
            raise VServoError(f"{key} = {name!r}: {self.what} {name!r} cannot be used: {self.broken[name]}")
        if name not in items:
            close = difflib.get_close_matches(str(name), list(items), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ParameterError(f"{key} = {name!r} is not allowed: no {self.what} of that name{hint} "
                                 f"(registered: {', '.join(items) or 'none'})")
        return items[name]


def _entry_points(group: str) -> list[tuple[str, str, Callable[[], Any]]]:
    return [(ep.name, ep.value, ep.load) for ep in entry_points(group=group)]


def _robot_entry(name: str, obj: Any) -> RobotEntry:
    if not callable(obj):
        raise ParameterError(f"robot {name!r}: {obj!r} is not allowed: expected a factory params -> RobotModel")
    return RobotEntry(name, obj)


def _controller_entry(name: str, obj: Any) -> ControllerComponent:
    comp = obj() if isinstance(obj, type) else obj
    for member in ("build", "config_cls", "inputs"):
        if not hasattr(comp, member):
            raise ParameterError(f"controller {name!r}: {comp!r} has no {member}: expected a ControllerComponent")
    if comp.inputs not in INPUTS:
        raise ParameterError(f"controller {name!r}: inputs = {comp.inputs!r} is not allowed: expected one of "
                             f"{', '.join(INPUTS)}")
    if not getattr(comp, "name", ""):
        comp.name = name
    return comp


_ROBOTS = _Group("vservo.robots", "robot", _robot_entry)
_CONTROLLERS = _Group("vservo.controllers", "controller", _controller_entry)


def register_robot(name: str, factory: Callable[..., RobotModel]) -> Callable[..., RobotModel]:
    """Make the robot ``factory`` known as ``name`` (overrides an entry point of the same name)."""
    return _ROBOTS.register(name, factory)


def register_controller(component: ControllerComponent | type) -> ControllerComponent:
    """Make a controller component known by its ``name`` (overrides an entry point of the same name)."""
    comp = _controller_entry(getattr(component, "name", ""), component)
    _CONTROLLERS.items[comp.name] = comp
    return comp


def robots() -> dict[str, RobotEntry]:
    """Every registered robot by name."""
    return _ROBOTS.available()


def controllers(inputs: str | None = None) -> dict[str, ControllerComponent]:
    """Every registered controller by name (only those reading ``inputs``, if given)."""
    return {n: c for n, c in _CONTROLLERS.available().items() if inputs is None or c.inputs == inputs}


def robot(name: str, key: str = "robot.kind") -> RobotEntry:
    """The robot called ``name``; ParameterError naming ``key`` and the registered ones otherwise."""
    return _ROBOTS.get(name, key)


def controller(name: str, key: str = "controller.law", inputs: str | None = None) -> ControllerComponent:
    """The controller called ``name`` (reading ``inputs``, if given); ParameterError naming ``key`` otherwise."""
    comp = _CONTROLLERS.get(name, key)
    if inputs is not None and comp.inputs != inputs:
        fits = ", ".join(controllers(inputs)) or "none"
        raise ParameterError(f"{key} = {name!r} is not allowed here: that law reads {comp.inputs}, this "
                             f"experiment gives {inputs} (laws that fit: {fits})")
    return comp


def broken() -> dict[str, str]:
    """Robots and controllers whose entry point failed to load (``"robot two_link"`` → reason)."""
    _ROBOTS.load()
    _CONTROLLERS.load()
    return {**{f"robot {n}": r for n, r in _ROBOTS.broken.items()},
            **{f"controller {n}": r for n, r in _CONTROLLERS.broken.items()}}


# ------------------------------------------------------------------------------------- configuration types
_CLASSES: dict[tuple, type] = {}


def _with_law(cls: type, law: str) -> type:
    """``cls`` with a leading-default ``law`` field (the ``controller`` table of law ``law``)."""
    if "law" in {f.name for f in dataclasses.fields(cls)}:
        return cls
    key = ("law", cls, law)
    if key not in _CLASSES:
        _CLASSES[key] = dataclasses.make_dataclass(
            cls.__name__, [("law", str, dataclasses.field(default=law))], bases=(cls,), frozen=True,
            namespace={"__doc__": cls.__doc__, "__module__": cls.__module__})
    return _CLASSES[key]


def _chosen(table: Mapping, sets: Mapping, key: str, default: str) -> str:
    if key in sets:
        return str(sets[key])
    node: Any = table
    for part in key.split("."):
        node = node.get(part) if isinstance(node, Mapping) else None
    return default if node is None else str(node)


def config_class(base: type, table: Mapping, sets: Mapping, *, inputs: str,
                 fields: Sequence[str] = ("robot", "model", "controller")) -> type:
    """The configuration type of ``base`` for the robot and law chosen in ``table`` / ``sets``.

    ``base`` has a ``robot`` table with ``kind``, a ``model`` table (the robot's
    parameters) and a ``controller`` table with ``law``.  The choice is read
    from the ``--set`` items ``sets`` (``robot.kind``, ``controller.law``), then
    the TOML ``table``, then ``base``'s defaults; the ``model`` table becomes the
    robot's parameter type and the ``controller`` table the law's configuration
    (``base`` itself when both are its defaults).

    Raises
    ------
    ParameterError
        An unknown robot or law, or a law that does not read ``inputs``.
    """
    robot_f, model_f, ctrl_f = fields
    defaults = {f.name: f.default for f in dataclasses.fields(base)}
    kind = _chosen(table, sets, f"{robot_f}.kind", defaults[robot_f].kind)
    law = _chosen(table, sets, f"{ctrl_f}.law", defaults[ctrl_f].law)
    params_cls = robot(kind, f"{robot_f}.kind").params_cls
    # an experiment's own specialisation of the robot's parameters (the circle's friction-free table) stays
    default_model = type(defaults[model_f])
    model_cls = default_model if issubclass(default_model, params_cls) else params_cls
    ctrl_cls = _with_law(controller(law, f"{ctrl_f}.law", inputs).config_cls, law)
    if model_cls is default_model and ctrl_cls is type(defaults[ctrl_f]):
        return base
    key = (base, model_cls, ctrl_cls)
    if key not in _CLASSES:
        _CLASSES[key] = dataclasses.make_dataclass(
            base.__name__, [(model_f, model_cls, dataclasses.field(default_factory=model_cls)),
                            (ctrl_f, ctrl_cls, dataclasses.field(default_factory=ctrl_cls))],
            bases=(base,), frozen=True, namespace={"__doc__": base.__doc__, "__module__": base.__module__})
    return _CLASSES[key]
