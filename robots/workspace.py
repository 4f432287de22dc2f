"""Workspace and conditioning maps of either robot on a Cartesian grid."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vsbase.errors import SingularConfiguration, UnreachablePoint

__all__ = ["WorkspaceMap", "workspace_map"]


@dataclass(frozen=True)
class WorkspaceMap:
    """Reachability and conditioning of ``S = ∂q_a/∂X`` on a grid.

    Attributes
    ----------
    x_m, y_m : ndarray, shapes (nx,), (ny,)
        Grid axes [m].
    reachable : ndarray of bool, shape (ny, nx)
        IK succeeded (in the model's branches) and S is finite.
    cond : ndarray, shape (ny, nx)
        Condition number ``σ_max/σ_min`` of S (NaN where unreachable).
    sigma_min_per_m : ndarray, shape (ny, nx)
        Smallest singular value of S [1/m] (NaN where unreachable): the
        joint-rate-per-speed floor; → 0 only where ``S`` loses rank.
    """

    x_m: np.ndarray
    y_m: np.ndarray
    reachable: np.ndarray
    cond: np.ndarray
    sigma_min_per_m: np.ndarray


def workspace_map(model, x_m, y_m) -> WorkspaceMap:
    """Evaluate ``model.ik`` and ``S`` at every grid point.

    Parameters
    ----------
    model : FiveBar or ThreeRRR
        Anything with ``ik(p)`` and ``actuation_jacobian(q_active)``.
    x_m, y_m : array_like
        Grid axes [m].
    """
    x = np.asarray(x_m, dtype=float).reshape(-1)
    y = np.asarray(y_m, dtype=float).reshape(-1)
    reach = np.zeros((y.size, x.size), dtype=bool)
    cond = np.full((y.size, x.size), np.nan)
    smin = np.full((y.size, x.size), np.nan)
    for iy, yy in enumerate(y):
        for ix, xx in enumerate(x):
            try:
                q = model.ik((xx, yy))
                s = np.linalg.svd(model.actuation_jacobian(q), compute_uv=False)
            except (UnreachablePoint, SingularConfiguration):
                continue
            reach[iy, ix] = True
            cond[iy, ix] = s[0] / s[-1]
            smin[iy, ix] = s[-1]
    return WorkspaceMap(x, y, reach, cond, smin)
