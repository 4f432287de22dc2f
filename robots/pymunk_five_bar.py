"""The five-bar as a pymunk plant, built from the same :class:`FiveBarParams` as the model.

Four link bodies (cranks 2, 5 and couplers 3, 4; origin at each CG, x along the
link from its proximal joint) and five pivots with ``error_bias = 0``: ground–2
at (L1, 0), ground–5 at A = (0, 0), 2–3 at B, 5–4 at D and 3–4 at P.  The
actuator torques act on the cranks (the reaction on the static ground is
dropped, which is exact).  Implements :class:`vservo.contracts.Plant`.
"""

from __future__ import annotations

import math

import numpy as np

from robots import five_bar_dynamics as fd
from robots.planar_geometry import floats
from robots.pymunk_common import PlantOptions, PymunkPlant, link_body, place_link

__all__ = ["FiveBarPlant"]


class FiveBarPlant(PymunkPlant):
    """pymunk five-bar.

    Parameters
    ----------
    model : robots.five_bar.FiveBar
        The analytic model whose parameters (and FK, for :meth:`reset`) are used.
    **options
        Fields of :class:`robots.pymunk_common.PlantOptions`.

    Attributes
    ----------
    physics_dt_s, n_active, tau_max_Nm, encoder_resolution_rad
        As in the ``Plant`` protocol (resolution: 2π/132000 rad).
    """

    n_active = 2

    def __init__(self, model, **options):
        p = model.params
        super().__init__(model, PlantOptions(**options), p.tau_max_Nm, p.encoder_resolution_rad, p.gravity_m_s2)
        self.reset()

    def reset(self, q=None, qd=None) -> None:
        """Rebuild the mechanism at the active angles ``q = (θ2, θ5)`` [rad] with rates ``qd`` [rad/s].

        The passive links follow from FK in ``params.assembly_mode`` and the
        passive rates (eqs. 24–25); default ``q`` is ``model.home()``, ``qd`` zero.

        Raises
        ------
        UnreachablePoint
            The loop cannot close at ``q``.
        SingularConfiguration
            ``q`` is a parallel singularity (passive rates undefined).
        """
        p, k = self.params, self.model._k
        t2, t5 = floats("q", self.model.home() if q is None else q, 2)
        w2, w5 = (0.0, 0.0) if qd is None else floats("qd", qd, 2)
        st = fd.fk_state(k, t2, t5)
        j3a, j3b, j4a, j4b = fd.passive_rows(k, st)
        c2, s2, c5, s5, c3, s3, c4, s4 = st[:8]
        t3, t4 = math.atan2(s3, c3), math.atan2(s4, c4)
        w3, w4 = j3a * w2 + j3b * w5, j4a * w2 + j4b * w5
        space = self._new_space()
        Jr = p.rotor_inertia_joint_kgm2
        b2 = link_body(p.m2_kg, p.I2_kgm2 + Jr)
        b3 = link_body(p.m3_kg, p.I3_kgm2)
        b4 = link_body(p.m4_kg, p.I4_kgm2)
        b5 = link_body(p.m5_kg, p.I5_kgm2 + Jr)
        L1, L2, L3, L4, L5 = p.L1_m, p.L2_m, p.L3_m, p.L4_m, p.L5_m
        r2, r3, r4, r5 = p.r2_cg_m, p.r3_cg_m, p.r4_cg_m, p.r5_cg_m
        Bx, By = L1 + L2 * c2, L2 * s2
        Dx, Dy = L5 * c5, L5 * s5
        place_link(b2, L1, 0.0, 0.0, 0.0, t2, w2, r2)
        place_link(b5, 0.0, 0.0, 0.0, 0.0, t5, w5, r5)
        place_link(b3, Bx, By, -L2 * w2 * s2, L2 * w2 * c2, t3, w3, r3)
        place_link(b4, Dx, Dy, -L5 * w5 * s5, L5 * w5 * c5, t4, w4, r4)
        space.add(b2, b3, b4, b5)
        ground = space.static_body
        self._pivot(ground, (L1, 0.0), b2, (-r2, 0.0))
        self._pivot(ground, (0.0, 0.0), b5, (-r5, 0.0))
        self._pivot(b2, (L2 - r2, 0.0), b3, (-r3, 0.0))
        self._pivot(b5, (L5 - r5, 0.0), b4, (-r4, 0.0))
        self._pivot(b3, (L3 - r3, 0.0), b4, (L4 - r4, 0.0))
        self._links = [(b2, r2, L2), (b3, r3, L3), (b4, r4, L4), (b5, r5, L5)]
        self._finish_build([b2, b5], (b3, L3 - r3, 0.0), [(b, -r, L - r) for b, r, L in self._links])

    @property
    def passive_angles(self) -> np.ndarray:
        """True coupler angles ``(θ3, θ4)`` [rad], absolute."""
        self._sync()
        return np.array([self._links[1][0].angle, self._links[2][0].angle])

    def link_segments(self) -> np.ndarray:
        """Current link endpoints (proximal, distal) of links 2, 3, 4, 5 [m], shape (4, 2, 2)."""
        return super().link_segments()
