"""Shared fixtures and finite-difference helpers of the robots tests."""

from __future__ import annotations

import numpy as np
import pytest

import robots
from robots.params import FiveBarParams


@pytest.fixture(scope="module")
def fb():
    return robots.five_bar()


@pytest.fixture(scope="module")
def fb_hanging():
    """The five-bar in its hanging assembly mode (P below the crank tips)."""
    return robots.five_bar(FiveBarParams(assembly_mode=-1))


@pytest.fixture(scope="module")
def rrr():
    return robots.three_rrr()


def fd_jacobian(f, x, eps=1e-6):
    """Central-difference Jacobian of ``f`` at ``x`` (truncation error O(eps²) ≈ 1e-12 relative)."""
    x = np.asarray(x, dtype=float)
    cols = []
    for e in np.eye(x.size):
        cols.append((np.asarray(f(x + eps * e)) - np.asarray(f(x - eps * e))) / (2 * eps))
    return np.stack(cols, axis=-1)


def fd_along(f, x, v, eps=1e-6):
    """Central difference of ``f`` along the direction ``v``: ``d f(x + t v)/dt`` at t = 0."""
    x, v = np.asarray(x, float), np.asarray(v, float)
    return (np.asarray(f(x + eps * v)) - np.asarray(f(x - eps * v))) / (2 * eps)
