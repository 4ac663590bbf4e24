"""IQN-ILS: interface quasi-Newton with an approximation of the inverse Jacobian from a least
squares model (Degroote et al. 2009, as in preCICE), for the fixed point x = H(x) of one step.

The residual is r = (H(x) - x) / s, s = atol + rtol max(|x|, |H(x)|) at the first
iteration of the step.  The first update is an under-relaxation x + OMEGA0 (H(x) - x); then
x = H(x) + W alpha, alpha the least squares solution of V alpha = -r, with V the differences
of the residuals and W those of H(x), over the newest MAX_COLUMNS secant pairs of the step.
The coupled map is far from linear in the cylinders' Stribeck friction: older pairs, or pairs
of earlier steps, made it stall or diverge on the leg-support systems.

The least squares solve is explicit and small (n rows, at most MAX_COLUMNS columns), so that
the C macro step (ssp/kernel/hl_master.c, hl_iterate_step) computes it with the same scalar
operations in the same order and gives the same bits: modified Gram-Schmidt over the columns
newest first, a column dropped when its R diagonal is not above RCOND times the larger of the
largest kept diagonal and its own norm (dependent or negligible columns: preCICE's QR
filter), Q^T b by the same projections, back substitution.  Sums run in index order; no
BLAS (whose summation order differs), sqrt is math.sqrt (correctly rounded, as C's).
"""
from __future__ import annotations

import collections
import math

import numpy as np

OMEGA0, MAX_COLUMNS, RCOND = 0.5, 4, 1e-10


def _dot(a: list[float], b: list[float]) -> float:
    s = 0.0
    for ai, bi in zip(a, b):
        s += ai * bi
    return s


def _larger(a: float, b: float) -> float:
    return a if a > b else b


def least_squares(columns: list[list[float]], b: list[float]) -> tuple[list[int], list[float]]:
    """min |V alpha - b| over ``columns`` (the columns of V, newest first), the dropped ones
    left out: (indices of the kept columns, their alpha)."""
    qs: list[list[float]] = []
    rs: list[list[float]] = []         # rs[k]: column k of R (its entries 0 .. k)
    keep: list[int] = []
    rmax = 0.0
    for j, v in enumerate(columns):
        norm0 = math.sqrt(_dot(v, v))
        q, rcol = list(v), []
        for qo in qs:
            rk = _dot(qo, q)
            q = [qi - rk * oi for qi, oi in zip(q, qo)]
            rcol.append(rk)
        rjj = math.sqrt(_dot(q, q))
        if not rjj > RCOND * _larger(rmax, norm0):
            continue
        rmax = _larger(rmax, rjj)
        qs.append([qi / rjj for qi in q])
        rs.append(rcol + [rjj])
        keep.append(j)
    c, b = [], list(b)
    for q in qs:
        ck = _dot(q, b)
        b = [bi - ck * qi for bi, qi in zip(b, q)]
        c.append(ck)
    alpha = [0.0] * len(qs)
    for k in range(len(qs) - 1, -1, -1):
        acc = c[k]
        for m in range(k + 1, len(qs)):
            acc = acc - rs[m][k] * alpha[m]
        alpha[k] = acc / rs[k][k]
    return keep, alpha


class IQNILS:
    """The accelerator of one step: ``x = update(x, H(x))`` after each pass."""

    def __init__(self, rtol: float, atol: float):
        self.rtol, self.atol = rtol, atol
        self.dR: collections.deque = collections.deque(maxlen=MAX_COLUMNS)   # columns of V
        self.dX: collections.deque = collections.deque(maxlen=MAX_COLUMNS)   # columns of W
        self.s = self.r_prev = self.xt_prev = None

    def update(self, x: np.ndarray, xt: np.ndarray) -> np.ndarray:
        """The next iterate from the last one, ``x``, and its image ``xt`` = H(x)."""
        if self.s is None:
            self.s = self.atol + self.rtol * np.maximum(np.abs(x), np.abs(xt))
        r = (xt - x) / self.s              # elementwise: correctly rounded, as in C
        if self.r_prev is not None:
            self.dR.append((r - self.r_prev).tolist())
            self.dX.append((xt - self.xt_prev).tolist())
        self.r_prev, self.xt_prev = r, xt
        if not self.dR:
            return x + OMEGA0 * (xt - x)
        keep, alpha = least_squares(list(reversed(self.dR)), (-r).tolist())
        ws = [self.dX[len(self.dX) - 1 - j] for j in keep]
        out = []
        for i, xi in enumerate(xt.tolist()):
            acc = 0.0
            for w, a in zip(ws, alpha):
                acc = acc + w[i] * a
            out.append(xi + acc)
        return np.array(out)
