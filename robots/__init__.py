"""Robots of the lab: the 2-RR five-bar (seed 000) and the redundant 3-RRR (seed 001).

Each robot is an analytic model (kinematics, joint/task-space dynamics on plain
floats) plus a pymunk plant built from the same frozen parameter set::

    import robots
    fb = robots.five_bar()                 # FiveBarParams() defaults (seed 000)
    q = fb.ik((0.0775, 0.35))              # (θ2, θ5) [rad]
    M, b = fb.mass_matrix(q), fb.bias(q, [0.1, 0.0])
    plant = fb.plant(physics_dt_s=1e-4)    # vservo.contracts.Plant

    r = robots.three_rrr()
    q, alpha = r.ik_arms(r.workspace_center())  # active absolute, passive relative [rad]
    S = r.S(q, alpha)                      # (3, 2) = ∂q_a/∂X

Common interface of both models (used by the controllers): ``name``,
``n_active``, ``params``, ``fk(q_active)``, ``actuation_jacobian(q_active)``,
``task_mass_matrix(p)``, ``task_coriolis_matrix(p, v)``, ``task_gravity(p)``,
``mass_matrix(q_active)``, ``bias(q_active, qd_active)``, ``gravity(q_active)``,
``home()``, ``workspace_center()``,
``workspace_map(x, y)``, ``plant(**options)``.
``ik(p)`` returns the active angles on both (``ThreeRRR.ik_arms(x)`` adds the
passive ones).  One-pass evaluations for controllers: ``FiveBar.ctc_terms(q, qd)``
(joint-space M, bias as floats; ``terms`` wraps it with S as arrays) and
``ThreeRRR.task_terms(q, qd)`` (task-space M, CẊ + N, S).  The pymunk plants'
accuracy against the analytic models per substep size: :mod:`robots.plant_accuracy`.
``robots`` never imports ``vservo`` or ``experiments``.
"""

from robots.five_bar import FiveBar, five_bar
from robots.params import FiveBarParams, ThreeRRRParams
from robots.pymunk_common import PlantOptions
from robots.three_rrr import ThreeRRR, three_rrr
from robots.workspace import WorkspaceMap, workspace_map

__all__ = ["five_bar", "three_rrr", "FiveBar", "ThreeRRR", "FiveBarParams", "ThreeRRRParams",
           "PlantOptions", "WorkspaceMap", "workspace_map"]
