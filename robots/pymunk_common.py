"""What both pymunk plants share: the space settings, link bodies, the substep loop.

Two time steps are kept apart.  ``physics_dt_s`` (1e-4 s) is the runner's event
tick: the runner calls ``step(tau, n)`` with ``n`` ticks to its next event
(control ticks, blur samples, captures, arrivals), so camera rates, exposures and
latencies keep a 0.1 ms resolution.  ``max_substep_s`` is the longest Chipmunk
substep: the plant covers the ``n`` ticks in ``ceil(n·physics_dt_s/max_substep_s)``
equal substeps.

Chipmunk integrates semi-implicit Euler (positions move with the old velocities,
then the velocities are updated), so right after a substep of ``h`` its positions
lag its velocities by ``h/2``.  The plant removes that lag: what it reports is
the state at one instant, positions drifted ``h/2`` ahead along the velocities
(the drift-kick-drift leapfrog, second order, valid for a substep that changes
from call to call).  The runner's readings (joint angles and rates, the
end-effector point) come out of the substep loop that way; before anything reads
the bodies' poses (link segments, loop gap, energy, passive angles) the bodies
themselves are drifted the ``h/2`` (``_sync``), and the next step drifts them
back by ``h/2`` of its own substep first.  With an unchanged substep and no pose
read in between no drift is needed at all.

Settings measured with pymunk 7.4: ``error_bias = 0`` on every pivot.  In
Chipmunk the fraction of a pivot's positional error left after one substep is
``error_bias^h``: the bias velocity is ``−(1 − error_bias^h)·gap/h``, so 0 corrects
the whole gap in every substep (pymunk's default, ``0.1^60`` per second, leaves
more drift).  20 solver iterations (``error_bias = 0`` needs ≥ 15).  ``body.torque``
and ``body.force`` are cleared by every ``space.step``, so the held torque is
re-applied before each substep.  Bodies carry the dynamics (mass, moment about the
CG, body origin at the CG); there are no shapes, so nothing collides and nothing
overwrites mass.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
import pymunk

from robots import chipmunk_loop
from vsbase.actuators import clip_torques, quantize
from vsbase.errors import ParameterError, SimulationDiverged
from vsbase.params import check_finite, check_int, check_nonnegative, check_positive

_F64 = np.dtype(np.float64)
#: use the compiled loops of :mod:`robots.chipmunk_loop` when they work (False: the public API only)
_FAST = True

__all__ = ["PlantOptions", "PymunkPlant", "link_body", "place_link"]


@dataclass(frozen=True)
class PlantOptions:
    """Options of a pymunk plant (``model.plant(**options)``).

    Attributes
    ----------
    physics_dt_s : float
        The runner's event tick [s] (1e-4): ``step(tau, n)`` advances ``n`` of them.
    max_substep_s : float
        Longest Chipmunk substep [s] (1/3 ms: three substeps per 1 ms control
        period, the fewest that keep the five-bar's free swing within 5e-5 rad over
        2 s: :mod:`robots.plant_accuracy`); ``n`` ticks are integrated in
        ``ceil(n·physics_dt_s / max_substep_s)`` equal substeps.
    iterations : int
        pymunk solver iterations per substep (20).
    error_bias : float
        Fraction of a pivot's positional error left after one second of
        correction, in [0, 1]: Chipmunk removes ``1 − error_bias^h`` of the gap per
        substep ``h``, so 0 (the setting) corrects it fully in every substep.
    disturbance_N : (float, float)
        Constant force at the end-effector, world frame [N]; also
        :meth:`PymunkPlant.set_disturbance`.
    saturate : bool
        Clip the commanded torques to ``±tau_max_Nm`` (the actuator limit).
    """

    physics_dt_s: float = 1e-4
    max_substep_s: float = 1e-3 / 3
    iterations: int = 20
    error_bias: float = 0.0
    disturbance_N: tuple[float, float] = (0.0, 0.0)
    saturate: bool = True

    def __post_init__(self) -> None:
        check_positive("physics_dt_s", self.physics_dt_s)
        check_positive("max_substep_s", self.max_substep_s)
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
    before the position and the CG velocity is ``v_joint + ω × r_cg e(θ)``.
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


def segment_points(bodies) -> np.ndarray:
    """World end points (n, 2, 2) [m] of segments on the bodies' local x axes.

    ``bodies``: ``(body, l0, l1)`` per segment, from the body-local point
    ``(l0, 0)`` to ``(l1, 0)``.
    """
    flat = []
    for body, l0, l1 in bodies:
        p, (c, s) = body.position, body.rotation_vector
        flat += (p.x + c * l0, p.y + s * l0, p.x + c * l1, p.y + s * l1)
    return np.array(flat).reshape(-1, 2, 2)


def drift_api(bodies, d: float) -> None:
    """:func:`robots.chipmunk_loop.drift` on pymunk's public API: ``θ += d ω``, ``p += d v`` [s]."""
    for b in bodies:
        a, w, p, v = b.angle, b.angular_velocity, b.position, b.velocity
        b.angle = a + d * w
        b.position = (p.x + d * v.x, p.y + d * v.y)


def advance_api(space: pymunk.Space, active, held, bodies, lead: float, h: float, k: int, friction: bool,
                b_visc: float, c_coul: float, w_s: float, memory, disturbed: bool, fx: float, fy: float, ee,
                lx: float, ly: float) -> list:
    """:func:`robots.chipmunk_loop.advance` on pymunk's public API (the same operations in the same order).

    ``held``: the clipped torques [N·m] (finite, checked by the caller); ``memory``:
    ``[h_prev, ω_prev...]`` of the friction's mid-substep rate (updated in place).
    Returns the state ``[q..., qd..., x_E, y_E]`` at the synchronised instant.
    """
    if lead != 0.0:
        drift_api(bodies, lead)
    pairs = list(enumerate(zip(active, held)))
    for _ in range(k):
        for i, (body, t) in pairs:
            if friction:
                w = body.angular_velocity
                wm = w + 0.5 * h * (w - memory[1 + i]) / memory[0] if memory[0] > 0.0 else w
                memory[1 + i] = w
                t = t - b_visc * wm - c_coul * math.tanh(wm / w_s)
            body.torque = t
        if friction:
            memory[0] = h
        if disturbed:
            a = ee.angle + h * ee.angular_velocity
            c, s = math.cos(a), math.sin(a)
            rx, ry = c * lx - s * ly, s * lx + c * ly
            ee.force = (fx, fy)
            ee.torque = rx * fy - ry * fx
        space.step(h)
    d = 0.5 * h
    ws = [b.angular_velocity for b in active]
    state = [b.angle + d * w for b, w in zip(active, ws)] + ws
    a = ee.angle + d * ee.angular_velocity
    p, v = ee.position, ee.velocity
    c, s = math.cos(a), math.sin(a)
    return state + [p.x + d * v.x + c * lx - s * ly, p.y + d * v.y + s * lx + c * ly]


class PymunkPlant:
    """Base of the pymunk plants: the substep loop, friction, disturbance, encoders.

    Subclasses build ``self._space``, ``self._active`` (the actuated bodies),
    ``self._pivots`` (``(body_a, anchor_a, body_b, anchor_b)``), the end-effector
    ``self._ee = (body, lx, ly)`` and implement :meth:`reset`.

    Attributes
    ----------
    substeps_taken : int
        Chipmunk substeps since the last reset (what a simulated second costs).
    """

    n_active: int = 0

    def __init__(self, model, options: PlantOptions, tau_max_Nm: float, encoder_resolution_rad: float,
                 gravity_m_s2: float):
        self.model = model
        self.params = model.params
        self.options = options
        self.physics_dt_s = options.physics_dt_s
        self.max_substep_s = options.max_substep_s
        n = self.n_active
        self.tau_max_Nm = np.full(n, float(tau_max_Nm))
        self.encoder_resolution_rad = np.full(n, float(encoder_resolution_rad))
        self._tau_shape = (n,)
        self._tau_max = float(tau_max_Nm)
        self._tau_clip = float(tau_max_Nm) if options.saturate else math.inf
        p = self.params
        self._b, self._c, self._ws = p.viscous_Nms, p.coulomb_Nm, p.coulomb_velocity_scale_rad_s
        self._friction = self._b > 0.0 or self._c > 0.0
        self._gravity = float(gravity_m_s2)
        self._n_ticks = 0
        self.substeps_taken = 0
        self._after_step = None
        self._space, self._compiled = None, False      # until the subclass builds its space
        self.set_disturbance(options.disturbance_N)

    # ------------------------------------------------------------------ construction
    def _new_space(self) -> pymunk.Space:
        """A fresh space (a reset rebuilds it, so no warm-started impulse survives)."""
        self._teardown()
        self._space = pymunk.Space()
        self._space.iterations = self.options.iterations
        self._space.gravity = (0.0, -self._gravity)
        self._pivots = []
        self._active = []
        self._ee = None
        self._n_ticks = 0
        self.substeps_taken = 0
        self._memory = np.zeros(1 + self.n_active)   # [h_prev, ω_prev...] of the friction (see advance)
        self._ahead_s = 0.0   # the synchronised instant is this far [s] ahead of the bodies' poses
        return self._space

    def _teardown(self) -> None:
        """Empty the current space before it is dropped.

        Left to the garbage collector, pymunk 7 may free a space and its constraints
        in an order that removes a constraint twice, and Chipmunk aborts the process
        ("Cannot remove a constraint that was not added to the space"). Removing
        every constraint and body first leaves nothing for the finalisers to undo."""
        space = getattr(self, "_space", None)
        self._compiled = False   # the compiled loops hold raw addresses of this space's bodies
        self._after_step = None
        if space is None:
            return
        if space.constraints:
            space.remove(*space.constraints)
        if space.bodies:
            space.remove(*space.bodies)
        self._space = None

    def close(self) -> None:
        """Release the pymunk space (the plant cannot step until the next :meth:`reset`)."""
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
        ``[(body, l0, l1), ...]`` (see :func:`segment_points`; every dynamic body is a link)."""
        self._active = list(active)
        self._ee = ee
        self._links_spec = list(links)
        self._bodies = [b for b, _, _ in links]
        # the hot loops run compiled (robots.chipmunk_loop) when they can
        self._compiled = _FAST and chipmunk_loop.AVAILABLE and chipmunk_loop.poses_work()
        self._after_step = None   # [q..., qd..., x_E, y_E] after the last step, None after a reset
        if self._compiled:   # addresses for the compiled loops (valid while the space and bodies live)
            ptr = chipmunk_loop.pointer
            self._pspace = ptr(self._space._space)
            self._pactive = np.array([ptr(b._body) for b in self._active], dtype=np.uint64)
            self._pbodies = np.array([ptr(b._body) for b in self._bodies], dtype=np.uint64)
            eb, elx, ely = ee
            self._pee, self._ee_local = ptr(eb._body), np.array([elx, ely], dtype=float)
            self._state_buf = np.empty(2 * len(self._active) + 2)
            self._l0 = np.array([l0 for _, l0, _ in links], dtype=float)
            self._l1 = np.array([l1 for _, _, l1 in links], dtype=float)
            P = self._pivots
            self._pivot_args = (np.array([ptr(a._body) for a, _, _, _ in P], dtype=np.uint64),
                                np.array([aa for _, aa, _, _ in P], dtype=float).reshape(-1, 2),
                                np.array([ptr(b._body) for _, _, b, _ in P], dtype=np.uint64),
                                np.array([ab for _, _, _, ab in P], dtype=float).reshape(-1, 2))

    def _sync(self) -> None:
        """Drift the bodies to the synchronised instant (before anything reads their poses)."""
        d = self._ahead_s
        if d != 0.0:
            if self._compiled:
                chipmunk_loop.drift(chipmunk_loop.ADDRESSES, self._pbodies, d)
            else:
                drift_api(self._bodies, d)
            self._ahead_s = 0.0

    def link_segments(self) -> np.ndarray:
        """Current end points of the links [m], shape (n, 2, 2) (the order: see the subclass)."""
        self._sync()
        if self._compiled:
            out = np.empty((self._l0.shape[0], 2, 2))
            chipmunk_loop.segments(chipmunk_loop.ADDRESSES, self._pbodies, self._l0, self._l1, out)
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

    @property
    def disturbance_N(self) -> np.ndarray:
        """The end-effector disturbance force [N]."""
        return np.array([self._fx, self._fy])

    # ------------------------------------------------------------------ stepping
    def substeps_for(self, n_ticks: int) -> tuple[int, float]:
        """``(k, h)``: ``n_ticks`` ticks are integrated as ``k = ceil(n_ticks·physics_dt_s /
        max_substep_s)`` substeps of ``h = n_ticks·physics_dt_s / k`` [s] (a relative 1e-9 is
        forgiven, so that 10 ticks of 1e-4 s are 3 substeps of 1/3 ms)."""
        T = n_ticks * self.physics_dt_s
        k = max(1, math.ceil(T / self.max_substep_s * (1.0 - 1e-9)))
        return k, T / k

    def step(self, tau_Nm, n_substeps: int = 1) -> None:
        """Advance ``n_substeps · physics_dt_s`` (ticks) with the torques ``tau_Nm`` [N·m] held.

        The interval is integrated in :meth:`substeps_for` substeps; before each,
        the torque (clipped to ``±tau_max_Nm`` when ``saturate``) minus the smoothed
        joint friction ``b ω̄ + c tanh(ω̄/ω_s)`` (``ω̄``: the rate extrapolated to the middle
        of the substep) is set on the actuated bodies, and the
        disturbance force on the end-effector.  The state is reported at one instant,
        positions and velocities alike (module docstring).  The compiled loop
        (:func:`robots.chipmunk_loop.advance`) runs when it can; otherwise the same
        operations on pymunk's public API (:func:`advance_api`).

        Raises
        ------
        ParameterError
            A torque is not finite, the count is not an integer >= 1, or the plant is closed.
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
        if type(n_substeps) is not int:
            n_substeps = check_int("n_substeps", n_substeps, lo=1)
        elif n_substeps < 1:
            raise ParameterError(f"n_substeps = {n_substeps!r} is not allowed: expected an integer >= 1")
        k, h = self.substeps_for(n_substeps)
        lead = self._ahead_s - 0.5 * h   # from the state the bodies are in to h/2 behind
        if self._compiled:
            # the compiled loop checks, clips and steps (a non-finite torque is refused below)
            buf = self._state_buf
            if chipmunk_loop.advance(chipmunk_loop.ADDRESSES, self._pspace, self._pactive, tau_Nm, self._tau_clip,
                                     self._pbodies, lead, h, k, self._friction, self._b, self._c, self._ws,
                                     self._memory, self._disturbed, self._fx, self._fy, self._pee, self._ee_local, buf):
                self._n_ticks += n_substeps
                self.substeps_taken += k
                self._ahead_s = 0.5 * h
                self._after_step = state = buf.tolist()
                if not math.isfinite(state[self.n_active]):
                    raise SimulationDiverged(f"{self.model.name} plant state is not finite at t = "
                                             f"{self.t_s:.6g} s")
                return
        taus = tau_Nm.tolist()
        if not all(math.isfinite(t) for t in taus):
            raise ParameterError(f"tau_Nm = {given!r} is not allowed: expected {self.n_active} finite "
                                 "torques [N·m]")
        if self._space is None:
            raise ParameterError("the plant is closed: call reset() before step()")
        held = clip_torques(taus, itertools.repeat(self._tau_clip))
        eb, elx, ely = self._ee
        self._after_step = advance_api(self._space, self._active, held, self._bodies, lead, h, k, self._friction,
                                       self._b, self._c, self._ws, self._memory, self._disturbed, self._fx,
                                       self._fy, eb, elx, ely)
        self._n_ticks += n_substeps
        self.substeps_taken += k
        self._ahead_s = 0.5 * h
        if not math.isfinite(self._active[0].angular_velocity):
            raise SimulationDiverged(f"{self.model.name} plant state is not finite at t = {self.t_s:.6g} s")

    # ------------------------------------------------------------------ readout
    @property
    def t_s(self) -> float:
        """Simulated time since the last reset [s]."""
        return self._n_ticks * self.physics_dt_s

    @property
    def q(self) -> np.ndarray:
        """True active joint angles [rad] (absolute, continuous)."""
        return np.array(self.state_lists()[0])

    @property
    def qd(self) -> np.ndarray:
        """True active joint rates [rad/s]."""
        return np.array(self.state_lists()[1])

    def state_lists(self) -> tuple[list, list]:
        """``(q, qd)`` as lists of floats (what the runner reads at every control tick)."""
        s = self._after_step
        if s is not None:   # as the last step left it
            n = self.n_active
            return s[:n], s[n:2 * n]
        self._sync()
        return [b.angle for b in self._active], [b.angular_velocity for b in self._active]

    def read_encoders(self) -> np.ndarray:
        """Quantised active angles: ``res · round(q / res)`` [rad] (exact when ``res = 0``)."""
        return quantize(self.q, self.encoder_resolution_rad)

    @property
    def p_WE(self) -> np.ndarray:
        """True end-effector position [m], world frame."""
        return np.array(self.p_WE_xy())

    def p_WE_xy(self) -> tuple[float, float]:
        """:attr:`p_WE` as two floats (no array: what the runner samples for the camera)."""
        s = self._after_step
        if s is not None:   # as the last step left it
            return s[-2], s[-1]
        self._sync()
        b, lx, ly = self._ee
        return world_point(b, lx, ly)

    @property
    def v_WE(self) -> np.ndarray:
        """True end-effector velocity [m/s], world frame."""
        self._sync()
        b, lx, ly = self._ee
        c, s = b.rotation_vector
        rx, ry = c * lx - s * ly, s * lx + c * ly
        v, w = b.velocity, b.angular_velocity
        return np.array([v.x - w * ry, v.y + w * rx])

    def loop_gap_m(self) -> float:
        """Largest distance between the two bodies' copies of any pivot [m]."""
        self._sync()
        if self._compiled:
            return chipmunk_loop.pivot_gap(chipmunk_loop.ADDRESSES, *self._pivot_args)
        gap = 0.0
        for a, (ax, ay), b, (bx, by) in self._pivots:
            pa = world_point(a, ax, ay)
            pb = world_point(b, bx, by)
            gap = max(gap, math.hypot(pa[0] - pb[0], pa[1] - pb[1]))
        return gap

    def energy(self) -> float:
        """Kinetic plus gravitational energy of the bodies [J] (y from the world origin)."""
        self._sync()
        g = -self._space.gravity.y
        e = 0.0
        for b in self._space.bodies:
            v = b.velocity
            e += 0.5 * b.mass * (v.x * v.x + v.y * v.y) + 0.5 * b.moment * b.angular_velocity ** 2
            e += b.mass * g * b.position.y
        return e


