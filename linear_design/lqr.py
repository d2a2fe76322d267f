"""LQR state feedback on the linear half car (Section 5.2.1, Eq 5.10–5.17).

u = −K x with K = R⁻¹ Bᵀ P from the algebraic Riccati equation; R = ρ = 1e-7 (the
thesis: "taken close to zero for utilisation of the linear motor force as much as
possible"), Q = diag(q1..q8) (Eq 5.17) tuned by :mod:`linear_design.tuning`.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from halfcar_mj.errors import InputError
from linear_design.plant import Plant

__all__ = ["RHO", "lqr_gain", "lqr_gains"]

#: Input weight of the thesis' LQR (Appendix F: rho = 1e-7).
RHO = 1e-7


def _check_q(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.shape[-1] != 8 or not np.all(np.isfinite(q)) or np.any(q < 0):
        raise InputError("Q", q.tolist() if q.ndim == 1 else f"array {q.shape}", "8 finite weights >= 0 (Eq 5.17)")
    return q


def lqr_gain(plant: Plant, q_diag: np.ndarray, *, rho: float = RHO) -> np.ndarray:
    """LQR gain for u = −K x with python-control.

    Parameters
    ----------
    plant : Plant
    q_diag : ndarray, shape (8,)
        Diagonal of Q (Eq 5.17), >= 0.
    rho : float
        R = ρ [1/N²].

    Returns
    -------
    ndarray, shape (8,)
    """
    import control

    q = _check_q(q_diag)
    K, _, _ = control.lqr(plant.A, plant.B, np.diag(q), np.array([[rho]]))
    return np.asarray(K, dtype=float).reshape(8)


def lqr_gains(plant: Plant, q_batch: np.ndarray, *, rho: float = RHO, check: bool = True) -> np.ndarray:
    """LQR gains for a batch of diagonal Q (the tuners' population), vectorised.

    Solves every Riccati equation at once through the stable invariant subspace of its
    Hamiltonian H = [[A, −B R⁻¹ Bᵀ], [−Q, −Aᵀ]] (numpy's batched eig): P = U₂₁ U₁₁⁻¹.
    That is the textbook method (Laub 1979); SciPy's ``solve_continuous_are`` uses the
    more robust ordered QZ but one problem per call, which would dominate a GA's time.
    With ``check``, a solution whose relative ARE residual exceeds 1e-8 is recomputed
    with SciPy.

    Parameters
    ----------
    q_batch : ndarray, shape (n, 8)

    Returns
    -------
    ndarray, shape (n, 8)
    """
    q = _check_q(np.atleast_2d(q_batch))
    A, B = plant.A, plant.B
    n = A.shape[0]
    S = (B @ B.T) / rho
    H = np.zeros((q.shape[0], 2 * n, 2 * n))
    H[:, :n, :n] = A
    H[:, :n, n:] = -S
    H[:, n:, n:] = -A.T
    H[:, n + np.arange(n), np.arange(n)] = -q
    lam, U = np.linalg.eig(H)
    order = np.argsort(lam.real, axis=1)[:, :n]  # the n stable eigenvalues
    Us = np.take_along_axis(U, order[:, None, :], axis=2)
    with np.errstate(all="ignore"):
        P = np.real(Us[:, n:, :] @ np.linalg.inv(Us[:, :n, :]))
    P = 0.5 * (P + np.transpose(P, (0, 2, 1)))
    K = (B.T[None] @ P)[:, 0, :] / rho
    if check:
        Q = np.zeros((q.shape[0], n, n))
        Q[:, np.arange(n), np.arange(n)] = q
        res = A.T[None] @ P + P @ A[None] - P @ S[None] @ P + Q
        scale = np.abs(Q).max(axis=(1, 2)) + np.abs(A.T[None] @ P).max(axis=(1, 2)) + 1e-300
        # The stable invariant subspace yields the stabilising solution whenever it
        # solves the equation, so the residual is the one check needed.
        bad = ~np.isfinite(res).all(axis=(1, 2)) | (np.abs(res).max(axis=(1, 2)) > 1e-8 * scale)
        R = np.array([[rho]])
        for i in np.flatnonzero(bad):
            Pi = scipy.linalg.solve_continuous_are(A, B, np.diag(q[i]), R)
            K[i] = (B.T @ Pi)[0] / rho
    return K
