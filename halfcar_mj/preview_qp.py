"""The per-tick vectors of a preview MPC's QP (:class:`linear_design.mpc.PreviewMPC`), compiled (Numba).

Imported on first use. Each tick the controller shifts its history of the front road
velocity, interpolates the rear road over the horizon from it, and forms the QP's linear
term and travel bounds: some fifteen NumPy calls of 1–3 µs each on vectors of 20–60
entries, 30 µs a tick, more than the operations themselves. :func:`qp_vectors` does the
same operations in one call, in the same order and with the same BLAS ``dot`` (the bits
are NumPy's: ``tests/test_new_controllers.py`` compares both over random histories and
states). The compiled closed loop (:mod:`halfcar_mj.compiled_kernel`, law kind 5) calls
it inside its tick; the controller's own tick calls it from Python. It lives in the
simulation layer because that loop does.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["qp_vectors"]


@numba.njit(cache=True)
def qp_vectors(x, v_front, front, at_j, at_frac, at_frac_right, at_kind, preview, fx, fw, tx_m, tw, l0, u0, q,
               l, u):
    """One tick's QP vectors, in place: :meth:`PreviewMPC._qp_vectors_numpy`'s operations.

    ``front`` (m,) gets ``v_front`` appended (the oldest entry dropped); the rear road
    over the horizon is ``np.interp`` of it at fixed points x_i that ``at_j``, ``at_frac``
    (x − j), ``at_frac_right`` (x − (j + 1)) and ``at_kind`` describe (kind 0: inside the
    interval from ``front[j]`` to ``front[j + 1]``; 1: ``front[j]`` itself, as
    ``np.interp`` returns at a sample point and beyond either end), or zeros without
    ``preview``; then q = fx x + fw w_r (into ``q``) and the travel rows' bounds
    l0 − (tx x + tw w_r) and u0 − (…) (into the last rows of ``l`` and ``u``).
    """
    m = front.shape[0]
    for i in range(m - 1):
        front[i] = front[i + 1]
    front[m - 1] = v_front
    n_h = at_j.shape[0]
    wr = np.zeros(n_h)
    if preview:
        for i in range(n_h):
            j = at_j[i]
            if at_kind[i] == 1:
                wr[i] = front[j]
            else:
                # numpy's interp: the slope over a unit step, then slope·(x − x_j) + y_j;
                # where that is NaN, from the right end, then y_j if the ends are equal.
                slope = (front[j + 1] - front[j]) / 1.0
                r = slope * at_frac[i] + front[j]
                if np.isnan(r):
                    r = slope * at_frac_right[i] + front[j + 1]
                    if np.isnan(r) and front[j] == front[j + 1]:
                        r = front[j]
                wr[i] = r
    qv = fx.dot(x) + fw.dot(wr)
    for i in range(qv.shape[0]):
        q[i] = qv[i]
    tx = tx_m.dot(x) + tw.dot(wr)
    n_f = l.shape[0] - tx.shape[0]
    for i in range(tx.shape[0]):
        l[n_f + i] = l0[n_f + i] - tx[i]
        u[n_f + i] = u0[n_f + i] - tx[i]
