"""The plants' hot loops compiled (numba), calling pymunk's Chipmunk functions directly.

A plant's held torque must be re-applied before every substep (Chipmunk clears
``body.torque`` in each ``cpSpaceStep``), so a simulated millisecond is several
``cpSpaceStep`` calls and two or three ``cpBodySetTorque`` calls per substep.  From
Python each call costs ≈ 0.2 µs besides its work; :func:`advance` makes them from
compiled code instead (with the friction and the end-effector disturbance), keeps
the positions synchronised with the velocities (:func:`drift`) and reads the state
the runner needs next (joint angles and rates, the end-effector point).  :func:`segments` (the links the
camera draws) and :func:`pivot_gap` (the loop-closure check) read body poses
the same way.

The C functions are reached through their addresses in pymunk's cffi module,
passed to the kernels as integers and called through typed function pointers
(:func:`_call_void_ptr_f64` ...), so that the compiled code holds no
process-specific constant and is cached on disk like any other kernel.
``cpVect`` results (two doubles returned by value) rely on the 64-bit Unix C
ABI, which :func:`poses_work` checks once at run time.  Everything here is
optional: when numba, the expected pymunk internals or that check fail, the
plants run the same algorithm on pymunk's public API (:mod:`robots.pymunk_common`;
the two agree to round-off: ``tests/robots/test_plant_inputs.py``).
"""

from __future__ import annotations

import math
import sys

import numpy as np

try:
    from llvmlite import ir
    from numba import njit, types
    from numba.extending import intrinsic
    from pymunk._chipmunk_cffi import ffi as _ffi
    from pymunk._chipmunk_cffi import lib as _lib

    def _address(name: str) -> int:
        return int(_ffi.cast("uintptr_t", _ffi.addressof(_lib, name)))

    #: addresses of void cpSpaceStep(cpSpace*, cpFloat), void cpBodySetTorque(cpBody*, cpFloat),
    #: cpFloat cpBodyGetAngularVelocity(const cpBody*), cpVect cpBodyGetPosition(const cpBody*),
    #: cpVect cpBodyGetRotation(const cpBody*), cpFloat cpBodyGetAngle(const cpBody*),
    #: cpVect cpBodyGetVelocity(const cpBody*), void cpBodySetAngle(cpBody*, cpFloat),
    #: void cpBodySetPosition(cpBody*, cpVect), void cpBodySetForce(cpBody*, cpVect)
    ADDRESSES = np.array([_address(f) for f in (
        "cpSpaceStep", "cpBodySetTorque", "cpBodyGetAngularVelocity", "cpBodyGetPosition", "cpBodyGetRotation",
        "cpBodyGetAngle", "cpBodyGetVelocity", "cpBodySetAngle", "cpBodySetPosition", "cpBodySetForce")],
        dtype=np.uint64)
    AVAILABLE = _ffi.sizeof("cpFloat") == 8 and _ffi.sizeof("void *") == 8
except (ImportError, AttributeError, TypeError):  # pragma: no cover - other builds
    AVAILABLE = False
    ADDRESSES = np.zeros(10, dtype=np.uint64)

__all__ = ["AVAILABLE", "ADDRESSES", "advance", "drift", "pivot_gap", "pointer", "poses_work", "segments"]


def pointer(cdata) -> int:
    """The address of a cffi pointer (a ``cpSpace*`` or ``cpBody*``) as an integer."""
    return int(_ffi.cast("uintptr_t", cdata))


if AVAILABLE:
    @intrinsic
    def _call_void_ptr_f64(typingctx, fn, ptr, x):
        """``((void (*)(void *, double)) fn)(ptr, x)``."""
        def codegen(context, builder, signature, args):
            fnty = ir.FunctionType(ir.VoidType(), [ir.IntType(8).as_pointer(), ir.DoubleType()])
            f = builder.inttoptr(args[0], fnty.as_pointer())
            builder.call(f, [builder.inttoptr(args[1], ir.IntType(8).as_pointer()), args[2]])
            return context.get_dummy_value()
        return types.void(types.uint64, types.uint64, types.float64), codegen

    @intrinsic
    def _call_f64_ptr(typingctx, fn, ptr):
        """``((double (*)(void *)) fn)(ptr)``."""
        def codegen(context, builder, signature, args):
            fnty = ir.FunctionType(ir.DoubleType(), [ir.IntType(8).as_pointer()])
            f = builder.inttoptr(args[0], fnty.as_pointer())
            return builder.call(f, [builder.inttoptr(args[1], ir.IntType(8).as_pointer())])
        return types.float64(types.uint64, types.uint64), codegen

    @intrinsic
    def _call_vect_ptr(typingctx, fn, ptr):
        """``((cpVect (*)(void *)) fn)(ptr)`` as a tuple ``(x, y)``.

        A struct of two doubles returned by value is ``{double, double}`` in
        LLVM's C calling convention on the 64-bit Unix ABIs (x86-64 and AArch64:
        two floating-point registers); :func:`poses_work` checks it at run time.
        """
        vect = types.UniTuple(types.float64, 2)

        def codegen(context, builder, signature, args):
            d = ir.DoubleType()
            fnty = ir.FunctionType(ir.LiteralStructType([d, d]), [ir.IntType(8).as_pointer()])
            f = builder.inttoptr(args[0], fnty.as_pointer())
            v = builder.call(f, [builder.inttoptr(args[1], ir.IntType(8).as_pointer())])
            return context.make_tuple(builder, vect, [builder.extract_value(v, 0), builder.extract_value(v, 1)])
        return vect(types.uint64, types.uint64), codegen

    @njit(cache=True)
    def segments(fns, bodies, l0, l1, out):  # pragma: no cover - compiled
        """World end points ``out[i] = [p_i + R_i (l0_i, 0), p_i + R_i (l1_i, 0)]`` (n, 2, 2) [m]
        of segments on the local x axes of ``bodies`` (uint64 :func:`pointer` values)."""
        get_p, get_r = fns[3], fns[4]
        for i in range(bodies.shape[0]):
            px, py = _call_vect_ptr(get_p, bodies[i])
            c, s = _call_vect_ptr(get_r, bodies[i])
            out[i, 0, 0] = px + c * l0[i]
            out[i, 0, 1] = py + s * l0[i]
            out[i, 1, 0] = px + c * l1[i]
            out[i, 1, 1] = py + s * l1[i]

    @njit(cache=True)
    def pivot_gap(fns, bodies_a, anchors_a, bodies_b, anchors_b):  # pragma: no cover - compiled
        """Largest distance [m] between ``p_a + R_a anchor_a`` and ``p_b + R_b anchor_b`` over the pivots."""
        get_p, get_r = fns[3], fns[4]
        gap = 0.0
        for i in range(bodies_a.shape[0]):
            pax, pay = _call_vect_ptr(get_p, bodies_a[i])
            ca, sa = _call_vect_ptr(get_r, bodies_a[i])
            pbx, pby = _call_vect_ptr(get_p, bodies_b[i])
            cb, sb = _call_vect_ptr(get_r, bodies_b[i])
            ax, ay, bx, by = anchors_a[i, 0], anchors_a[i, 1], anchors_b[i, 0], anchors_b[i, 1]
            dx = (pax + ca * ax - sa * ay) - (pbx + cb * bx - sb * by)
            dy = (pay + sa * ax + ca * ay) - (pby + sb * bx + cb * by)
            gap = max(gap, math.sqrt(dx * dx + dy * dy))
        return gap

    @intrinsic
    def _call_void_ptr_f64_f64(typingctx, fn, ptr, x, y):
        """``((void (*)(void *, cpVect)) fn)(ptr, (cpVect){x, y})``.

        A ``cpVect`` passed by value is two doubles in two floating-point registers on
        the 64-bit Unix ABIs (x86-64: two SSE eightbytes; AArch64: a homogeneous
        aggregate), i.e. the same as two ``double`` arguments; :func:`poses_work` checks it.
        """
        def codegen(context, builder, signature, args):
            d = ir.DoubleType()
            fnty = ir.FunctionType(ir.VoidType(), [ir.IntType(8).as_pointer(), d, d])
            f = builder.inttoptr(args[0], fnty.as_pointer())
            builder.call(f, [builder.inttoptr(args[1], ir.IntType(8).as_pointer()), args[2], args[3]])
            return context.get_dummy_value()
        return types.void(types.uint64, types.uint64, types.float64, types.float64), codegen

    @njit(cache=True)
    def drift(fns, bodies, d):  # pragma: no cover - compiled
        """Move every body along its velocity for ``d`` [s]: ``θ += d ω``, ``p += d v``
        (velocities unchanged; see :func:`advance`)."""
        get_w, get_p, get_a, get_v, set_a, set_p = fns[2], fns[3], fns[5], fns[6], fns[7], fns[8]
        for i in range(bodies.shape[0]):
            b = bodies[i]
            a = _call_f64_ptr(get_a, b)
            w = _call_f64_ptr(get_w, b)
            px, py = _call_vect_ptr(get_p, b)
            vx, vy = _call_vect_ptr(get_v, b)
            _call_void_ptr_f64(set_a, b, a + d * w)
            _call_void_ptr_f64_f64(set_p, b, px + d * vx, py + d * vy)

    @njit(cache=True)
    def advance(fns, space, active, taus, tau_max, bodies, lead, h, k, friction, b_visc, c_coul, w_s, memory,
                disturbed, fx, fy, ee, ee_local, state):  # pragma: no cover - compiled
        """``k`` Chipmunk substeps of ``h`` [s] with the torque ``clip(taus[i], ±tau_max)`` [N·m]
        held on ``active[i]``; ``state`` read as if the bodies were drifted by ``+h/2``.

        Chipmunk's step is semi-implicit Euler: positions move with the old
        velocities, then the velocities are updated.  Read right after a step, its
        positions therefore lag its velocities by half a substep.  The plant removes
        the lag: before the substeps every body in ``bodies`` is drifted by ``lead``
        along its velocity (``−h/2`` from a synchronised state, ``(h_prev − h)/2``
        from the previous call's, 0 when the substep is unchanged), and the state is
        read ``h/2`` ahead (:func:`drift` does it on the bodies when the plant needs
        their poses).  The composition is the drift-kick-drift leapfrog (second
        order), so the substep may change from one call to the next.  (Chipmunk
        warm-starts each substep's solver from the last one's impulses scaled by the
        ratio of the substeps: a large change of substep, 0.1 ms between runs of
        1/3 ms, leaves the 20 iterations less converged.)

        Before every substep the torque ``τ_i − b ω̄_i − c tanh(ω̄_i/ω_s)`` is set on
        ``active[i]`` (when ``friction``), with the rate extrapolated to the middle of
        the substep, ``ω̄ = ω + (h/2)(ω − ω_prev)/h_prev`` (second order, as the rest
        of the step; ``memory = [h_prev, ω_prev...]`` carries them from substep to
        substep and from call to call, ``h_prev = 0`` after a reset: ``ω̄ = ω``),
        and, when ``disturbed``, the force ``(fx, fy)`` [N] on the body ``ee`` with
        the torque ``r × F`` of its point ``ee_local``, ``r`` taken at the pose the
        substep's drift reaches (``θ + h ω``, where Chipmunk evaluates the forces).

        ``fns`` is :data:`ADDRESSES`; ``space``, ``active``, ``bodies`` and ``ee``
        (uint64) are :func:`pointer` values.  Returns False (and does nothing) when a
        torque is not finite; else True, with ``state`` (2m + 2) filled at the end:
        the m angles [rad] and the m rates [rad/s] of ``active`` and the world point
        [m] of ``ee_local`` on ``ee``, all at the synchronised instant.
        """
        m = active.shape[0]
        held = np.empty(m)
        for i in range(m):
            t = taus[i]
            if not math.isfinite(t):
                return False
            held[i] = -tau_max if t < -tau_max else (tau_max if t > tau_max else t)
        step, set_torque, get_w, get_p, get_a, get_v, set_f = fns[0], fns[1], fns[2], fns[3], fns[5], fns[6], fns[9]
        lx, ly = ee_local[0], ee_local[1]
        if lead != 0.0:
            drift(fns, bodies, lead)
        for _ in range(k):
            for i in range(m):
                t = held[i]
                if friction:
                    w = _call_f64_ptr(get_w, active[i])
                    wm = w + 0.5 * h * (w - memory[1 + i]) / memory[0] if memory[0] > 0.0 else w
                    memory[1 + i] = w
                    t = t - b_visc * wm - c_coul * math.tanh(wm / w_s)
                _call_void_ptr_f64(set_torque, active[i], t)
            if friction:
                memory[0] = h
            if disturbed:
                a = _call_f64_ptr(get_a, ee) + h * _call_f64_ptr(get_w, ee)
                c, s = math.cos(a), math.sin(a)
                rx, ry = c * lx - s * ly, s * lx + c * ly
                _call_void_ptr_f64_f64(set_f, ee, fx, fy)
                _call_void_ptr_f64(set_torque, ee, rx * fy - ry * fx)
            _call_void_ptr_f64(step, space, h)
        d = 0.5 * h
        for i in range(m):
            w = _call_f64_ptr(get_w, active[i])
            state[i] = _call_f64_ptr(get_a, active[i]) + d * w
            state[m + i] = w
        a = _call_f64_ptr(get_a, ee) + d * _call_f64_ptr(get_w, ee)
        px, py = _call_vect_ptr(get_p, ee)
        vx, vy = _call_vect_ptr(get_v, ee)
        c, s = math.cos(a), math.sin(a)
        state[2 * m] = px + d * vx + c * lx - s * ly
        state[2 * m + 1] = py + d * vy + s * lx + c * ly
        return True


else:  # pragma: no cover
    advance = drift = segments = pivot_gap = None

_POSES_OK: bool | None = None


def poses_work() -> bool:
    """Whether the compiled kernels read and write body poses right on this machine (checked once,
    against pymunk's own accessors, on a body with a known pose and velocity)."""
    global _POSES_OK
    if _POSES_OK is None:
        _POSES_OK = False
        if AVAILABLE and sys.platform != "win32":   # Windows returns 16-byte structs through memory
            import pymunk
            body = pymunk.Body(1.0, 1.0)
            body.position, body.angle = (0.25, -1.5), 0.7
            body.velocity, body.angular_velocity = (3.0, -5.0), 2.0
            out = np.zeros((1, 2, 2))
            ptr = np.array([pointer(body._body)], dtype=np.uint64)
            segments(ADDRESSES, ptr, np.array([-0.5]), np.array([2.0]), out)
            c, s = body.rotation_vector
            want = [[0.25 - 0.5 * c, -1.5 - 0.5 * s], [0.25 + 2.0 * c, -1.5 + 2.0 * s]]
            reads = bool(np.allclose(out[0], want, rtol=0, atol=1e-15))
            drift(ADDRESSES, ptr, 0.5)   # θ = 0.7 + 0.5·2, p = (0.25 + 0.5·3, −1.5 − 0.5·5)
            p = body.position
            writes = abs(body.angle - 1.7) < 1e-15 and abs(p.x - 1.75) < 1e-15 and abs(p.y + 4.0) < 1e-15
            _POSES_OK = reads and writes
    return _POSES_OK
