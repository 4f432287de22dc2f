"""The contracts through which ``vservo`` reaches robots, cameras and controllers, and their checkers.

``vservo`` never imports a concrete robot or camera: the runner
(:mod:`vservo.loop`), the controllers and the experiments see only these
protocols.  Each protocol lists the members a component must provide,
including the plain-float members the runner and the laws call at every
control tick: they return the same numbers as their numpy counterparts, as
Python floats, without building arrays, and they are called directly (a
component that lacks one does not meet its contract):

* :class:`Plant`: ``state_lists`` (``q``/``qd``) and ``p_WE_xy`` (``p_WE``), read
  by the runner at every tick;
* :class:`RobotModel`: ``actuation_rows`` (``actuation_jacobian``), called by the
  Cartesian laws (IBVS-PID, the environments' force action) at every tick, and
  ``gravity_floats`` (``gravity``), called when gravity compensation is on.

One member is optional: a two-joint :class:`RobotModel` may provide
``ctc_terms(q, qd) → (M00, M01, M11, b0, b1)``, the mass matrix and the bias
``C·qd + g`` as five floats.  The rule is plain: :class:`vservo.ctc.ComputedTorque`
uses ``ctc_terms`` when the model has the attribute (``getattr``, decided once at
construction), else ``mass_matrix``/``bias``; :func:`check_robot` checks it
against them when it is there.

The checkers (:func:`check_robot`, :func:`check_plant`, :func:`check_sensor`,
:func:`check_controller`) are the public conformance test, in the spirit of
Gymnasium's ``check_env``: they exercise a component through its contract —
members present, shapes, finite values, the float members against the numpy
ones, the kinematics against finite differences, ``reset``/``step``
determinism — and raise :class:`ContractError` naming the member, what it
returned and what the contract expects.  The test suite runs them over every
registered robot and controller (:mod:`vservo.registry`).

Frames: ``W`` is the world (robot-base) frame, the robot plane z = 0, metres.
Image quantities are OpenCV pixels (u right, v down, integer values at pixel
centres).  Variable names carry the frame: ``p_WE`` is the end-effector E in W.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from vsbase.errors import VServoError
from vsbase.measurement import Measurement

__all__ = ["RobotModel", "Plant", "Sensor", "Controller", "Measurement", "ContractError", "ContractWarning",
           "check_robot", "check_plant", "check_sensor", "check_controller"]


class ContractError(VServoError, AssertionError):
    """A component does not meet its contract (the message names the component and the member)."""


class ContractWarning(UserWarning):
    """A component meets its contract in a form that is accepted but deprecated."""


@runtime_checkable
class Plant(Protocol):
    """A simulated robot, advanced by the runner in integer ticks of ``physics_dt_s``.

    Gymnasium-like contract: :meth:`reset` puts the plant in a known state,
    :meth:`step` advances it with a torque held constant (zero-order hold)."""

    physics_dt_s: float          #: physics (substep) period [s]
    n_active: int                #: number of actuated joints
    tau_max_Nm: np.ndarray       #: (n_active,) actuator torque limits [N·m]
    encoder_resolution_rad: np.ndarray  #: (n_active,) one encoder count [rad] (0 = ideal)

    def reset(self, q: Sequence[float] | None = None, qd: Sequence[float] | None = None) -> None:
        """Loop-consistent configuration from active angles ``q`` [rad] and rates ``qd`` [rad/s]."""

    def step(self, tau_Nm: np.ndarray, n_substeps: int = 1) -> None:
        """Advance ``n_substeps * physics_dt_s`` with the actuator torques ``tau_Nm`` held."""

    @property
    def t_s(self) -> float: ...
    @property
    def q(self) -> np.ndarray: ...           # (n_active,) true active angles [rad]
    @property
    def qd(self) -> np.ndarray: ...          # (n_active,) true active rates [rad/s]
    @property
    def p_WE(self) -> np.ndarray: ...        # (2,) true end-effector position [m]

    def state_lists(self) -> tuple[list[float], list[float]]:
        """``(q, qd)`` as two lists of ``n_active`` floats [rad], [rad/s]: the values of :attr:`q`, :attr:`qd`.

        What the runner reads at every control tick (required)."""

    def p_WE_xy(self) -> tuple[float, float]:
        """:attr:`p_WE` as two floats ``(x, y)`` [m] (required: the runner's log and blur samples read it)."""

    def loop_gap_m(self) -> float:
        """Largest loop-closure gap [m] (0 for a serial or analytic plant)."""


@runtime_checkable
class RobotModel(Protocol):
    """The analytic model of a planar robot: kinematics, dynamics, task-space terms, and its plant.

    Joint quantities are the ``n_active`` actuated joints (angles [rad], torques
    [N·m]); the task is the end-effector position ``X = p_WE`` (2,) [m].  The
    actuation Jacobian is ``S(q) = ∂q/∂X`` (n_active, 2), so that a Cartesian
    force ``u`` [N] maps to torques by ``Sᵀ τ = u`` (:mod:`vservo.torque_map`).
    The task-space dynamics are ``Λ(X) Ẍ + C(X, Ẋ) Ẋ + N(X) = Sᵀ τ``.
    """

    name: str                    #: registry name, e.g. ``"three_rrr"``
    n_active: int                #: number of actuated joints
    params: Any                  #: the frozen parameter dataclass the model was built from

    def fk(self, q: Sequence[float]) -> np.ndarray:
        """End-effector position (2,) [m] of the active angles ``q`` [rad]."""

    def ik(self, p_WE: Sequence[float]) -> np.ndarray:
        """Active angles (n_active,) [rad] that put the end-effector at ``p_WE`` [m] (the working mode)."""

    def actuation_jacobian(self, q: Sequence[float]) -> np.ndarray:
        """``S = ∂q/∂X`` (n_active, 2) [rad/m]."""

    def actuation_rows(self, q: Sequence[float]) -> list[tuple[float, float]]:
        """:meth:`actuation_jacobian` as ``n_active`` rows of two floats (called by the Cartesian laws every tick)."""

    def mass_matrix(self, q: Sequence[float]) -> np.ndarray:
        """Joint-space inertia (n_active, n_active) [kg·m²]."""

    def bias(self, q: Sequence[float], qd: Sequence[float]) -> np.ndarray:
        """Coriolis, centrifugal and gravity torques (n_active,) [N·m]."""

    def gravity(self, q: Sequence[float]) -> np.ndarray:
        """Gravity torques (n_active,) [N·m] (what gravity compensation adds)."""

    def gravity_floats(self, q: Sequence[float]) -> Sequence[float]:
        """:meth:`gravity` as ``n_active`` floats (called by the laws when gravity compensation is on)."""

    def task_mass_matrix(self, p_WE: Sequence[float]) -> np.ndarray:
        """``Λ(X)`` (2, 2) [kg], symmetric positive definite."""

    def task_coriolis_matrix(self, p_WE: Sequence[float], v_WE: Sequence[float]) -> np.ndarray:
        """``C(X, Ẋ)`` (2, 2) [kg/s]."""

    def task_gravity(self, p_WE: Sequence[float]) -> np.ndarray:
        """``N(X)`` (2,) [N]."""

    def home(self) -> np.ndarray:
        """Active angles (n_active,) [rad] of the start configuration."""

    def workspace_center(self) -> np.ndarray:
        """A well-conditioned point (2,) [m] the experiments centre their camera and references on."""

    def plant(self, *, physics_dt_s: float = 1e-4, disturbance_N: Sequence[float] = (0.0, 0.0),
              **options: Any) -> Plant:
        """A simulated plant of the same robot (:class:`Plant`)."""


@runtime_checkable
class Sensor(Protocol):
    """A camera + image processing chain that turns end-effector positions into features."""

    frame_period_s: float        #: time between captures [s]
    exposure_s: float            #: exposure time [s] (0 = instantaneous)
    latency_s: float             #: capture-to-controller delay [s]
    blur_samples: int            #: positions sampled over the exposure (>= 1)

    def reset(self, rng: np.random.Generator) -> None: ...

    def capture(self, t_s: float, p_WE_samples: np.ndarray) -> Measurement:
        """Process one frame; ``p_WE_samples`` (k, 2) [m] are the positions over the exposure."""


@runtime_checkable
class Controller(Protocol):
    """A control law updated every ``control_dt_s``.

    ``measure`` is called when a frame arrives (visual controllers update their
    filters there); ``step`` at every control tick with the encoder readings.
    ``log_columns`` / ``log_values`` add named columns to the run's log."""

    control_dt_s: float
    log_columns: tuple[str, ...]

    def reset(self) -> None: ...

    def measure(self, t_s: float, m: Measurement) -> None: ...

    def step(self, t_s: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Actuator torques [N·m], shape (n_active,)."""

    def log_values(self) -> Sequence[float]: ...


# ---------------------------------------------------------------------------------------------- checkers
def _label(obj: Any) -> str:
    return getattr(obj, "name", None) or type(obj).__name__


def _fail(obj: Any, member: str, got: Any, expected: str) -> ContractError:
    text = np.array2string(got, precision=6, threshold=12) if isinstance(got, np.ndarray) else repr(got)
    if len(text) > 200:
        text = text[:197] + "..."
    return ContractError(f"{_label(obj)}: {member} = {text} does not meet the contract: expected {expected}")


def _members(obj: Any, protocol: type, names: Sequence[str]) -> None:
    missing = [n for n in names if not hasattr(obj, n)]
    if missing:
        raise ContractError(f"{_label(obj)}: missing {', '.join(missing)} (required by the {protocol.__name__} "
                            "contract, vservo.contracts)")


def _array(obj: Any, member: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise _fail(obj, member, value, f"an array of shape {shape} of floats") from None
    if a.shape != shape:
        raise _fail(obj, member, value, f"shape {shape} (got {a.shape})")
    if not np.all(np.isfinite(a)):
        raise _fail(obj, member, a, "finite values")
    return a


def _close(obj: Any, member: str, got: np.ndarray, want: np.ndarray, tol: float, what: str) -> None:
    err = float(np.max(np.abs(np.asarray(got, float) - np.asarray(want, float)), initial=0.0))
    if not err <= tol:
        raise _fail(obj, member, np.asarray(got, float), f"{what} = {np.asarray(want, float)} (|error| = "
                                                          f"{err:.3g} > {tol:.3g})")


def _active_ik(model: Any, p: np.ndarray) -> np.ndarray:
    q = model.ik(p)
    if type(q) is tuple:  # the older (active, passive) form: accepted, with a warning
        warnings.warn(f"{_label(model)}: ik returns a tuple; the RobotModel contract asks for the active angles "
                      "only (an array of n_active)", ContractWarning, stacklevel=3)
        q = q[0]
    return _array(model, f"ik({p.tolist()})", q, (model.n_active,))


_ROBOT_MEMBERS = ("name", "n_active", "params", "fk", "ik", "actuation_jacobian", "actuation_rows", "mass_matrix",
                  "bias", "gravity", "gravity_floats", "task_mass_matrix", "task_coriolis_matrix", "task_gravity",
                  "home", "workspace_center", "plant")


def check_robot(model: Any, *, physics_dt_s: float = 1e-4, step_m: float = 1e-6, check_plant_too: bool = True,
                ) -> None:
    """Check a robot model against :class:`RobotModel` (and, by default, its plant against :class:`Plant`).

    Checks, at ``home()`` and at ``workspace_center()``:

    * every member is present; ``name`` a non-empty string, ``n_active >= 1``;
    * shapes and finite values of every numpy member;
    * ``fk(ik(X)) = X`` within 1e-9 m;
    * ``S = actuation_jacobian(q)`` against central differences of ``ik``,
      ``(ik(X + h e_j) − ik(X − h e_j)) / 2h`` with ``h = step_m`` [m], to 1e-5 relative;
    * ``actuation_rows`` equals ``actuation_jacobian`` and ``gravity_floats`` equals
      ``gravity`` (1e-12 relative); the optional ``ctc_terms``, when present, equals
      ``mass_matrix`` and ``bias`` (1e-12 relative);
    * ``mass_matrix`` symmetric, ``task_mass_matrix`` symmetric positive definite;
    * the plant built by ``plant(physics_dt_s=...)`` passes :func:`check_plant`
      started at ``home()``, and its ``p_WE`` there is ``fk(home())`` within 1e-6 m.

    Raises
    ------
    ContractError
        Naming the model, the member, what it returned and what was expected.
    """
    _members(model, RobotModel, _ROBOT_MEMBERS)
    if not isinstance(model.name, str) or not model.name:
        raise _fail(model, "name", model.name, "a non-empty string")
    n = model.n_active
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise _fail(model, "n_active", n, "an integer >= 1")
    q_home = _array(model, "home()", model.home(), (n,))
    p_home = _array(model, "fk(home())", model.fk(q_home), (2,))
    centre = _array(model, "workspace_center()", model.workspace_center(), (2,))
    for p in (centre, p_home):
        q = _active_ik(model, p)
        _close(model, f"fk(ik({p.tolist()}))", _array(model, "fk", model.fk(q), (2,)), p, 1e-9, "X")
        S = _array(model, f"actuation_jacobian({q.tolist()})", model.actuation_jacobian(q), (n, 2))
        S_fd = np.empty((n, 2))
        for j in range(2):
            e = np.zeros(2)
            e[j] = step_m
            S_fd[:, j] = (_active_ik(model, p + e) - _active_ik(model, p - e)) / (2.0 * step_m)
        _close(model, "actuation_jacobian", S, S_fd, 1e-5 * max(1.0, float(np.max(np.abs(S_fd)))),
               "the central difference of ik")
        rows = model.actuation_rows(q)
        _close(model, "actuation_rows", _array(model, "actuation_rows", rows, (n, 2)), S,
               1e-12 * max(1.0, float(np.max(np.abs(S)))), "actuation_jacobian")
        if not all(type(x) is float for r in rows for x in r):
            raise _fail(model, "actuation_rows", rows, "rows of Python floats")
        g = _array(model, "gravity", model.gravity(q), (n,))
        gf = model.gravity_floats(q)
        _close(model, "gravity_floats", _array(model, "gravity_floats", gf, (n,)), g,
               1e-12 * max(1.0, float(np.max(np.abs(g)))), "gravity")
        M = _array(model, "mass_matrix", model.mass_matrix(q), (n, n))
        _close(model, "mass_matrix", M, M.T, 1e-9 * max(1e-12, float(np.max(np.abs(M)))), "its transpose")
        qd = np.full(n, 0.1)
        b = _array(model, "bias", model.bias(q, qd), (n,))
        terms = getattr(model, "ctc_terms", None)
        if terms is not None:
            if n != 2:
                raise _fail(model, "ctc_terms", terms, "no ctc_terms unless n_active = 2 (it is a two-joint form)")
            t = _array(model, "ctc_terms", terms(q, qd), (5,))
            _close(model, "ctc_terms", t, [M[0, 0], M[0, 1], M[1, 1], b[0], b[1]],
                   1e-12 * max(1.0, float(np.max(np.abs(M))), float(np.max(np.abs(b)))),
                   "(M00, M01, M11, b0, b1) of mass_matrix and bias")
        L = _array(model, "task_mass_matrix", model.task_mass_matrix(p), (2, 2))
        symmetric = np.allclose(L, L.T, rtol=0.0, atol=1e-9 * float(np.max(np.abs(L))))
        if not (symmetric and np.all(np.linalg.eigvalsh(0.5 * (L + L.T)) > 0)):
            raise _fail(model, "task_mass_matrix", L, "a symmetric positive definite (2, 2) matrix [kg]")
        _array(model, "task_coriolis_matrix", model.task_coriolis_matrix(p, np.array([0.01, -0.02])), (2, 2))
        _array(model, "task_gravity", model.task_gravity(p), (2,))
    if check_plant_too:
        plant = model.plant(physics_dt_s=physics_dt_s)
        if plant.n_active != n:
            raise _fail(model, "plant().n_active", plant.n_active, f"the model's n_active = {n}")
        plant.reset(q_home, None)
        _close(model, "plant().p_WE after reset(home())", np.asarray(plant.p_WE), p_home, 1e-6, "fk(home())")
        check_plant(plant, q_home)


_PLANT_MEMBERS = ("physics_dt_s", "n_active", "tau_max_Nm", "encoder_resolution_rad", "reset", "step", "t_s", "q",
                  "qd", "p_WE", "state_lists", "p_WE_xy", "loop_gap_m")


def check_plant(plant: Any, q0: Sequence[float] | None = None, *, n_calls: int = 20, n_substeps: int = 3,
                torque_fraction: float = 0.05, max_gap_m: float = 1e-5) -> None:
    """Check a plant against :class:`Plant`.

    From ``reset(q0)``, ``n_calls`` calls of ``step(τ_k, n_substeps)`` with
    ``τ_k = torque_fraction · sin(i + 0.3 k) · tau_max_Nm`` [N·m]: time starts
    at 0 and advances by whole ticks; ``q``, ``qd``, ``p_WE`` keep their shapes
    and stay finite; ``state_lists``/``p_WE_xy`` return exactly ``q``/``qd``/
    ``p_WE``; the loop-closure gap stays below ``max_gap_m`` [m]; and a second
    run after ``reset`` repeats the first bit for bit.

    Raises
    ------
    ContractError
    """
    _members(plant, Plant, _PLANT_MEMBERS)
    n = plant.n_active
    if not (isinstance(plant.physics_dt_s, float | int) and plant.physics_dt_s > 0):
        raise _fail(plant, "physics_dt_s", plant.physics_dt_s, "a positive period [s]")
    tau_max = _array(plant, "tau_max_Nm", plant.tau_max_Nm, (n,))
    if not np.all(tau_max > 0):
        raise _fail(plant, "tau_max_Nm", tau_max, "positive torque limits [N·m]")
    res = _array(plant, "encoder_resolution_rad", plant.encoder_resolution_rad, (n,))
    if np.any(res < 0):
        raise _fail(plant, "encoder_resolution_rad", res, "non-negative counts [rad]")

    def trajectory() -> np.ndarray:
        plant.reset(q0, None)
        if plant.t_s != 0.0:
            raise _fail(plant, "t_s after reset()", plant.t_s, "0.0")
        out = []
        for k in range(n_calls):
            plant.step(torque_fraction * np.sin(np.arange(n) + 0.3 * k) * tau_max, n_substeps)
            q = _array(plant, "q", plant.q, (n,))
            qd = _array(plant, "qd", plant.qd, (n,))
            p = _array(plant, "p_WE", plant.p_WE, (2,))
            ql, qdl = plant.state_lists()
            if list(ql) != q.tolist() or list(qdl) != qd.tolist():
                raise _fail(plant, "state_lists()", (ql, qdl), f"exactly (q, qd) = ({q.tolist()}, {qd.tolist()})")
            xy = plant.p_WE_xy()
            if tuple(float(c) for c in xy) != tuple(p.tolist()):
                raise _fail(plant, "p_WE_xy()", xy, f"exactly p_WE = {tuple(p.tolist())}")
            out.append(np.concatenate([q, qd, p]))
        want = n_calls * n_substeps * plant.physics_dt_s
        if not math.isclose(plant.t_s, want, rel_tol=1e-12):
            raise _fail(plant, "t_s", plant.t_s, f"{n_calls} calls × {n_substeps} substeps × physics_dt_s = {want}")
        gap = plant.loop_gap_m()
        if not 0.0 <= gap < max_gap_m:
            raise _fail(plant, "loop_gap_m()", gap, f"a gap in [0, {max_gap_m:g}) m")
        return np.array(out)

    a, b = trajectory(), trajectory()
    if not np.array_equal(a, b):
        raise _fail(plant, "the trajectory after reset()", float(np.max(np.abs(a - b))),
                    "the same bit for bit as the first (reset makes the plant deterministic)")


_SENSOR_MEMBERS = ("frame_period_s", "exposure_s", "latency_s", "blur_samples", "reset", "capture")


def check_sensor(sensor: Any, p_WE_m: Sequence[float] = (0.0, 0.0), *, n_frames: int = 5,
                 step_m: float = 1e-3) -> None:
    """Check a sensor against :class:`Sensor`.

    Captures ``n_frames`` frames of a marker moving from ``p_WE_m`` [m] by
    ``(step_m, −step_m/2)`` per frame: each returns a valid, finite
    :class:`~vsbase.measurement.Measurement` with ``uv_px`` (2,) [px] and the
    capture time it was given; two runs from ``reset`` with the same seed agree.

    Raises
    ------
    ContractError
    """
    _members(sensor, Sensor, _SENSOR_MEMBERS)
    if not sensor.frame_period_s > 0:
        raise _fail(sensor, "frame_period_s", sensor.frame_period_s, "a positive period [s]")
    if not (sensor.exposure_s >= 0 and sensor.latency_s >= 0):
        raise _fail(sensor, "exposure_s, latency_s", (sensor.exposure_s, sensor.latency_s), "non-negative [s]")
    if not (isinstance(sensor.blur_samples, int) and sensor.blur_samples >= 1):
        raise _fail(sensor, "blur_samples", sensor.blur_samples, "an integer >= 1")
    p0 = np.asarray(p_WE_m, dtype=float)

    def frames(seed: int) -> np.ndarray:
        sensor.reset(np.random.default_rng(seed))
        out = []
        for k in range(n_frames):
            t = k * sensor.frame_period_s
            P = np.tile(p0 + step_m * k * np.array([1.0, -0.5]), (sensor.blur_samples, 1))
            m = sensor.capture(t, P)
            if not isinstance(m, Measurement):
                raise _fail(sensor, "capture()", m, "a vsbase.measurement.Measurement")
            if m.t_capture_s != t or not m.valid:
                raise _fail(sensor, "capture().t_capture_s, valid", (m.t_capture_s, m.valid), f"({t}, True)")
            out.append(_array(sensor, "capture().uv_px", m.uv_px, (2,)).copy())
        return np.array(out)

    if not np.array_equal(frames(1), frames(1)):
        raise _fail(sensor, "the frames after reset(rng)", "different", "the same for the same seed")


_CONTROLLER_MEMBERS = ("control_dt_s", "log_columns", "reset", "measure", "step", "log_values")


def check_controller(controller: Any, q: Sequence[float], *, uv_px: Sequence[float] | None = (64.0, 63.0),
                     n_ticks: int = 30, frame_every: int = 2) -> None:
    """Check a controller against :class:`Controller`.

    ``n_ticks`` control ticks from ``reset()`` at the joint angles ``q`` [rad]
    (drifting by 1e-4 rad a tick), a valid measurement near ``uv_px`` [px]
    every ``frame_every`` ticks (``uv_px = None``: no measurements, a joint
    law): ``step`` returns ``len(q)`` finite torques [N·m], ``log_values`` one
    value per ``log_columns`` name, and a second run after ``reset`` repeats
    the first bit for bit.

    Raises
    ------
    ContractError
    """
    _members(controller, Controller, _CONTROLLER_MEMBERS)
    dt = controller.control_dt_s
    if not (isinstance(dt, float | int) and dt > 0):
        raise _fail(controller, "control_dt_s", dt, "a positive period [s]")
    if not all(isinstance(c, str) for c in controller.log_columns):
        raise _fail(controller, "log_columns", controller.log_columns, "a tuple of column names")
    q0 = np.asarray(q, dtype=float)
    n = q0.size

    def outputs() -> np.ndarray:
        controller.reset()
        out = []
        for k in range(n_ticks):
            t = k * dt
            if uv_px is not None and k % frame_every == 0:
                uv = np.array([uv_px[0] + 0.1 * k, uv_px[1] - 0.05 * k])
                controller.measure(t, Measurement(t, uv, True))
            tau = _array(controller, f"step(t = {t:g})", controller.step(t, q0 + 1e-4 * k, np.zeros(n)), (n,))
            vals = list(controller.log_values())
            if len(vals) != len(controller.log_columns):
                raise _fail(controller, "log_values()", vals, f"{len(controller.log_columns)} values, one per "
                                                              "log_columns name")
            out.append(np.concatenate([tau, [v if math.isfinite(v) else 0.0 for v in vals]]))
        return np.array(out)

    a, b = outputs(), outputs()
    if not np.array_equal(a, b):
        raise _fail(controller, "the outputs after reset()", float(np.max(np.abs(a - b))),
                    "the same bit for bit as the first (reset makes the law deterministic)")
