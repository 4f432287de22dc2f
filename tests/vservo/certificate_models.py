"""The models and gains the certificate's tests share (kept free of python-control, so that the test
files that need only these import quickly)."""

import numpy as np

from vservo.ibvs import IBVSPIDGains


class ConstMass:
    n_active = 3

    def __init__(self, M):
        self.M = np.asarray(M, float)
        self.S = np.array([[7.0, 1.0], [-3.0, 6.0], [-4.0, -6.5]])

    def task_mass_matrix(self, p):
        return self.M

    def task_coriolis_matrix(self, p, v):
        return np.zeros((2, 2))

    def actuation_jacobian(self, q):
        return self.S

    def actuation_rows(self, q):   # the contract's plain-float form of actuation_jacobian, which the law calls
        return self.S.tolist()


class VaryingMass:
    """M(X) = diag(m0 + αx, m0 + βy) with its Christoffel C(X, Ẋ) = diag(α ẋ, β ẏ)/2 (Ṁ = C + Cᵀ)."""

    n_active = 3

    def __init__(self, m0=0.23, alpha=2.0, beta=-1.5):
        self.m0, self.al, self.be = m0, alpha, beta

    def task_mass_matrix(self, p):
        return np.diag([self.m0 + self.al * p[0], self.m0 + self.be * p[1]])

    def task_coriolis_matrix(self, p, v):
        dM = [np.diag([self.al, 0.0]), np.diag([0.0, self.be])]   # ∂M/∂x_k
        C = np.zeros((2, 2))
        for i in range(2):
            for j in range(2):
                C[i, j] = sum(0.5 * (dM[k][i, j] + dM[j][i, k] - dM[i][j, k]) * v[k] for k in range(2))
        return C


def grid(half=0.01, n=3):
    return np.array([[x, y] for x in np.linspace(-half, half, n) for y in np.linspace(-half, half, n)])


def random_gains(rng, k3_positive: bool) -> IBVSPIDGains:
    return IBVSPIDGains(a=rng.uniform(50, 400), k1=rng.uniform(1e-6, 1e-5), k2=rng.uniform(1e-9, 1e-8),
                        k3=rng.uniform(1e-8, 1e-7) if k3_positive else 0.0)


def _A_independent(a, k1, k2, k3, h, lam):
    """The scalar closed loop's matrix by differentiating its right-hand side, written out here."""
    def f(x):
        Y, Xd, vt, Z = x
        return np.array([-h * Xd, a * a * (k1 * Y + k2 * vt + k3 * Z) / lam, -2 * a * vt - a * a * h * Xd, Y])
    A = np.column_stack([f(e) for e in np.eye(4)])   # linear: the columns are the images of the unit vectors
    return A if k3 > 0 else A[:3, :3]
