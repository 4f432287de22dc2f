"""What both pymunk plants share: the space settings, link bodies, the substep loop.

Settings measured in DESIGN.md §3 with pymunk 7.4: ``error_bias = 0`` on every
pivot (no Baumgarte drift correction, which otherwise bends the trajectory),
20 solver iterations (``error_bias = 0`` needs ≥ 15) and ``physics_dt_s = 1e-4``
(10 substeps per 1 ms control period).  ``body.torque`` and ``body.force`` are
cleared by every ``space.step``, so the held torque is re-applied before each
substep.  Bodies carry the dynamics (mass, moment about the CG, body origin at
the CG); there are no shapes, so nothing collides and nothing overwrites mass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk

try:  # pymunk's cffi entry points: the public accessors cost ~1 µs each, these ~0.1-0.2 µs
    from pymunk._chipmunk_cffi import lib as _lib
    _FAST = all(hasattr(_lib, f) for f in ("cpSpaceStep", "cpBodySetTorque", "cpBodyGetAngle",
                                           "cpBodyGetAngularVelocity", "cpBodyGetPosition",
                                           "cpBodyGetRotation"))
except ImportError:  # pragma: no cover - other pymunk builds
    _lib, _FAST = None, False
if _FAST:   # the C getters behind Body.angle, .angular_velocity, .position, .rotation_vector
    _angle, _omega = _lib.cpBodyGetAngle, _lib.cpBodyGetAngularVelocity
    _pos, _rot = _lib.cpBodyGetPosition, _lib.cpBodyGetRotation

from robots import chipmunk_loop
from vsbase.errors import ParameterError, SimulationDiverged
from vsbase.params import check_finite, check_int, check_nonnegative, check_positive

_F64 = np.dtype(np.float64)

__all__ = ["PlantOptions", "PymunkPlant", "link_body", "place_link"]


@dataclass(frozen=True)
class PlantOptions:
    """Options of a pymunk plant (``model.plant(**options)``).

    Attributes
    ----------
    physics_dt_s : float
        Substep [s] (1e-4: 10 substeps per simulated ms).
    iterations : int
        pymunk solver iterations per substep (20).
    error_bias : float
        pymunk's positional error correction per pivot (0: none; see module doc).
    disturbance_N : (float, float)
        Constant force at the end-effector, world frame [N]; also
        :meth:`PymunkPlant.set_disturbance`.
    saturate : bool
        Clip the commanded torques to ``±tau_max_Nm`` (the actuator limit).
    """

    physics_dt_s: float = 1e-4
    iterations: int = 20
    error_bias: float = 0.0
    disturbance_N: tuple[float, float] = (0.0, 0.0)
    saturate: bool = True

    def __post_init__(self) -> None:
        check_positive("physics_dt_s", self.physics_dt_s)
        check_int("iterations", self.iterations, lo=1)
        check_nonnegative("error_bias", self.error_bias)
        if self.error_bias > 1.0:
            raise ParameterError(f"error_bias = {self.error_bias!r} is not allowed: expected a number in [0, 1]")
        d = tuple(self.disturbance_N)
        if len(d) != 2:
            raise ParameterError(f"disturbance_N = {self.disturbance_N!r} is not allowed: expected (Fx, Fy)")
        object.__setattr__(self, "disturbance_N", (check_finite("disturbance_N[0]", d[0]),
                                                   check_finite("disturbance_N[1]", d[1])))
        if not isinstance(self.saturate, bool):
            raise ParameterError(f"saturate = {self.saturate!r} is not allowed: expected true or false")


def link_body(mass_kg: float, moment_kgm2: float) -> pymunk.Body:
    """A dynamic body with its origin at the CG (no shapes)."""
    return pymunk.Body(mass_kg, moment_kgm2)


def place_link(body: pymunk.Body, px: float, py: float, vx: float, vy: float, theta: float, omega: float,
               r_cg: float) -> None:
    """Put a link whose proximal joint is at ``(px, py)`` moving at ``(vx, vy)``.

    The CG is ``r_cg`` along the link axis at angle ``theta``; the angle is set
    before the position (DESIGN.md §3) and the CG velocity is
    ``v_joint + ω × r_cg e(θ)``.
    """
    c, s = math.cos(theta), math.sin(theta)
    body.angle = theta
    body.position = (px + r_cg * c, py + r_cg * s)
    body.velocity = (vx - omega * r_cg * s, vy + omega * r_cg * c)
    body.angular_velocity = omega


def world_point(body: pymunk.Body, lx: float, ly: float) -> tuple[float, float]:
    """World coordinates of the body-local point ``(lx, ly)``."""
    c, s = body.rotation_vector
    p = body.position
    return p.x + c * lx - s * ly, p.y + s * lx + c * ly


def _pose(body):
    """``(x, y, cos θ, sin θ)`` of a body: the cffi getters when available, else the public API."""
    if _FAST:
        cb = body._body
        p, r = _pos(cb), _rot(cb)
        return p.x, p.y, r.x, r.y
    p, (c, s) = body.position, body.rotation_vector
    return p.x, p.y, c, s


def segment_points(bodies) -> np.ndarray:
    """World end points (n, 2, 2) [m] of segments on the bodies' local x axes.

    ``bodies``: ``(body, l0, l1)`` per segment, from the body-local point
    ``(l0, 0)`` to ``(l1, 0)`` (one pose read per body).
    """
    flat = []
    if _FAST:
        for body, l0, l1 in bodies:
            cb = body._body
            p, r = _pos(cb), _rot(cb)
            px, py, c, s = p.x, p.y, r.x, r.y
            flat += (px + c * l0, py + s * l0, px + c * l1, py + s * l1)
    else:
        for body, l0, l1 in bodies:
            px, py, c, s = _pose(body)
            flat += (px + c * l0, py + s * l0, px + c * l1, py + s * l1)
    return np.array(flat).reshape(-1, 2, 2)


class PymunkPlant:
    """Base of the pymunk plants: the substep loop, friction, disturbance, encoders.

    Subclasses build ``self._space``, ``self._active`` (the actuated bodies),
    ``self._pivots`` (``(body_a, anchor_a, body_b, anchor_b)``), the end-effector
    ``self._ee = (body, lx, ly)`` and implement :meth:`reset`.
    """

    n_active: int = 0

    def __init__(self, model, options: PlantOptions, tau_max_Nm: float, encoder_resolution_rad: float,
                 gravity_m_s2: float):
        self.model = model
        self.params = model.params
        self.options = options
        self.physics_dt_s = options.physics_dt_s
        n = self.n_active
        self.tau_max_Nm = np.full(n, float(tau_max_Nm))
        self.encoder_resolution_rad = np.full(n, float(encoder_resolution_rad))
        self._tau_max = float(tau_max_Nm)
        self._tau_shape = (n,)
        self._tau_clip = self._tau_max if options.saturate else math.inf
        p = self.params
        self._b, self._c, self._ws = p.viscous_Nms, p.coulomb_Nm, p.coulomb_velocity_scale_rad_s
        self._friction = self._b > 0.0 or self._c > 0.0
        self._gravity = float(gravity_m_s2)
        self._n_substeps = 0
        self._after_step = None
        self._space, self._compiled = None, False      # until the subclass builds its space
        self.set_disturbance(options.disturbance_N)

    # ------------------------------------------------------------------ construction
    def _new_space(self) -> pymunk.Space:
        """A fresh space (a reset rebuilds it, so no warm-started impulse survives)."""
        # raw cffi body handles must not outlive their Body wrappers (pymunk frees a body's
        # constraints through the wrapper's handles): drop them before the old wrappers go
        self._cbodies = ()
        self._teardown()
        self._space = pymunk.Space()
        self._space.iterations = self.options.iterations
        self._space.gravity = (0.0, -self._gravity)
        self._pivots = []
        self._active = []
        self._ee = None
        self._n_substeps = 0
        return self._space

    def _teardown(self) -> None:
        """Empty the current space before it is dropped.

        Left to the garbage collector, pymunk 7 may free a space and its constraints
        in an order that removes a constraint twice, and Chipmunk aborts the process
        ("Cannot remove a constraint that was not added to the space"). Removing
        every constraint and body first leaves nothing for the finalisers to undo."""
        space = getattr(self, "_space", None)
        if space is None:
            return
        self._cspace = None
        if space.constraints:
            space.remove(*space.constraints)
        if space.bodies:
            space.remove(*space.bodies)
        self._space = None
        self._plain = False

    def close(self) -> None:
        """Release the pymunk space (the plant cannot step until the next :meth:`reset`)."""
        self._cbodies = ()
        self._after_step = None
        self._teardown()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown: pymunk may already be gone
            pass

    def _pivot(self, a: pymunk.Body, anchor_a, b: pymunk.Body, anchor_b) -> None:
        j = pymunk.PivotJoint(a, b, anchor_a, anchor_b)
        j.error_bias = self.options.error_bias
        j.collide_bodies = False
        self._space.add(j)
        self._pivots.append((a, anchor_a, b, anchor_b))

    def _finish_build(self, active: list, ee: tuple, links: list) -> None:
        """Record the actuated bodies, the end-effector ``(body, lx, ly)`` and the link segments
        ``[(body, l0, l1), ...]`` (see :func:`segment_points`) of a new build."""
        self._active = list(active)
        self._ee = ee
        self._links_spec = list(links)
        self._cspace = self._space._space if _FAST else None
        self._cbodies = tuple(b._body for b in self._active) if _FAST else ()
        # the hot loops run compiled (robots.chipmunk_loop) when they can
        self._compiled = _FAST and chipmunk_loop.AVAILABLE and chipmunk_loop.poses_work()
        self._after_step = None   # [q..., qd..., x_E, y_E] after the last compiled step, None otherwise
        if self._compiled:   # addresses for the compiled loops (valid while the space and bodies live)
            self._pspace = chipmunk_loop.pointer(self._cspace)
            self._pbodies = np.array([chipmunk_loop.pointer(b) for b in self._cbodies], dtype=np.uint64)
            eb, elx, ely = ee
            self._pee, self._ee_local = chipmunk_loop.pointer(eb._body), np.array([elx, ely], dtype=float)
            self._state_buf = np.empty(2 * len(self._cbodies) + 2)
            self._plinks = np.array([chipmunk_loop.pointer(b._body) for b, _, _ in links], dtype=np.uint64)
            self._l0 = np.array([l0 for _, l0, _ in links], dtype=float)
            self._l1 = np.array([l1 for _, _, l1 in links], dtype=float)
            P = self._pivots
            self._pivot_args = (np.array([chipmunk_loop.pointer(a._body) for a, _, _, _ in P], dtype=np.uint64),
                                np.array([aa for _, aa, _, _ in P], dtype=float).reshape(-1, 2),
                                np.array([chipmunk_loop.pointer(b._body) for _, _, b, _ in P], dtype=np.uint64),
                                np.array([ab for _, _, _, ab in P], dtype=float).reshape(-1, 2))
        self._update_plain()

    def link_segments(self) -> np.ndarray:
        """Current end points of the links [m], shape (n, 2, 2) (the order: see the subclass)."""
        if self._compiled:
            out = np.empty((self._l0.shape[0], 2, 2))
            chipmunk_loop.segments(chipmunk_loop.ADDRESSES, self._plinks, self._l0, self._l1, out)
            return out
        return segment_points(self._links_spec)

    # ------------------------------------------------------------------ options
    def set_disturbance(self, f_W) -> None:
        """Set the constant force at the end-effector, world frame [N] (held until changed)."""
        a = np.asarray(f_W, dtype=float).reshape(-1)
        if a.shape != (2,) or not np.all(np.isfinite(a)):
            raise ParameterError(f"disturbance f_W = {f_W!r} is not allowed: expected 2 finite numbers [N]")
        self._fx, self._fy = float(a[0]), float(a[1])
        self._disturbed = self._fx != 0.0 or self._fy != 0.0
        self._update_plain()

    def _update_plain(self) -> None:
        """``_plain``: the compiled substep loop applies (a live space, no friction, no disturbance)."""
        self._plain = self._compiled and self._space is not None and not (self._friction or self._disturbed)

    @property
    def disturbance_N(self) -> np.ndarray:
        """The end-effector disturbance force [N]."""
        return np.array([self._fx, self._fy])

    # ------------------------------------------------------------------ stepping
    def step(self, tau_Nm, n_substeps: int = 1) -> None:
        """Advance ``n_substeps · physics_dt_s`` with the torques ``tau_Nm`` [N·m] held.

        The torque (clipped to ``±tau_max_Nm`` when ``saturate``), the smoothed
        joint friction ``−b ω − c tanh(ω/ω_s)`` and the disturbance are re-applied
        before every substep.

        Raises
        ------
        SimulationDiverged
            The state became non-finite.
        """
        given = tau_Nm
        if not (type(tau_Nm) is np.ndarray and tau_Nm.dtype is _F64 and tau_Nm.shape == self._tau_shape):
            try:
                tau_Nm = np.array([float(t) for t in (tau_Nm.tolist() if type(tau_Nm) is np.ndarray else tau_Nm)])
            except (TypeError, ValueError):
                tau_Nm = None
            if tau_Nm is None or tau_Nm.shape != self._tau_shape:
                raise ParameterError(f"tau_Nm = {given!r} is not allowed: expected {self.n_active} finite "
                                     "torques [N·m]")
        if self._plain and type(n_substeps) is int and n_substeps >= 1:
            # the compiled loop checks, clips and steps (a non-finite torque is refused below)
            buf = self._state_buf
            if chipmunk_loop.substeps(chipmunk_loop.ADDRESSES, self._pspace, self._pbodies, tau_Nm, self._tau_clip,
                                      self.physics_dt_s, n_substeps, self._pee, self._ee_local, buf):
                self._n_substeps += n_substeps
                self._after_step = state = buf.tolist()
                if not math.isfinite(state[self.n_active]):
                    raise SimulationDiverged(f"{self.model.name} plant state is not finite at t = "
                                             f"{self.t_s:.6g} s")
                return
        taus = tau_Nm.tolist()
        # a finite sum means finite terms (an inf or NaN term makes it inf or NaN); else check each
        if not math.isfinite(sum(taus)) and not all(math.isfinite(t) for t in taus):
            raise ParameterError(f"tau_Nm = {given!r} is not allowed: expected {self.n_active} finite "
                                 "torques [N·m]")
        if type(n_substeps) is not int:
            n_substeps = check_int("n_substeps", n_substeps, lo=1)
        elif n_substeps < 1:
            raise ParameterError(f"n_substeps = {n_substeps!r} is not allowed: expected an integer >= 1")
        if self._space is None:
            raise ParameterError("the plant is closed: call reset() before step()")
        if self.options.saturate:
            m = self._tau_max
            taus = [m if t > m else (-m if t < -m else t) for t in taus]
        dt = self.physics_dt_s
        self._after_step = None
        if self._friction or self._disturbed:
            self._step_loaded(taus, n_substeps, dt)
        else:   # the public API (other pymunk builds, or the compiled loops unavailable)
            for _ in range(n_substeps):
                for body, t in zip(self._active, taus):
                    body.torque = t
                self._space.step(dt)
        self._n_substeps += n_substeps
        if not math.isfinite(_omega(self._cbodies[0]) if _FAST else self._active[0].angular_velocity):
            raise SimulationDiverged(f"{self.model.name} plant state is not finite at t = {self.t_s:.6g} s")

    def _step_loaded(self, taus: list, n_substeps: int, dt: float) -> None:
        """Substeps with joint friction (:func:`robots.params.joint_friction_Nm`, inlined: it runs
        per substep) and/or the end-effector disturbance re-applied each time."""
        bv, bc, ws, tanh = self._b, self._c, self._ws, math.tanh
        fx, fy, dist = self._fx, self._fy, self._disturbed
        if _FAST:   # the same arithmetic on the cffi getters/setters
            cspace, cstep, set_t, set_f = self._cspace, _lib.cpSpaceStep, _lib.cpBodySetTorque, _lib.cpBodySetForce
            pairs = list(zip(self._cbodies, taus))
            eb, elx, ely = self._ee
            eb = eb._body
            force = (fx, fy)
            for _ in range(n_substeps):
                for body, t in pairs:
                    w = _omega(body)
                    set_t(body, t - bv * w - bc * tanh(w / ws))
                if dist:
                    r = _rot(eb)
                    c, s = r.x, r.y
                    rx, ry = c * elx - s * ely, s * elx + c * ely
                    set_f(eb, force)
                    set_t(eb, rx * fy - ry * fx)
                cstep(cspace, dt)
            return
        pairs = list(zip(self._active, taus))
        eb, elx, ely = self._ee
        for _ in range(n_substeps):
            for body, t in pairs:
                w = body.angular_velocity
                body.torque = t - bv * w - bc * tanh(w / ws)
            if dist:
                c, s = eb.rotation_vector
                rx, ry = c * elx - s * ely, s * elx + c * ely
                eb.force = (fx, fy)
                eb.torque = rx * fy - ry * fx
            self._space.step(dt)

    # ------------------------------------------------------------------ readout
    @property
    def t_s(self) -> float:
        """Simulated time since the last reset [s]."""
        return self._n_substeps * self.physics_dt_s

    @property
    def q(self) -> np.ndarray:
        """True active joint angles [rad] (absolute, continuous)."""
        if _FAST:
            return np.array([_angle(b) for b in self._cbodies])
        return np.array([b.angle for b in self._active])

    @property
    def qd(self) -> np.ndarray:
        """True active joint rates [rad/s]."""
        if _FAST:
            return np.array([_omega(b) for b in self._cbodies])
        return np.array([b.angular_velocity for b in self._active])

    def state_lists(self) -> tuple[list, list]:
        """``(q, qd)`` as lists of floats (what the runner reads at every control tick)."""
        s = self._after_step
        if s is not None:   # as the compiled step left it
            n = self.n_active
            return s[:n], s[n:2 * n]
        if _FAST:
            cb = self._cbodies
            return [_angle(b) for b in cb], [_omega(b) for b in cb]
        return [b.angle for b in self._active], [b.angular_velocity for b in self._active]

    def read_encoders(self) -> np.ndarray:
        """Quantised active angles: ``res · round(q / res)`` [rad] (exact when ``res = 0``)."""
        return _quantise(self.q, self.encoder_resolution_rad)

    @property
    def p_WE(self) -> np.ndarray:
        """True end-effector position [m], world frame."""
        return np.array(self.p_WE_xy())

    def p_WE_xy(self) -> tuple[float, float]:
        """:attr:`p_WE` as two floats (no array: what the runner samples for the camera)."""
        s = self._after_step
        if s is not None:   # as the compiled step left it
            return s[-2], s[-1]
        if _FAST:
            b, lx, ly = self._ee
            cb = b._body
            p, r = _pos(cb), _rot(cb)
            c, s = r.x, r.y
            return p.x + c * lx - s * ly, p.y + s * lx + c * ly
        b, lx, ly = self._ee
        return world_point(b, lx, ly)

    @property
    def v_WE(self) -> np.ndarray:
        """True end-effector velocity [m/s], world frame."""
        b, lx, ly = self._ee
        c, s = b.rotation_vector
        rx, ry = c * lx - s * ly, s * lx + c * ly
        v, w = b.velocity, b.angular_velocity
        return np.array([v.x - w * ry, v.y + w * rx])

    def loop_gap_m(self) -> float:
        """Largest distance between the two bodies' copies of any pivot [m]."""
        if self._compiled:
            return chipmunk_loop.pivot_gap(chipmunk_loop.ADDRESSES, *self._pivot_args)
        gap = 0.0
        if _FAST:
            for a, (ax, ay), b, (bx, by) in self._pivots:
                ca, cb = a._body, b._body
                pa, ra, pb, rb = _pos(ca), _rot(ca), _pos(cb), _rot(cb)
                dx = (pa.x + ra.x * ax - ra.y * ay) - (pb.x + rb.x * bx - rb.y * by)
                dy = (pa.y + ra.y * ax + ra.x * ay) - (pb.y + rb.y * bx + rb.x * by)
                gap = max(gap, math.hypot(dx, dy))
            return gap
        for a, (ax, ay), b, (bx, by) in self._pivots:
            pa = world_point(a, ax, ay)
            pb = world_point(b, bx, by)
            gap = max(gap, math.hypot(pa[0] - pb[0], pa[1] - pb[1]))
        return gap

    def energy(self) -> float:
        """Kinetic plus gravitational energy of the bodies [J] (y from the world origin)."""
        g = -self._space.gravity.y
        e = 0.0
        for b in self._space.bodies:
            v = b.velocity
            e += 0.5 * b.mass * (v.x * v.x + v.y * v.y) + 0.5 * b.moment * b.angular_velocity ** 2
            e += b.mass * g * b.position.y
        return e


def _quantise(x: np.ndarray, res: np.ndarray) -> np.ndarray:
    out = x.copy()
    m = res > 0
    out[m] = np.round(x[m] / res[m]) * res[m]
    return out
