"""The 3-RRR as a pymunk plant, built from the same :class:`ThreeRRRParams` as the model.

Six link bodies (origin at each CG, uniform bars: CG at L/2), three ground
pivots at ``B_i``, three elbow pivots and two pins that join the distal tips
directly (distal 1–2 and 1–3; a light hub body would open 0.5 mm gaps).
The reflected rotor inertia ``J_r N²`` is added to each proximal body.  No
gravity (horizontal plane).  Implements :class:`vservo.contracts.Plant`.
"""

from __future__ import annotations

import math

import numpy as np

from robots import three_rrr_dynamics as td
from robots.planar_geometry import floats
from robots.pymunk_common import PlantOptions, PymunkPlant, link_body, place_link
from vsbase.actuators import quantize
from vsbase.errors import ParameterError

__all__ = ["ThreeRRRPlant"]


class ThreeRRRPlant(PymunkPlant):
    """pymunk 3-RRR.

    Parameters
    ----------
    model : robots.three_rrr.ThreeRRR
        The analytic model whose parameters (and IK/FK, for :meth:`reset`) are used.
    **options
        Fields of :class:`robots.pymunk_common.PlantOptions`.
    """

    n_active = 3

    def __init__(self, model, **options):
        p = model.params
        super().__init__(model, PlantOptions(**options), p.tau_max_Nm, p.encoder_resolution_rad, 0.0)
        self.reset()

    def reset(self, q=None, qd=None) -> None:
        """Rebuild at the active angles ``q`` (3,) [rad] with active rates ``qd`` (3,) [rad/s].

        ``X`` comes from FK, then every joint from per-arm IK at ``X``; ``Ẋ = S⁺ q̇``.
        Default: the workspace centre at rest.

        Raises
        ------
        ParameterError
            ``q`` or ``qd`` is not loop-consistent (off by more than 1e-6 rad or
            1e-6 rad/s·(1 + |q̇|) from its projection onto the mechanism).
        """
        if q is None:
            x, y = (float(v) for v in self.model.workspace_center())
        else:
            qa = floats("q", q, 3)
            x, y = td.fk_point(self.model._k, *qa)
            qi = self.model.ik((x, y), q_near=qa)
            err = float(np.max(np.abs(qi - np.array(qa))))
            if err > 1e-6:
                raise ParameterError(f"q = {q!r} is not allowed: not loop-consistent (arm angles off by {err:.3g} "
                                     f"rad from the mechanism through X = ({x:.6g}, {y:.6g}) m)")
        v = (0.0, 0.0)
        if qd is not None:
            w = np.array(floats("qd", qd, 3))
            S = np.array(td.task_terms(self.model._k, x, y, 0.0, 0.0, with_c=False)[7]).reshape(3, 2)
            v = np.linalg.lstsq(S, w, rcond=None)[0]
            res = float(np.max(np.abs(S @ v - w)))
            if res > 1e-6 * (1.0 + float(np.max(np.abs(w)))):
                raise ParameterError(f"qd = {qd!r} is not allowed: not loop-consistent (residual {res:.3g} rad/s)")
        self.reset_task((x, y), v, q_near=None if q is None else q)

    def reset_task(self, p_WE, v_WE=(0.0, 0.0), q_near=None) -> None:
        """Rebuild with the end-effector at ``p_WE`` [m] moving at ``v_WE`` [m/s] (per-arm IK)."""
        x, y = floats("p_WE", p_WE, 2)
        vx, vy = floats("v_WE", v_WE, 2)
        p, m = self.params, self.model
        q, a = m.ik_arms((x, y), q_near=q_near)
        W = m.W((x, y))
        rates = W @ np.array([vx, vy])
        L, h = p.L_m, 0.5 * p.L_m
        space = self._new_space()
        ground = space.static_body
        self._prox, self._dist = [], []
        for i, (bx, by) in enumerate(p.bases_W_m):
            qi, ai, wq, wa = float(q[i]), float(a[i]), float(rates[i]), float(rates[3 + i])
            bp = link_body(p.m_proximal_kg, p.m_proximal_kg * L * L / 12.0 + p.rotor_inertia_joint_kgm2)
            bd = link_body(p.m_distal_kg, p.m_distal_kg * L * L / 12.0)
            place_link(bp, bx, by, 0.0, 0.0, qi, wq, h)
            ex, ey = bx + L * math.cos(qi), by + L * math.sin(qi)
            place_link(bd, ex, ey, -L * wq * math.sin(qi), L * wq * math.cos(qi), qi + ai, wq + wa, h)
            space.add(bp, bd)
            self._pivot(ground, (bx, by), bp, (-h, 0.0))
            self._pivot(bp, (h, 0.0), bd, (-h, 0.0))
            self._prox.append(bp)
            self._dist.append(bd)
        self._pivot(self._dist[0], (h, 0.0), self._dist[1], (h, 0.0))
        self._pivot(self._dist[0], (h, 0.0), self._dist[2], (h, 0.0))
        self._finish_build(self._prox, (self._dist[0], h, 0.0), [(b, -h, h) for b in self._prox + self._dist])

    @property
    def q_passive(self) -> np.ndarray:
        """True passive relative angles ``α_i = θ_distal,i − q_i`` [rad]."""
        self._sync()
        return np.array([d.angle - b.angle for b, d in zip(self._prox, self._dist)])

    def read_passive_encoders(self) -> np.ndarray:
        """Quantised passive angles (4096-count absolute encoders) [rad]."""
        return quantize(self.q_passive, self.encoder_resolution_rad)

    def link_segments(self) -> np.ndarray:
        """Current link endpoints of proximal 1–3 then distal 1–3 [m], shape (6, 2, 2)."""
        return super().link_segments()
