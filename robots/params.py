"""Frozen, validated parameter sets of the two robots (SI units throughout).

Both classes are ``@dataclass(frozen=True)``; ``__post_init__`` refuses
non-positive lengths, masses and inertias, branch choices other than ±1 and a
geometry that cannot close, with a :class:`vsbase.errors.ParameterError` that
names the field, the value and what is allowed.  Build them from TOML with
``vsbase.params.from_mapping(FiveBarParams, table)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vsbase.errors import ParameterError
from vsbase.params import check_choice, check_finite, check_int, check_nonnegative, check_positive

__all__ = ["FiveBarParams", "ThreeRRRParams", "joint_friction_Nm"]


def joint_friction_Nm(p, w_rad_s):
    """Active-joint friction ``τ_f = b ω + c tanh(ω/ω_s)`` [N·m] at the rates ``ω`` [rad/s].

    ``p`` is a :class:`FiveBarParams` or :class:`ThreeRRRParams` (``b =
    viscous_Nms``, ``c = coulomb_Nm``, ``ω_s = coulomb_velocity_scale_rad_s``);
    the torque opposes the motion when subtracted.  Floats in, a float out;
    arrays in, an array out.  (The pymunk plants inline the same formula in
    their substep loop.)
    """
    w = np.asarray(w_rad_s, dtype=float)
    out = p.viscous_Nms * w + p.coulomb_Nm * np.tanh(w / p.coulomb_velocity_scale_rad_s)
    return float(out) if out.ndim == 0 else out


def _check_friction(p) -> None:
    check_nonnegative("viscous_Nms", p.viscous_Nms)
    check_nonnegative("coulomb_Nm", p.coulomb_Nm)
    check_positive("coulomb_velocity_scale_rad_s", p.coulomb_velocity_scale_rad_s)


@dataclass(frozen=True)
class FiveBarParams:
    """The 2-RR five-bar of seed 000 (Tables 1 and 2), in SI units.

    Geometry: the left crank (link 5, actuated angle θ5) pivots at
    A = (0, 0), the right crank (link 2, actuated θ2) at (L1, 0); coupler 3 hangs
    from the tip of crank 2, coupler 4 from the tip of crank 5 and both meet at the
    end-effector P.  All angles are absolute, from +x.  Centres of gravity lie on
    the link axes (β_i = 0) at ``r*_cg_m`` from the proximal joint.

    Attributes
    ----------
    L1_m .. L5_m : float
        Link lengths [m] (Table 1: 200, 150, 300, 300, 150 mm).
    m2_kg .. m5_kg : float
        Link masses [kg] (Table 2).
    I2_kgm2 .. I5_kgm2 : float
        Link inertias about the CG [kg·m²] (Table 2: 186.95, 1589.29, 1517.91,
        186.95 kg·mm²).
    r2_cg_m .. r5_cg_m : float
        CG distance from the proximal joint [m] (Table 2: 80.43, 124.92, 122.84,
        80.43 mm).
    gravity_m_s2 : float
        Gravity along −y [m/s²] (9.8; the robot moves in a vertical plane).
    tau_max_Nm : float
        Continuous actuator torque limit [N·m] (1.7: Kt = 25.9 mN·m/A, GP-32
        66:1 gearhead at 50 % efficiency, seed 000 §3).
    encoder_ppr, gear_ratio, quadrature : int, float, int
        500 pulses/rev motor encoder behind the 66:1 gear, decoded ×4
        (quadrature, our choice): 500·4·66 = 132000 counts per joint turn,
        one count = 2π/132000 = 4.76e-5 rad.
    rotor_inertia_kgm2 : float
        Motor rotor inertia [kg·m²], reflected as ``rotor_inertia·gear_ratio²``
        onto each crank.  Default 0: the paper's model (Table 2) omits it.
    viscous_Nms, coulomb_Nm, coulomb_velocity_scale_rad_s : float
        Active-joint friction ``τ_f = b·ω + c·tanh(ω/ω_s)`` [N·m]; default 0
        (passive joints are frictionless).
    working_mode : (int, int) or None
        IK branch of each leg: the signs of sin(θ3−θ2) and sin(θ4−θ5).  (1, −1)
        is the mode reached from θ2 = 0°, θ5 = 180° with P above the crank tips.
        None (the default) takes the legs of the assembly mode's home: (1, −1) for
        ``assembly_mode = 1``, (−1, 1) for the hanging mode, so that IK, FK and the
        task-space terms describe the same configuration.
    assembly_mode : int
        FK branch: sign of sin(θ3−θ4).  +1 = P above the line joining the crank
        tips (working mode), −1 = the hanging assembly mode.
    singular_tol : float
        |sin| below which a serial or parallel singularity is declared
        (:class:`~vsbase.errors.SingularConfiguration`).
    """

    L1_m: float = 0.200
    L2_m: float = 0.150
    L3_m: float = 0.300
    L4_m: float = 0.300
    L5_m: float = 0.150
    m2_kg: float = 0.079
    m3_kg: float = 0.196
    m4_kg: float = 0.194
    m5_kg: float = 0.079
    I2_kgm2: float = 186.95e-6
    I3_kgm2: float = 1589.29e-6
    I4_kgm2: float = 1517.91e-6
    I5_kgm2: float = 186.95e-6
    r2_cg_m: float = 0.08043
    r3_cg_m: float = 0.12492
    r4_cg_m: float = 0.12284
    r5_cg_m: float = 0.08043
    gravity_m_s2: float = 9.8
    tau_max_Nm: float = 1.7
    encoder_ppr: int = 500
    gear_ratio: float = 66.0
    quadrature: int = 4
    rotor_inertia_kgm2: float = 0.0
    viscous_Nms: float = 0.0
    coulomb_Nm: float = 0.0
    coulomb_velocity_scale_rad_s: float = 0.01
    working_mode: tuple[int, int] | None = None
    assembly_mode: int = 1
    singular_tol: float = 1e-6

    def __post_init__(self) -> None:
        for i in range(1, 6):
            check_positive(f"L{i}_m", getattr(self, f"L{i}_m"))
        for i in range(2, 6):
            check_positive(f"m{i}_kg", getattr(self, f"m{i}_kg"))
            check_positive(f"I{i}_kgm2", getattr(self, f"I{i}_kgm2"))
            check_finite(f"r{i}_cg_m", getattr(self, f"r{i}_cg_m"))
        if check_finite("gravity_m_s2", self.gravity_m_s2) < 0.0:
            raise ParameterError(f"gravity_m_s2 = {self.gravity_m_s2!r} is not allowed: expected a magnitude "
                                 ">= 0 [m/s²] (gravity acts along −y; 9.8 is the seed's −9.8 m/s² along y)")
        check_positive("tau_max_Nm", self.tau_max_Nm)
        check_int("encoder_ppr", self.encoder_ppr, lo=1)
        check_positive("gear_ratio", self.gear_ratio)
        check_choice("quadrature", self.quadrature, (1, 2, 4))
        check_nonnegative("rotor_inertia_kgm2", self.rotor_inertia_kgm2)
        _check_friction(self)
        check_choice("assembly_mode", self.assembly_mode, (1, -1))
        wm = ((1, -1) if self.assembly_mode == 1 else (-1, 1)) if self.working_mode is None \
            else tuple(self.working_mode)
        if len(wm) != 2:
            raise ParameterError(f"working_mode = {self.working_mode!r} is not allowed: expected two signs (±1, ±1)")
        for k, s in zip(("working_mode[0]", "working_mode[1]"), wm):
            check_choice(k, s, (1, -1))
        object.__setattr__(self, "working_mode", wm)
        check_positive("singular_tol", self.singular_tol)
        # the loop must close somewhere: the crank-tip distance ranges over
        # [|L1 - L2 - L5|, L1 + L2 + L5] (circle sums), the couplers span [|L3-L4|, L3+L4]
        d_min = max(0.0, self.L1_m - self.L2_m - self.L5_m, self.L2_m - self.L1_m - self.L5_m,
                    self.L5_m - self.L1_m - self.L2_m)
        d_max = self.L1_m + self.L2_m + self.L5_m
        if d_min >= self.L3_m + self.L4_m or d_max <= abs(self.L3_m - self.L4_m):
            raise ParameterError(
                f"L1_m, L2_m, L3_m, L4_m, L5_m = ({self.L1_m}, {self.L2_m}, {self.L3_m}, {self.L4_m}, "
                f"{self.L5_m}) m is not allowed: the five-bar cannot close "
                f"(crank tips are {d_min:g}..{d_max:g} m apart, the couplers "
                f"reach {abs(self.L3_m - self.L4_m):g}..{self.L3_m + self.L4_m:g} m)")

    @property
    def encoder_counts_per_rev(self) -> float:
        """Encoder counts per joint revolution: ``ppr · quadrature · gear_ratio``."""
        return self.encoder_ppr * self.quadrature * self.gear_ratio

    @property
    def encoder_resolution_rad(self) -> float:
        """One encoder count at the joint [rad]."""
        return 2.0 * math.pi / self.encoder_counts_per_rev

    @property
    def rotor_inertia_joint_kgm2(self) -> float:
        """Rotor inertia reflected at the crank, ``J_r·N²`` [kg·m²]."""
        return self.rotor_inertia_kgm2 * self.gear_ratio ** 2


@dataclass(frozen=True)
class ThreeRRRParams:
    """The redundantly actuated 3-RRR of seed 001 with the lab's defaults (below).

    Arm i: actuated base joint at ``B_i`` (absolute angle ``q_i``), proximal link
    ``L``, passive relative joint ``α_i``, distal link ``L``; the three distal tips
    share one pin at ``X = B_i + L e(q_i) + L e(q_i + α_i)``.  Horizontal plane, no
    gravity.

    Attributes
    ----------
    L_m : float
        Link length [m] (seed: 15 cm, every link).
    base_circumradius_m : float
        The bases sit on an equilateral triangle of this circumradius [m] (0.18)
        centred at ``center_W_m``, at polar angles ``base_angles_deg``
        (210°, 330°, 90°: arm 1 lower left, arm 2 lower right, arm 3 on top).
    m_proximal_kg, m_distal_kg : float
        Uniform bars [kg] (0.10, 0.08): CG at L/2, inertia m L²/12 about the CG.
    rotor_inertia_kgm2, belt_ratio : float
        Motor rotor inertia [kg·m²] (1.0e-5) behind the 3.6:1 timing belt; the
        joint sees ``J_r·N² = 1.296e-4 kg·m²`` added to the proximal link.
    tau_max_Nm : float
        Actuator limit [N·m] at the joint.  The seed gives none; 1.0 N·m is our
        documented default (≈ 0.28 N·m at the motor through the belt).
    encoder_counts_per_rev : int
        Absolute encoders, 4096 counts per joint turn on every joint (active and
        passive; seed 001 §IV): one count = 1.53e-3 rad.
    viscous_Nms, coulomb_Nm, coulomb_velocity_scale_rad_s : float
        Active-joint friction ``τ_f = b·ω + c·tanh(ω/ω_s)``; default 0 (the seed
        neglects passive-joint friction, so do we).
    branches : (int, int, int)
        IK branch of each arm: the sign of ``sin α_i``.  (1, 1, 1) keeps the
        120° symmetry, so S is isotropic at the centre (SᵀS ∝ I).
    singular_tol : float
        |sin α_i| below which an arm is declared singular.
    fk_consistency_tol_m : float
        FK uses two arms and checks that the third arm's elbow is ``L`` from the
        result within this tolerance [m] (2 mm: a few encoder counts × L).
    """

    L_m: float = 0.15
    base_circumradius_m: float = 0.18
    base_angles_deg: tuple[float, float, float] = (210.0, 330.0, 90.0)
    center_W_m: tuple[float, float] = (0.0, 0.0)
    m_proximal_kg: float = 0.10
    m_distal_kg: float = 0.08
    rotor_inertia_kgm2: float = 1.0e-5
    belt_ratio: float = 3.6
    tau_max_Nm: float = 1.0
    encoder_counts_per_rev: int = 4096
    viscous_Nms: float = 0.0
    coulomb_Nm: float = 0.0
    coulomb_velocity_scale_rad_s: float = 0.01
    branches: tuple[int, int, int] = (1, 1, 1)
    singular_tol: float = 1e-6
    fk_consistency_tol_m: float = 2e-3

    def __post_init__(self) -> None:
        check_positive("L_m", self.L_m)
        check_positive("base_circumradius_m", self.base_circumradius_m)
        ang = tuple(self.base_angles_deg)
        if len(ang) != 3:
            raise ParameterError(f"base_angles_deg = {self.base_angles_deg!r} is not allowed: expected 3 angles")
        for i, a in enumerate(ang):
            check_finite(f"base_angles_deg[{i}]", a)
        object.__setattr__(self, "base_angles_deg", tuple(float(a) for a in ang))
        c = tuple(self.center_W_m)
        if len(c) != 2:
            raise ParameterError(f"center_W_m = {self.center_W_m!r} is not allowed: expected (x, y)")
        for i, v in enumerate(c):
            check_finite(f"center_W_m[{i}]", v)
        object.__setattr__(self, "center_W_m", tuple(float(v) for v in c))
        check_positive("m_proximal_kg", self.m_proximal_kg)
        check_positive("m_distal_kg", self.m_distal_kg)
        check_nonnegative("rotor_inertia_kgm2", self.rotor_inertia_kgm2)
        check_positive("belt_ratio", self.belt_ratio)
        check_positive("tau_max_Nm", self.tau_max_Nm)
        check_int("encoder_counts_per_rev", self.encoder_counts_per_rev, lo=1)
        _check_friction(self)
        br = tuple(self.branches)
        if len(br) != 3:
            raise ParameterError(f"branches = {self.branches!r} is not allowed: expected three signs")
        for i, s in enumerate(br):
            check_choice(f"branches[{i}]", s, (1, -1))
        object.__setattr__(self, "branches", br)
        check_positive("singular_tol", self.singular_tol)
        check_positive("fk_consistency_tol_m", self.fk_consistency_tol_m)
        # the centre must be reachable by every arm, away from the boundary 2L
        if self.base_circumradius_m >= 2.0 * self.L_m:
            raise ParameterError(
                f"base_circumradius_m = {self.base_circumradius_m!r} is not allowed: the arms (2·L_m = "
                f"{2 * self.L_m:g} m) cannot close at the centre; expected < 2·L_m")

    @property
    def bases_W_m(self) -> tuple[tuple[float, float], ...]:
        """Base joints ``B_i`` [m], world frame."""
        cx, cy = self.center_W_m
        R = self.base_circumradius_m
        return tuple((cx + R * math.cos(math.radians(a)), cy + R * math.sin(math.radians(a)))
                     for a in self.base_angles_deg)

    @property
    def encoder_resolution_rad(self) -> float:
        """One count of the absolute joint encoders [rad]."""
        return 2.0 * math.pi / self.encoder_counts_per_rev

    @property
    def rotor_inertia_joint_kgm2(self) -> float:
        """Rotor inertia reflected at the base joint, ``J_r·N²`` [kg·m²]."""
        return self.rotor_inertia_kgm2 * self.belt_ratio ** 2

    @property
    def arm_constants(self) -> tuple[float, float, float]:
        """``(l, b, g)`` of the open-chain arm model, seed 001 eq. (1) [kg·m²].

        ``l = m1 r1² + I1 + m2 (L² + r2²) + I2 + J_r N²``, ``b = m2 L r2``,
        ``g = m2 r2² + I2`` with uniform bars (``r = L/2``, ``I = m L²/12``).
        """
        L = self.L_m
        m1, m2 = self.m_proximal_kg, self.m_distal_kg
        r1 = r2 = 0.5 * L
        I1, I2 = m1 * L * L / 12.0, m2 * L * L / 12.0
        l = m1 * r1 * r1 + I1 + m2 * (L * L + r2 * r2) + I2 + self.rotor_inertia_joint_kgm2
        return l, m2 * L * r2, m2 * r2 * r2 + I2
